"""The comparison's grid and table, with the sessions and the ground truth faked.

``compare`` hands each (patient, policy) cell to ``_one_session`` and the oracles to
the registry; here both are replaced by fakes whose answers are chosen, so which cells
run with which arguments, what each episode row holds and what the summary computes
from them are checked against numbers worked out by hand (and scipy's t interval).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import stats

from rehab_gym.agents import compare as compare_module
from rehab_gym.agents.compare import Comparison, jsonable, make_env, mean_ci95, summary
from rehab_gym.agents.evaluate import EpisodeMetrics
from rehab_gym.physiology.patient import patient_set

PATIENTS = patient_set("validation")[:2]
#: the fake session's effort of each policy on each patient
EFFORT = {
    ("validation-000", "fixed"): 0.10, ("validation-000", "oracle"): 0.06,
    ("validation-000", "bo"): 0.08, ("validation-000", "esc"): 0.11,
    ("validation-001", "fixed"): 0.05, ("validation-001", "oracle"): 0.04,
    ("validation-001", "bo"): 0.04, ("validation-001", "esc"): 0.05,
}  # fmt: skip
CLASS = {"fixed": "FixedCircle", "oracle": "OracleCircle", "bo": "BO", "esc": "ESC"}


def _metrics(patient_id: str, name: str, seed: int) -> EpisodeMetrics:
    e = EFFORT[(patient_id, name)]
    return EpisodeMetrics(
        policy=CLASS[name], patient=patient_id, seed=seed, n_emg_mvc=10 * e,
        effort_truth=e, tracking_rmse_mm=3.0, tracking_rmse_xyz_mm=(1.0, 2.0, 2.0),
        radius_m=0.05, final_radius_m=0.05, final_center_m=(0.0, 0.003, 0.004),
        time_outside_box_s=0.0, peak_force_n=4.0, saturation_s=0.0,
        episode_return=-100 * e, session_s=60.0, failed=name == "esc",
        termination_reason="session_end",
    )  # fmt: skip


@pytest.fixture
def fakes(monkeypatch):  # type: ignore[no-untyped-def]
    calls: dict[str, list] = {"cells": [], "v1": [], "v0": []}

    def one_session(cell):  # type: ignore[no-untyped-def]
        calls["cells"].append(cell)
        _, patient, name, _, seed, _ = cell
        explored = 12.5 if name == "bo" else None
        return _metrics(patient.patient_id, name, seed), {"cell": name}, explored

    def table(kind):  # type: ignore[no-untyped-def]
        def oracles(patients, *args, **kwargs):  # type: ignore[no-untyped-def]
            calls[kind].append(([p.patient_id for p in patients], args, kwargs))
            return {
                p.patient_id: {"center_m": [0.0, 0.0, 0.004 * (i + 1)], "grid_axes_m": [[i]],
                               "grid_effort": [[[i]]]}
                for i, p in enumerate(patients)
            }  # fmt: skip

        return oracles

    monkeypatch.setattr(compare_module, "_one_session", one_session)
    monkeypatch.setattr(compare_module, "session_oracle_table", table("v1"))
    monkeypatch.setattr(compare_module, "oracle_centers", table("v0"))
    return calls


def test_every_patient_plays_every_policy_and_the_ends_of_the_gap(fakes) -> None:
    comp = compare_module.compare(
        PATIENTS, ["bo", "esc"], env_id="RehabCircle-v1", seed=7,
        oracle_cache=None, env_kwargs={"session_s": 30.0, "faults": "mild"},
    )  # fmt: skip
    cells = fakes["cells"]
    # fixed and the oracle are played too (the ends of gap_closed), after the policies
    assert [(c[1].patient_id, c[2], c[4]) for c in cells] == [
        ("validation-000", "bo", 7), ("validation-000", "esc", 7),
        ("validation-000", "fixed", 7), ("validation-000", "oracle", 7),
        ("validation-001", "bo", 8), ("validation-001", "esc", 8),
        ("validation-001", "fixed", 8), ("validation-001", "oracle", 8),
    ]  # fmt: skip
    assert all(c[0] == "RehabCircle-v1" for c in cells)
    assert [c[3] for c in cells[::4]] == [[0.0, 0.0, 0.004], [0.0, 0.0, 0.008]]
    assert all(c[5] == {"session_s": 30.0, "faults": "mild"} for c in cells)
    # the oracle is ground truth: searched without the faults, with each patient's seed
    [(ids, args, kwargs)] = fakes["v1"]
    assert ids == ["validation-000", "validation-001"] and args == ([7, 8], None)
    assert kwargs == {"env_kwargs": {"session_s": 30.0}, "jobs": 1}
    assert fakes["v0"] == []

    assert comp.env_id == "RehabCircle-v1"
    assert comp.policies == ["BO", "ESC"]  # the rows' names, fixed and oracle not asked
    assert comp.patients == ["validation-000", "validation-001"]
    assert set(comp.series) == {(n, p) for n in ("BO", "ESC") for p in comp.patients}
    assert comp.series[("ESC", "validation-001")] == {"cell": "esc"}
    rows = {(e["policy"], e["patient"]): e for e in comp.episodes}
    assert len(comp.episodes) == 4
    bo = rows[("BO", "validation-000")]
    assert bo["policy_spec"] == "bo" and bo["exploration_s"] == 12.5
    assert bo["effort_truth_regret"] == pytest.approx(0.02)  # 0.08 - 0.06
    assert bo["gap_closed"] == pytest.approx(0.5)  # (0.10 - 0.08) / (0.10 - 0.06)
    assert (bo["fixed_effort_truth"], bo["oracle_effort_truth"]) == (0.10, 0.06)
    # centre (0, 3, 4) mm against the oracle's (0, 0, 4) mm
    assert bo["final_center_error_mm"] == pytest.approx(3.0)
    assert bo["oracle_center_m"] == [0.0, 0.0, 0.004]
    assert bo["oracle_effort_map"] == {"grid_axes_m": [[0]], "grid_effort": [[[0]]]}
    assert bo["seed"] == 7 and bo["n_emg_mvc"] == pytest.approx(0.8)
    esc = rows[("ESC", "validation-001")]
    assert esc["exploration_s"] is None and esc["gap_closed"] == pytest.approx(0.0)
    assert esc["final_center_error_mm"] == pytest.approx(5.0)  # (0, 3, 4) from (0, 0, 8)
    assert rows[("ESC", "validation-000")]["gap_closed"] == pytest.approx(-0.25)


def test_asked_ends_are_played_once_and_v0_uses_its_map_oracle(fakes) -> None:
    comp = compare_module.compare(PATIENTS[:1], ["oracle", "fixed", "bo"], jobs=1)
    assert [c[2] for c in fakes["cells"]] == ["oracle", "fixed", "bo"]
    assert all(c[0] == "RehabCircle-v0" and c[5] == {} and c[4] == 0 for c in fakes["cells"])
    assert comp.policies == ["OracleCircle", "FixedCircle", "BO"]
    [(ids, args, kwargs)] = fakes["v0"]
    assert ids == ["validation-000"] and args == (None,) and kwargs == {"jobs": 1}
    assert fakes["v1"] == []
    rows = {e["policy"]: e for e in comp.episodes}
    assert rows["OracleCircle"]["gap_closed"] == pytest.approx(1.0)
    assert rows["FixedCircle"]["gap_closed"] == pytest.approx(0.0)


def test_the_comparisons_arguments_are_checked_with_messages(fakes) -> None:
    for kwargs, message in [
        ({"env_id": "RehabCircle-v2"},
         "unknown environment 'RehabCircle-v2'; choose from RehabCircle-v0, RehabCircle-v1"),
        ({"backend": "dask"}, "unknown backend 'dask'; choose from local, ray"),
        ({"address": "ray://head:10001"}, "an address is only for the ray backend"),
    ]:  # fmt: skip
        with pytest.raises(ValueError) as err:
            compare_module.compare(PATIENTS, ["bo"], **kwargs)  # type: ignore[arg-type]
        assert str(err.value) == message
    assert fakes["cells"] == []
    with pytest.raises(ValueError) as err:
        make_env("RehabCircle-v9", PATIENTS[0], {})
    assert str(err.value) == (
        "unknown environment 'RehabCircle-v9'; choose from RehabCircle-v0, RehabCircle-v1"
    )


def test_make_env_builds_each_version_for_the_patient() -> None:
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    for env_id, cls in (("RehabCircle-v0", RehabCircleEnv), ("RehabCircle-v1", RehabCircleV1Env)):
        env = make_env(env_id, PATIENTS[1], {"session_s": 12.0})
        assert type(env) is cls and env.session_s == 12.0
        env.reset(seed=0)
        assert env.patient.patient_id == "validation-001"
        env.close()


def test_the_summary_is_the_rows_means_sds_intervals_and_pairs(fakes) -> None:
    comp = compare_module.compare(PATIENTS, ["bo", "esc", "fixed"], env_id="RehabCircle-v1")
    table = {e["policy"]: e for e in summary(comp, reference="FixedCircle")}
    bo, esc, fixed = table["BO"], table["ESC"], table["FixedCircle"]
    assert bo["n_patients"] == 2
    assert bo["effort_truth_mean"] == pytest.approx(0.06)  # (0.08 + 0.04) / 2
    assert bo["effort_truth_sd"] == pytest.approx(np.std([0.08, 0.04], ddof=1))
    assert bo["gap_closed_mean"] == pytest.approx(0.75) and bo["gap_closed_n"] == 2
    lo, hi = stats.t.interval(0.95, 1, loc=0.75, scale=stats.sem([0.5, 1.0]))
    assert bo["gap_closed_ci95"] == pytest.approx([lo, hi])
    # pooled: (0.10 + 0.05 - 0.08 - 0.04) / (0.10 + 0.05 - 0.06 - 0.04) = 0.03 / 0.05
    assert bo["gap_closed_pooled"] == pytest.approx(0.6)
    assert esc["gap_closed_pooled"] == pytest.approx(-0.2)  # -0.01 / 0.05
    assert bo["final_radius_m_mean"] == 0.05
    assert (bo["failed_sessions"], esc["failed_sessions"]) == (0, 2)
    # paired against the reference, patient by patient
    pairs = bo["paired_vs_FixedCircle"]
    assert set(pairs) == {"effort_truth", "n_emg_mvc", "gap_closed", "radius_m", "episode_return"}
    assert pairs["effort_truth"]["mean"] == pytest.approx(-0.015)  # (-0.02 - 0.01) / 2
    assert pairs["effort_truth"]["n"] == 2
    d = np.array([-0.02, -0.01])
    half = stats.t.ppf(0.975, 1) * d.std(ddof=1) / math.sqrt(2)
    assert pairs["effort_truth"]["ci95"] == pytest.approx([-0.015 - half, -0.015 + half])
    assert pairs["episode_return"]["mean"] == pytest.approx(1.5)
    assert "paired_vs_FixedCircle" not in fixed  # not against itself
    # without the reference in the comparison, no pairs
    assert all("paired_vs_NestedPolynomialBaseline" not in e for e in summary(comp))


def test_a_policy_seen_on_one_patient_has_no_spread_no_interval_and_no_warning() -> None:
    row = {
        "policy": "P", "patient": "a", "seed": 0, "effort_truth": 0.08,
        "fixed_effort_truth": 0.10, "oracle_effort_truth": 0.10, "gap_closed": None,
        "final_radius_m": 0.04, "failed": True, "n_emg_mvc": None,
        **{k: 1.0 for k in ("effort_truth_regret", "final_center_error_mm",
                            "tracking_rmse_mm", "radius_m", "time_outside_box_s",
                            "peak_force_n", "saturation_s", "episode_return")},
    }  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning for the metric with no values
        [entry] = summary(Comparison("RehabCircle-v1", [row], ["P"], ["a"], {}))
    assert entry["effort_truth_mean"] == 0.08 and entry["effort_truth_sd"] == 0.0
    assert math.isnan(entry["n_emg_mvc_mean"]) and entry["n_emg_mvc_sd"] == 0.0  # no values
    assert math.isnan(entry["gap_closed_mean"]) and entry["gap_closed_n"] == 0
    assert all(math.isnan(v) for v in entry["gap_closed_ci95"])
    assert math.isnan(entry["gap_closed_pooled"])  # no room at all
    assert entry["failed_sessions"] == 1 and entry["final_radius_m_mean"] == 0.04


def test_mean_ci95_is_students_interval() -> None:
    m, ci = mean_ci95([])
    assert math.isnan(m) and all(math.isnan(v) for v in ci)
    m, ci = mean_ci95([0.3])
    assert m == 0.3 and all(math.isnan(v) for v in ci)
    values = [0.1, 0.4, 0.35, -0.2, 0.5]
    m, ci = mean_ci95(values)
    assert m == pytest.approx(np.mean(values))
    assert ci == pytest.approx(
        stats.t.interval(0.95, 4, loc=np.mean(values), scale=stats.sem(values))
    )


def test_json_gets_none_for_every_non_finite_number() -> None:
    data = {"a": float("nan"), "b": [1.0, float("inf"), (float("-inf"), 2)], "c": {"d": 3.5},
            "e": "text", "f": 4}  # fmt: skip
    assert jsonable(data) == {"a": None, "b": [1.0, None, [None, 2]], "c": {"d": 3.5},
                              "e": "text", "f": 4}  # fmt: skip


def test_an_oracle_saving_exactly_the_threshold_is_reported() -> None:
    """The docstring's rule: no ratio when the oracle saves *less than* 1 % of the fixed
    circle's effort, so exactly 1 % (100 -> 99, exact in floating point) is reported."""
    from rehab_gym.agents.compare import gap_closed

    assert gap_closed(100.0, 99.0, 99.5) == 0.5
    assert gap_closed(100.0, 99.0 + 2**-40, 99.5) is None


def test_the_cache_and_the_bar_reach_their_users(fakes, tmp_path, monkeypatch) -> None:
    bars: list = []

    class Bar:
        def advance(self, r):  # type: ignore[no-untyped-def]
            bars[-1]["advanced"] += 1
            return r

    class Progress:
        def __init__(self, total, description, unit="patient"):  # type: ignore[no-untyped-def]
            bars.append({"total": total, "description": description, "unit": unit, "advanced": 0})

        def __enter__(self):  # type: ignore[no-untyped-def]
            return Bar()

        def __exit__(self, *exc):  # type: ignore[no-untyped-def]
            return False

    monkeypatch.setattr(compare_module, "progress", Progress)
    cache = tmp_path / "oracles.json"
    compare_module.compare(PATIENTS, ["bo"], env_id="RehabCircle-v1", oracle_cache=cache)
    compare_module.compare(PATIENTS[:1], ["bo"], oracle_cache=cache)
    assert fakes["v1"][0][1] == ([0, 1], cache) and fakes["v0"][0][1] == (cache,)
    assert bars == [
        {"total": 6, "description": "RehabCircle-v1: 1 policies", "unit": "session", "advanced": 6},
        {"total": 3, "description": "RehabCircle-v0: 1 policies", "unit": "session", "advanced": 3},
    ]


def test_jobs_run_the_cells_in_a_process_pool_in_order(fakes, monkeypatch) -> None:
    pools: list = []

    class Pool:
        def __init__(self, max_workers):  # type: ignore[no-untyped-def]
            pools.append(max_workers)

        def __enter__(self):  # type: ignore[no-untyped-def]
            return self

        def __exit__(self, *exc):  # type: ignore[no-untyped-def]
            return False

        def map(self, fn, cells):  # type: ignore[no-untyped-def]
            return [fn(c) for c in reversed(list(cells))][::-1]  # run out of order, keep order

    monkeypatch.setattr(compare_module, "ProcessPoolExecutor", Pool)
    alone = compare_module.compare(PATIENTS, ["bo", "esc"], env_id="RehabCircle-v1", jobs=1)
    assert pools == []  # one job: in this process
    pooled = compare_module.compare(PATIENTS, ["bo", "esc"], env_id="RehabCircle-v1", jobs=2)
    assert pools == [2]
    assert pooled.episodes == alone.episodes
    compare_module.compare(PATIENTS[:0], ["bo"], env_id="RehabCircle-v1", jobs=2)
    assert pools == [2]  # no cells: no pool
    compare_module.compare(PATIENTS[:1], ["fixed", "oracle"], env_id="RehabCircle-v1", jobs=2)
    assert pools == [2, 2]  # the fewest cells a comparison has, two, go to the pool


def test_the_ray_backend_gets_every_cell_and_hands_back_in_order(fakes, monkeypatch) -> None:
    import rehab_gym.distributed as distributed

    seen: dict = {}

    def ray_map(fn, cells, *, address=None, num_cpus=1, on_result=None):  # type: ignore[no-untyped-def]
        seen.update(fn=fn, cells=list(cells), address=address, num_cpus=num_cpus)
        out = [fn(c) for c in cells]
        for r in out:
            on_result(r)
        return out

    monkeypatch.setattr(distributed, "ray_map", ray_map)
    local = compare_module.compare(PATIENTS, ["bo"], env_id="RehabCircle-v1")
    n_local = len(fakes["cells"])
    remote = compare_module.compare(
        PATIENTS, ["bo"], env_id="RehabCircle-v1", backend="ray", address="ray://head:10001", jobs=3
    )
    assert seen["fn"] is compare_module._one_session and seen["cells"] == fakes["cells"][n_local:]
    assert (seen["address"], seen["num_cpus"]) == ("ray://head:10001", 3)
    assert remote.episodes == local.episodes


def test_the_default_reference_is_the_papers_baseline(fakes) -> None:
    CLASS["baseline"] = "NestedPolynomialBaseline"
    for p in ("validation-000", "validation-001"):
        EFFORT[(p, "baseline")] = 0.09
    try:
        comp = compare_module.compare(PATIENTS, ["bo", "baseline"], env_id="RehabCircle-v1")
    finally:
        del CLASS["baseline"], EFFORT[("validation-000", "baseline")]
        del EFFORT[("validation-001", "baseline")]
    table = {e["policy"]: e for e in summary(comp)}
    assert table["BO"]["paired_vs_NestedPolynomialBaseline"]["effort_truth"]["n"] == 2
    assert "paired_vs_NestedPolynomialBaseline" not in table["NestedPolynomialBaseline"]


def test_one_cell_is_the_policys_session_in_a_fresh_env() -> None:
    """A cell's result equals the same session played by hand, and the policy's
    exploration time comes with it (None for a policy that never explores)."""
    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.policies import OracleCircle

    patient, centre = PATIENTS[1], [0.01, -0.02, 0.0]
    kwargs = {"session_s": 2.0}
    m, series, explored = compare_module._one_session(
        ("RehabCircle-v1", patient, "oracle", centre, 5, kwargs)
    )
    env = make_env("RehabCircle-v1", patient, kwargs)
    expected, expected_series = run_episode(env, OracleCircle(env, centre), 5, series=True)
    env.close()
    assert m == expected and explored is None
    assert set(series) == set(expected_series)
    np.testing.assert_array_equal(series["effort_truth"], expected_series["effort_truth"])
    m, _, explored = compare_module._one_session(
        ("RehabCircle-v1", patient, "baseline", None, 5, {"session_s": 21.5})
    )
    assert explored == 21.0 and m.policy == "NestedPolynomialBaseline"
    assert m.session_s == pytest.approx(21.5)
