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


def test_effort_maps_table_gives_every_length_in_mm(capsys) -> None:
    assert main(["effort-map", "--grid", "2", "2", "2"]) == 0
    rows = dict(
        (line[:40].strip(), line[40:].strip()) for line in capsys.readouterr().out.splitlines()
    )
    assert rows["circle"] == "r = 50.0 mm at 10.0 rad/s, horizontal"
    # the centre region of a 50 mm circle in Table 4's box: x and z shrunk by 50 mm
    assert rows["centres searched"].endswith(
        "in x -20.0..+20.0, y -60.0..+70.0, z -20.0..+15.0 mm"
    ), rows["centres searched"]


def test_a_radius_too_large_for_the_box_is_refused_before_any_circle(capsys, monkeypatch) -> None:
    import rehab_gym.oracle

    def never(*_a, **_k):
        raise AssertionError("the map was started")

    monkeypatch.setattr(rehab_gym.oracle, "effort_map", never)
    assert main(["effort-map", "--radius", "0.07"]) == 2
    err = capsys.readouterr().err.strip()
    # Table 4's box: x -70..+70 mm, z -70..+65 mm, so a horizontal circle of at most 67.5 mm
    assert err.endswith(
        "does not fit in the admissible box (x -70..+70 mm, z -70..+65 mm): at most 0.0675 m"
    ), err
    assert "Box(" not in err and len(err.splitlines()) == 1


def test_assess_prints_its_effort_plainly(capsys, tmp_path) -> None:
    assert main(["assess", "--out", str(tmp_path / "r.npz"), "--duration", "1"]) == 0
    rows = dict(
        line.rsplit("  ", 1) for line in capsys.readouterr().out.splitlines() if "  " in line
    )
    value = rows["effort_truth (mean squared activation)"].strip()
    exact = run_json(capsys, "assess", "--out", str(tmp_path / "j.npz"), "--duration", "1")
    # the same session's effort (same seed), to 4 significant digits: 0.005912, not 0.0059123...
    assert value == f"{exact['effort_truth']:.4g}" != str(exact["effort_truth"]), value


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
