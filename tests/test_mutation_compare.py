"""The comparison's grid and table, with the sessions and the ground truth faked.

``compare`` hands each (patient, policy) cell to ``_one_session`` and the oracles to
the registry; here both are replaced by fakes whose answers are chosen, so which cells
run with which arguments, what each episode row holds and what the summary computes
from them are checked against numbers worked out by hand (and scipy's t interval).
"""

from __future__ import annotations

import math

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
        truncation_reason="session_end",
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


def test_a_policy_seen_on_one_patient_has_no_spread_and_no_interval() -> None:
    row = {
        "policy": "P", "patient": "a", "seed": 0, "effort_truth": 0.08,
        "fixed_effort_truth": 0.10, "oracle_effort_truth": 0.10, "gap_closed": None,
        "final_radius_m": 0.04, "failed": True, "n_emg_mvc": None,
        **{k: 1.0 for k in ("effort_truth_regret", "final_center_error_mm",
                            "tracking_rmse_mm", "radius_m", "time_outside_box_s",
                            "peak_force_n", "saturation_s", "episode_return")},
    }  # fmt: skip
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
