"""The learning-curve figure of one run and of a folder of training seeds."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.plots.learning_curve import plot_learning_curve


def _evaluations(folder, steps, results) -> None:
    (folder / "eval").mkdir(parents=True)
    np.savez(folder / "eval" / "evaluations.npz", timesteps=np.array(steps),
             results=np.array(results, dtype=float))  # fmt: skip


def test_one_run_and_the_mean_over_seeds_at_the_evaluations_they_share(tmp_path) -> None:
    run = tmp_path / "single"
    _evaluations(run, [10, 20], [[-3.0, -5.0], [-1.0, -1.0]])
    one = plot_learning_curve(run, {"fixed": -4.0}, tmp_path / "one.png")
    assert one["timesteps"] == [10, 20] and one["mean_return"] == [-4.0, -1.0]
    seeds = tmp_path / "seeds"
    _evaluations(seeds / "seed_0", [10, 20, 30], [[-6.0], [-4.0], [-2.0]])
    _evaluations(seeds / "seed_1", [10, 20], [[-2.0], [-2.0]])  # stopped early
    _evaluations(seeds / "seed_10", [10, 20], [[-1.0], [0.0]])
    out = plot_learning_curve(seeds, {}, tmp_path / "seeds.png")
    assert list(out["runs"]) == ["seed_0", "seed_1", "seed_10"]  # numeric order
    assert out["timesteps"] == [10, 20]
    assert out["mean_return"] == pytest.approx([-3.0, -2.0])
    assert (tmp_path / "seeds.png").stat().st_size > 10_000
    both = plot_learning_curve([run, seeds], {"fixed": -4.0}, tmp_path / "both.png")
    assert list(both["curves"]) == ["single", "seeds"] and "timesteps" not in both
    assert both["curves"]["seeds"]["mean_return"] == pytest.approx([-3.0, -2.0])
    with pytest.raises(ValueError, match="no evaluations in"):
        plot_learning_curve(tmp_path / "nothing", {}, tmp_path / "x.png")
