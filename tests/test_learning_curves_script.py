"""``scripts/learning_curves.py``: two multi-seed runs' curves and summaries side by side,
with an exact permutation test of known answers."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "learning_curves.py"
_spec = importlib.util.spec_from_file_location("learning_curves_script", SCRIPT)
assert _spec is not None and _spec.loader is not None
curves = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(curves)


def _seed(folder: Path, steps: list[int], means: list[float], lengths: int = 600) -> None:
    (folder / "eval").mkdir(parents=True)
    results = np.array([[m - 1.0, m + 1.0] for m in means])  # two sessions, mean m
    np.savez(folder / "eval" / "evaluations.npz", timesteps=np.array(steps), results=results,
             ep_lengths=np.full(results.shape, lengths))  # fmt: skip


def test_the_permutation_test_counts_the_splits_as_large_as_the_observed_one() -> None:
    p = curves.permutation_p
    # 20 splits of six values into two threes; only {1,2,3} | {4,5,6} and its mirror
    # differ by 3, the largest possible
    assert p(np.array([1.0, 2, 3]), np.array([4.0, 5, 6])) == pytest.approx(0.1)
    # equal means: every split differs at least as much
    assert p(np.array([1.0, 3, 5]), np.array([2.0, 3, 4])) == 1.0
    # {1,2,4} | {3,5,6}: |7/3 - 14/3| = 7/3; as large: itself, {1,2,3}, their mirrors
    assert p(np.array([1.0, 2, 4]), np.array([3.0, 5, 6])) == pytest.approx(0.2)
    # the same in tenths, where splits of equal sums differ in the last bits: the 14
    # splits of sum <= 0.9 or >= 1.2 count, those equal to the observed 0.9 among them
    assert p(np.array([0.1, 0.3, 0.5]), np.array([0.2, 0.4, 0.6])) == pytest.approx(0.7)
    # groups of 2 and 3: of the 10 splits, {4,5} | {1,2,3} and {1,2} | {3,4,5} differ
    # by 2.5 (4.5 - 2 and 4 - 1.5), every other by less
    assert p(np.array([4.0, 5]), np.array([1.0, 2, 3])) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="non-finite"):
        p(np.array([1.0, np.nan, 3]), np.array([4.0, 5, 6]))
    with pytest.raises(ValueError, match="155,117,520 splits"):  # C(30, 15)
        p(np.arange(15.0), np.arange(15.0))


def test_the_runs_are_compared_at_the_evaluations_every_seed_reached(tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    _seed(a / "seed_0", [10, 20, 30], [-5.0, -3.0, -1.0])
    _seed(a / "seed_1", [10, 20], [-7.0, -2.0])  # stopped early: 30 is left out
    _seed(b / "seed_0", [10, 20], [-6.0, -4.0])
    _seed(b / "seed_1", [10, 20], [-4.0, -6.0])
    out = curves.compare_runs(a, b)
    assert [p["decisions"] for p in out["points"]] == [10, 20] and out["left_out"] == [30]
    first = out["points"][0]
    assert first["runs"] == {"a": [-6.0, -7.0, -5.0], "b": [-5.0, -6.0, -4.0]}
    assert first["difference"] == -1.0
    # best: a's seeds -3 (at 20; 30 is not shared), -2; b's -4, -4
    best, mean = out["summaries"]["best"], out["summaries"]["mean_of_evaluations"]
    assert best["runs"] == {"a": [-3.0, -2.0], "b": [-4.0, -4.0]}
    assert best["difference"] == pytest.approx(1.5)
    assert mean["runs"] == {"a": [-4.0, -4.5], "b": [-5.0, -5.0]}
    assert mean["difference"] == pytest.approx(0.75)
    # 6 splits of {-4, -4.5, -5, -5}: those differing by 0.75 are a's and b's own
    assert mean["permutation_p"] == pytest.approx(2 / 6)


def test_welchs_p_is_the_t_distributions_with_welchs_degrees_of_freedom(tmp_path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    for k, (x, y) in enumerate(zip([1.0, 2, 3], [2.0, 4, 6], strict=True)):
        _seed(a / f"seed_{k}", [10], [x])
        _seed(b / f"seed_{k}", [10], [y])
    # by hand: variances 1 and 4, standard error sqrt(5/3), t = -2 / sqrt(5/3);
    # Welch-Satterthwaite: (5/3)^2 / ((1/3)^2 / 2 + (4/3)^2 / 2) = 50/17 degrees of freedom
    t, dof = -2 / np.sqrt(5 / 3), 50 / 17
    expected = 2 * stats.t.sf(abs(t), dof)
    assert curves.compare_runs(a, b)["points"][0]["welch_p"] == pytest.approx(expected, rel=1e-9)
    assert expected != pytest.approx(2 * stats.t.sf(abs(t), 4), rel=1e-3)  # not Student's


def test_runs_not_on_one_scale_or_of_one_seed_are_refused_with_their_names(
    tmp_path, capsys
) -> None:
    a, b, c, d = (tmp_path / n for n in "abcd")
    for k in (0, 1):
        _seed(a / f"seed_{k}", [10], [-1.0 - k])
        _seed(c / f"seed_{k}", [10], [-1.0 - k], lengths=60)  # 1 s decisions
        _seed(d / f"seed_{k}", [20], [-1.0 - k])
    _seed(b / "seed_0", [10], [-1.0])
    assert curves.main([str(a), str(b)]) == 2
    err = capsys.readouterr().err
    assert "needs at least two seeds" in err and str(b) in err
    with pytest.raises(ValueError, match="not on one scale"):
        curves.compare_runs(a, c)
    with pytest.raises(ValueError, match="share no evaluation"):
        curves.compare_runs(a, d)
    shutil.copytree(a, tmp_path / "elsewhere" / "a")
    with pytest.raises(ValueError, match="different folder names"):
        curves.compare_runs(a, tmp_path / "elsewhere" / "a")
    np.savez(a / "seed_1" / "eval" / "evaluations.npz", timesteps=np.array([10]),
             results=np.array([[np.nan, 1.0]]), ep_lengths=np.full((1, 2), 600))  # fmt: skip
    with pytest.raises(ValueError, match="not finite"):
        curves.compare_runs(a, d)
