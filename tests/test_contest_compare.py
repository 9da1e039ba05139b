"""The v1 comparison: its JSON, its claims true by construction, the oracle as a bound,
the population centre from the train patients, and the ground-truth cache's keys."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rehab_gym.agents.compare import MIN_GAP_FRACTION, gap_closed
from rehab_gym.cli import main

ALL = "fixed,population,baseline,dwell,bo,esc,probe,oracle"


def test_short_v1_comparison_passes_its_check(tmp_path, capsys, report) -> None:
    """Two patients, 25 s sessions, every method: the JSON has the documented keys, the
    oracle's effort is at most every policy's on every patient (1e-3), every radius is
    the prescription, and gap_closed is (fixed - policy) / (fixed - oracle)."""
    cache = tmp_path / "oracles.json"
    code = main(
        [
            "compare", "--env", "RehabCircle-v1", "--patients", "validation",
            "--n-patients", "2", "--session", "25", "--policies", ALL, "--check",
            "--oracle-cache", str(cache), "--json", "--jobs", "2",
        ]
    )  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out["check"]
    rows = {r["policy"]: r for r in out["policies"]}
    assert list(rows) == [
        "FixedCircle", "PopulationCircle", "NestedPolynomialBaseline", "DwellDesignFit",
        "BayesianOptimization", "ExtremumSeeking", "ProbeAndVerify", "OracleCircle",
    ]  # fmt: skip
    for r in rows.values():
        for key in ("gap_closed_mean", "final_center_error_mm_mean", "radius_m_mean"):
            assert key in r
        assert len(r["gap_closed_ci95"]) == 2
        assert r["radius_m_mean"] == pytest.approx(0.05, abs=1e-12)
    for e in out["episodes"]:
        gap = e["fixed_effort_truth"] - e["oracle_effort_truth"]
        if gap > MIN_GAP_FRACTION * e["fixed_effort_truth"]:
            expected = (e["fixed_effort_truth"] - e["effort_truth"]) / gap
            assert e["gap_closed"] == pytest.approx(expected, rel=1e-12)
        assert e["effort_truth"] >= e["oracle_effort_truth"] - 1e-3
    assert rows["FixedCircle"]["gap_closed_mean"] in (0.0, None)
    assert rows["OracleCircle"]["final_center_error_mm_mean"] == pytest.approx(0.0, abs=1e-9)
    report(
        "short v1 comparison (2 validation patients, 25 s): gap_closed "
        + ", ".join(f"{k} {v['gap_closed_mean']}" for k, v in rows.items())
    )
    # the second run reads the oracle from the cache: the same numbers
    main(
        [
            "compare", "--env", "RehabCircle-v1", "--patients", "validation",
            "--n-patients", "2", "--session", "25", "--policies", "fixed,oracle",
            "--oracle-cache", str(cache), "--json", "--jobs", "1",
        ]
    )  # fmt: skip
    again = {r["policy"]: r for r in json.loads(capsys.readouterr().out)["policies"]}
    assert again["OracleCircle"]["effort_truth_mean"] == rows["OracleCircle"]["effort_truth_mean"]


def test_gap_closed_known_answers() -> None:
    """Fixed 0.10, oracle 0.06: a policy at 0.08 closed half the gap, at 0.10 none, at
    0.11 a quarter of it the wrong way; an oracle within 1 % of fixed gives no ratio."""
    assert gap_closed(0.10, 0.06, 0.08) == pytest.approx(0.5)
    assert gap_closed(0.10, 0.06, 0.10) == pytest.approx(0.0)
    assert gap_closed(0.10, 0.06, 0.11) == pytest.approx(-0.25)
    assert gap_closed(0.10, 0.0995, 0.0997) is None
    assert gap_closed(0.001, 0.0008, 0.0009) == pytest.approx(0.5)  # relative, not absolute


def test_the_pooled_gap_weighs_patients_by_their_room() -> None:
    """Two patients: gaps 0.04 and 0.01, the policy saves 0.02 and 0.01: per patient 0.5
    and 1.0 (mean 0.75), pooled (0.03 / 2) / (0.05 / 2) = 0.6."""
    from rehab_gym.agents.compare import Comparison, summary

    rows = []
    for pid, fixed, oracle, pol in (("a", 0.10, 0.06, 0.08), ("b", 0.05, 0.04, 0.04)):
        rows.append({
            "policy": "P", "patient": pid, "seed": 0, "effort_truth": pol,
            "fixed_effort_truth": fixed, "oracle_effort_truth": oracle,
            "gap_closed": gap_closed(fixed, oracle, pol), "final_radius_m": 0.05,
            "failed": False,
            **{k: 0.0 for k in ("n_emg_mvc", "effort_truth_regret", "final_center_error_mm",
                                "tracking_rmse_mm", "radius_m", "time_outside_box_s",
                                "peak_force_n", "saturation_s", "episode_return")},
        })  # fmt: skip
    [entry] = summary(Comparison("RehabCircle-v1", rows, ["P"], ["a", "b"], {}))
    assert entry["gap_closed_mean"] == pytest.approx(0.75)
    assert entry["gap_closed_pooled"] == pytest.approx(0.6)


def test_a_patient_is_unguided_only_when_every_session_tracks_worse_than_the_limit() -> None:
    """Known answers: "b" tracks at 25 and 31 mm under both policies (unguided), "a" at
    3 mm under one of them (guided, however badly the other tracks), "c" exactly at the
    limit (guided: the limit is exceeded, not reached)."""
    from rehab_gym.agents.compare import Comparison, unguided_patients

    sessions = {
        ("a", "P"): (3.0, 0.1), ("a", "Q"): (45.0, 50.0),
        ("b", "P"): (31.0, 59.5), ("b", "Q"): (25.0, 40.0),
        ("c", "P"): (20.0, 1.0), ("c", "Q"): (22.0, 2.0),
    }  # fmt: skip
    rows = [
        {"patient": p, "policy": q, "tracking_rmse_mm": t, "saturation_s": sat}
        for (p, q), (t, sat) in sessions.items()
    ]
    comp = Comparison("RehabCircle-v1", rows, ["P", "Q"], ["a", "b", "c"], {})
    assert unguided_patients(comp) == [
        {"patient": "b", "best_tracking_rmse_mm": 25.0, "max_saturation_s": 59.5, "sessions": 2}
    ]
    assert [u["patient"] for u in unguided_patients(comp, max_tracking_mm=2.0)] == ["a", "b", "c"]
    assert unguided_patients(comp, max_tracking_mm=40.0) == []


def test_the_check_catches_a_policy_below_the_oracle() -> None:
    from types import SimpleNamespace

    from rehab_gym.cli.compare import _check_v1

    comp = SimpleNamespace(
        patients=["train-000"],
        episodes=[
            {"policy": "X", "patient": "train-000", "effort_truth": 0.05,
             "oracle_effort_truth": 0.06, "radius_m": 0.05, "final_radius_m": 0.05},
            {"policy": "Y", "patient": "train-000", "effort_truth": 0.07,
             "oracle_effort_truth": 0.06, "radius_m": 0.04, "final_radius_m": 0.05},
        ],
    )  # fmt: skip
    table = [{"policy": "X", "effort_truth_mean": 0.05}, {"policy": "Y", "effort_truth_mean": 0.07}]
    failures = _check_v1(comp, table)
    assert any("X on train-000" in f and "below the oracle" in f for f in failures)
    assert any("Y on train-000" in f and "radius" in f for f in failures)


def test_ground_truth_keys_change_with_the_simulator_and_the_settings(monkeypatch) -> None:
    import rehab_gym.agents.registry as registry
    from rehab_gym.physiology.patient import get_patient

    p = get_patient("default")
    k = registry.ground_truth_key("session_oracle", p, seed=0, env={"session_s": 60.0})
    assert k == registry.ground_truth_key("session_oracle", p, seed=0, env={"session_s": 60.0})
    assert k != registry.ground_truth_key("session_oracle", p, seed=1, env={"session_s": 60.0})
    assert k != registry.ground_truth_key("session_oracle", p, seed=0, env={"session_s": 30.0})
    monkeypatch.setattr(registry, "simulator_hash", lambda scope="session": "another")
    assert k != registry.ground_truth_key("session_oracle", p, seed=0, env={"session_s": 60.0})


def test_the_simulator_hash_ignores_docstrings_and_sees_code(tmp_path) -> None:
    from rehab_gym.sources import _digest

    a, b, c = (tmp_path / f"{n}.py" for n in "abc")
    a.write_text('"""Doc."""\n\ndef f(x):\n    """One."""\n    return x + 1  # note\n')
    b.write_text('"""Other doc."""\n\ndef f(x):\n    """Two."""\n    return x + 1\n')
    c.write_text('"""Doc."""\n\ndef f(x):\n    """One."""\n    return x + 2\n')
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(c)


def test_the_session_hash_leaves_out_only_what_decides_no_ground_truth() -> None:
    """The batched vector env and its threads' hand-over are not digested (their
    changes keep the caches); the single environments it runs are. That holds while the
    oracle's search does not use the batch: importing the search and its environment
    leaves both unloaded."""
    import subprocess
    import sys

    from rehab_gym.sources import NOT_DECIDING, PACKAGE, SIMULATOR_SOURCES, simulator_files

    session = {f.relative_to(PACKAGE).as_posix() for f in simulator_files("session")}
    every = set()  # what the session scope names, found here by globbing
    for name in SIMULATOR_SOURCES["session"]:
        if (PACKAGE / name).is_dir():
            found = (PACKAGE / name).rglob("*")
            every |= {
                f.relative_to(PACKAGE).as_posix()
                for f in found
                if f.suffix in (".py", ".xml", ".json")
            }
        else:
            every.add(name)
    assert session == every - {"envs/vector.py", "compiled/handover.py"}
    assert all((PACKAGE / name).is_file() for name in NOT_DECIDING)  # no stale name
    users = (
        "rehab_gym.oracle", "rehab_gym.agents.registry", "rehab_gym.envs.rehab_circle_v1",
        "rehab_gym.cli.probe_fit", "rehab_gym.cli.population", "rehab_gym.agents.probe",
        "rehab_gym.agents.policies", "rehab_gym.agents.evaluate",
    )  # fmt: skip
    code = (
        f"import sys, importlib; [importlib.import_module(m) for m in {users!r}]; "
        "print(sorted(m for m in sys.modules "
        "if m in ('rehab_gym.envs.vector', 'rehab_gym.compiled.handover')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_population_centre_is_the_least_mean_of_the_maps() -> None:
    """A known answer: two maps whose means are least at one grid point."""
    from rehab_gym.oracle import population_center

    axes = [np.array([-1.0, 0.0, 1.0])] * 3
    m1 = np.ones((3, 3, 3))
    m2 = np.ones((3, 3, 3))
    m1[0, 2, 1] = 0.2  # patient 1 likes (-1, 1, 0)
    m2[0, 2, 1] = 0.9
    m2[2, 0, 0] = 0.4  # patient 2 likes (1, -1, -1), less strongly overall
    pc = population_center(axes, [m1, m2], ["a", "b"])
    assert pc.center == (-1.0, 1.0, 0.0)
    assert pc.mean_effort == pytest.approx(0.55) and pc.origin_effort == pytest.approx(1.0)


def test_the_population_command_refuses_other_sets(capsys) -> None:
    assert main(["population", "--patients", "test-000", "--out", "/dev/null"]) == 2
    assert "train patients only" in capsys.readouterr().err


def test_the_committed_population_comes_from_the_train_set() -> None:
    from rehab_gym.agents.policies import load_population

    data = load_population()
    assert len(data["patients"]) == 64
    assert all(p.startswith("train-") for p in data["patients"])
    assert data["mean_effort_truth"] < data["origin_mean_effort_truth"]


@pytest.mark.slow
def test_population_is_below_fixed_on_the_train_patients(report) -> None:
    """On the 64 train patients it was built from, whole 60 s v1 sessions at the
    population centre cost less on average than at the origin."""
    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.policies import FixedCircle, PopulationCircle
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
    from rehab_gym.physiology.patient import resolve_patients

    diffs = []
    for i, p in enumerate(resolve_patients("train")):
        env = RehabCircleV1Env(patients=p)
        fixed = run_episode(env, FixedCircle(env), i)[0].effort_truth
        pop = run_episode(env, PopulationCircle(env), i)[0].effort_truth
        diffs.append(pop - fixed)
    report(f"population - fixed on 64 train patients: mean {np.mean(diffs):+.4f}")
    assert np.mean(diffs) < 0


@pytest.mark.slow
def test_the_oracle_is_no_worse_than_its_grid_neighbours_on_validation(report, tmp_path) -> None:
    """On the validation patients, in the env itself: the oracle's 60 s session effort is
    no higher than that of the centres one grid step away on each axis."""
    from rehab_gym.agents.registry import DEFAULT_ORACLE_CACHE, session_oracle_table
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
    from rehab_gym.oracle import session_effort
    from rehab_gym.physiology.patient import resolve_patients

    patients = resolve_patients("validation")
    seeds = list(range(len(patients)))
    cache = tmp_path / "oracles.json"  # a copy: a run never rewrites the committed table
    shutil.copy(DEFAULT_ORACLE_CACHE, cache)
    table = session_oracle_table(patients, seeds, cache, env_kwargs={"session_s": 60.0}, jobs=2)
    margins = []
    for p, s in zip(patients, seeds, strict=True):
        o = table[p.patient_id]
        env = RehabCircleV1Env(patients=p)
        region, step = env.action_map.region, np.asarray(o["grid_step_m"])
        best = session_effort(env, np.asarray(o["center_m"]), s)[0]
        assert best == pytest.approx(o["effort_truth"], rel=1e-12)
        for axis in range(3):
            for sign in (-1, 1):
                c = np.asarray(o["center_m"], dtype=float)
                c[axis] = np.clip(c[axis] + sign * step[axis], region.lo[axis], region.hi[axis])
                if np.allclose(c, o["center_m"]):
                    continue
                other = session_effort(env, c, s)[0]
                margins.append(other - best)
                assert other >= best, (p.patient_id, axis, sign)
    report(f"oracle vs grid neighbours on validation: least margin {min(margins):+.5f}")


def test_the_committed_ground_truth_is_for_this_simulator() -> None:
    """The committed population centre and the oracles of the test and validation
    patients were computed on the simulator as it is: a change to the physics or the
    task without regenerating them (`rehab-gym population`, `make demo`) fails here."""
    from rehab_gym.agents.policies import load_population
    from rehab_gym.agents.registry import DEFAULT_ORACLE_CACHE, GroundTruthCache, ground_truth_key
    from rehab_gym.physiology.patient import resolve_patients
    from rehab_gym.sources import simulator_hash

    assert load_population()["simulator"] == simulator_hash("physics")
    store = GroundTruthCache(Path(DEFAULT_ORACLE_CACHE))
    for group in ("test", "validation"):
        for i, p in enumerate(resolve_patients(group)):
            key = ground_truth_key("session_oracle", p, seed=i, env={"session_s": 60.0})
            assert store.get(key) is not None, f"no committed v1 oracle for {p.patient_id}"
