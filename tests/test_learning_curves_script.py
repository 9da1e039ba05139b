"""``scripts/learning_curves.py``: two multi-seed runs' curves and summaries side by side,
with an exact permutation test of known answers."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "learning_curves.py"
_spec = importlib.util.spec_from_file_location("learning_curves_script", SCRIPT)
assert _spec is not None and _spec.loader is not None
curves = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(curves)


def _seed(folder: Path, steps: list[int], means: list[float]) -> None:
    (folder / "eval").mkdir(parents=True)
    results = np.array([[m - 1.0, m + 1.0] for m in means])  # two sessions, mean m
    np.savez(folder / "eval" / "evaluations.npz", timesteps=np.array(steps), results=results)


def test_the_permutation_test_counts_the_splits_as_large_as_the_observed_one() -> None:
    # 20 splits of six values into two threes; only {1,2,3} | {4,5,6} and its mirror
    # differ by 3, the largest possible
    assert curves.permutation_p(np.array([1.0, 2, 3]), np.array([4.0, 5, 6])) == pytest.approx(0.1)
    # equal means: every split differs at least as much
    assert curves.permutation_p(np.array([1.0, 3, 5]), np.array([2.0, 3, 4])) == 1.0
    # {1,2,4} | {3,5,6}: |7/3 - 14/3| = 7/3; as large: itself, {1,2,3}, their mirrors
    assert curves.permutation_p(np.array([1.0, 2, 4]), np.array([3.0, 5, 6])) == pytest.approx(0.2)


def test_the_runs_are_compared_at_the_evaluations_every_seed_reached(tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    _seed(a / "seed_0", [10, 20, 30], [-5.0, -3.0, -1.0])
    _seed(a / "seed_1", [10, 20], [-7.0, -2.0])  # stopped early: 30 is left out
    _seed(b / "seed_0", [10, 20], [-6.0, -4.0])
    _seed(b / "seed_1", [10, 20], [-4.0, -6.0])
    out = curves.compare_runs(a, b)
    assert [p["decisions"] for p in out["points"]] == [10, 20]
    first = out["points"][0]
    assert first["a"] == [-6.0, -7.0, -5.0] and first["b"] == [-5.0, -6.0, -4.0]
    assert first["difference"] == -1.0
    # best: a's seeds -3 (at 20; 30 is not shared), -2; b's -4, -4
    assert out["summaries"]["best"]["a"] == [-3.0, -2.0]
    assert out["summaries"]["best"]["b"] == [-4.0, -4.0]
    assert out["summaries"]["mean_of_evaluations"]["a"] == [-4.0, -4.5]
    assert out["summaries"]["best"]["difference"] == pytest.approx(1.5)


def test_a_run_of_one_seed_is_refused_with_its_name(tmp_path, capsys) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    _seed(a / "seed_0", [10], [-1.0])
    _seed(a / "seed_1", [10], [-2.0])
    _seed(b / "seed_0", [10], [-1.0])
    assert curves.main([str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert "needs at least two seeds" in err and str(b) in err
