"""The patient-facing commands: track --patient, effort-map, assess."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from rehab_gym.cli import main
from rehab_gym.oracle import CircleEvaluator, centre_region
from rehab_gym.physiology.patient import get_patient
from rehab_gym.recording import Recording


def run_json(capsys, *args: str) -> dict:
    assert main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_track_with_a_patient(capsys) -> None:
    out = run_json(capsys, "track", "--patient", "default", "--duration", "2")
    assert out["patient"] == "default"
    assert 0 < out["effort_truth"] < 1
    assert out["rmse_mm"]["total"] < 5.0


def test_effort_map_json(capsys, tmp_path) -> None:
    plot = tmp_path / "map.png"
    out = run_json(capsys, "effort-map", "--grid", "2", "2", "2", "--plot", str(plot))
    assert out["patient"] == "default" and out["radius_m"] == 0.05
    # the oracle is no worse (within 1 %) than centres the search never evaluated: random
    # points of the centre region and 3 mm steps from the oracle, same patient and seed
    oracle = out["oracle"]
    evaluator = CircleEvaluator(get_patient("default"), radius=0.05, omega=10.0, seed=0)
    assert evaluator(tuple(oracle["center_m"])).effort_truth == oracle["effort_truth"]
    region = centre_region(0.05)
    rng = np.random.default_rng(0)
    probes = list(rng.uniform(region.lo, region.hi, (12, 3)))
    for axis, step in itertools.product(range(3), (-0.003, 0.003)):
        probe = np.array(oracle["center_m"])
        probe[axis] = np.clip(probe[axis] + step, region.lo[axis], region.hi[axis])
        probes.append(probe)
    evaluated = np.array([c["center_m"] for c in out["circles"]])
    for probe in probes:
        if np.min(np.linalg.norm(evaluated - probe, axis=1)) < 1e-9:
            continue  # evaluated already (a step clipped back onto the oracle)
        effort = evaluator(probe).effort_truth
        assert oracle["effort_truth"] <= 1.01 * effort, (probe, effort, oracle)
    assert out["worst_to_best_effort_ratio"] >= 1.0
    assert len(out["circles"]) == out["circles_evaluated"] >= 9
    assert plot.stat().st_size > 10_000


def test_assess_writes_a_valid_recording(capsys, tmp_path) -> None:
    path = tmp_path / "session.npz"
    out = run_json(capsys, "assess", "--out", str(path), "--duration", "2", "--seed", "3")
    rec = Recording.load(path)
    assert out["emg_samples"] == rec.emg_time_s.size == 400
    assert rec.device_time_s.size == 2000
    assert rec.emg_raw.dtype == np.int8
    assert rec.metadata["source"] == "simulated"
    assert rec.metadata["seed"] == 3 and len(rec.metadata["emg_mvc_counts"]) == 8


@pytest.mark.parametrize(
    "args, needle",
    [
        (("track", "--patient", "nobody"), "unknown patient"),
        (("effort-map", "--patient", "test-999"), "has 24 patients"),
        (("effort-map", "--radius", "0.09"), "does not fit"),
        (("assess", "--out", "x.txt"), "use a .npz file name"),
    ],
)
def test_user_errors(capsys, args, needle) -> None:
    assert main(list(args)) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
