"""The learning-curve figure of one run and of a folder of training seeds."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.plots.learning_curve import plot_learning_curve


def _evaluations(folder, steps, results, lengths=None) -> None:
    (folder / "eval").mkdir(parents=True)
    extra = {} if lengths is None else {"ep_lengths": np.full(np.shape(results), lengths)}
    np.savez(folder / "eval" / "evaluations.npz", timesteps=np.array(steps),
             results=np.array(results, dtype=float), **extra)  # fmt: skip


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


def test_runs_of_other_session_lengths_are_drawn_per_decision(tmp_path) -> None:
    """A run evaluated on sessions of 60 decisions beside one of 600 and references of
    600: every curve and line becomes the mean reward per decision; runs of the
    references' own length stay returns."""
    fine, coarse = tmp_path / "fine", tmp_path / "coarse"
    _evaluations(fine, [10, 20], [[-600.0, -660.0], [-540.0, -540.0]], lengths=600)
    _evaluations(coarse / "seed_0", [5, 10], [[-66.0], [-54.0]], lengths=60)
    _evaluations(coarse / "seed_1", [5, 10], [[-60.0], [-48.0]], lengths=60)
    same = plot_learning_curve(fine, {"fixed": -600.0}, tmp_path / "a.png", reference_decisions=600)
    assert same["per_decision"] is False and same["mean_return"] == [-630.0, -540.0]
    both = plot_learning_curve(
        [fine, coarse], {"fixed": -600.0}, tmp_path / "b.png", reference_decisions=600
    )
    assert both["per_decision"] is True
    assert both["curves"]["coarse"]["runs"]["seed_0"]["decisions"] == 60.0
    assert both["curves"]["fine"]["mean_return"] == [-630.0, -540.0]  # the record, unscaled
    assert (tmp_path / "b.png").stat().st_size > 10_000
    from rehab_gym.plots.learning_curve import _per_decision, learning_curves

    scaled = _per_decision(learning_curves(coarse))
    assert scaled["mean_return"] == pytest.approx([-1.05, -0.85])
    assert scaled["runs"]["seed_1"]["mean_return"] == pytest.approx([-1.0, -0.8])
    assert scaled["timesteps"] == pytest.approx([5 / 60, 10 / 60])  # training sessions
    mixed = tmp_path / "mixed"
    _evaluations(mixed / "seed_0", [5], [[-60.0]], lengths=60)
    _evaluations(mixed / "seed_1", [5], [[-600.0]], lengths=600)
    with pytest.raises(ValueError, match=r"one run evaluated sessions of \[60.0, 600.0\]"):
        _per_decision(learning_curves(mixed))
    old = tmp_path / "old"
    _evaluations(old, [10], [[-5.0]])  # no ep_lengths recorded
    with pytest.raises(ValueError, match="do not record their sessions' decisions"):
        plot_learning_curve([old, coarse], {}, tmp_path / "c.png", reference_decisions=600)


def test_runs_on_the_ground_truth_reward_are_not_drawn_against_the_envs_returns(tmp_path) -> None:
    """A run of ``reward: ground_truth`` (its ``run_config.json`` says so) has validation
    returns in gap units: refused beside references or runs on the env's reward, drawn
    on its own."""
    gt, env = tmp_path / "gt", tmp_path / "env"
    _evaluations(gt / "seed_0", [10, 20], [[-150.0], [-140.0]], lengths=600)
    (gt / "seed_0" / "run_config.json").write_text('{"reward": "ground_truth"}')
    _evaluations(env, [10, 20], [[-580.0], [-570.0]], lengths=600)
    (env / "run_config.json").write_text('{"reward": "observed"}')
    with pytest.raises(ValueError, match="gt: trained on the ground-truth reward"):
        plot_learning_curve(gt, {"fixed": -586.0}, tmp_path / "a.png")
    with pytest.raises(ValueError, match="gt: trained on the ground-truth reward"):
        plot_learning_curve([env, gt], {}, tmp_path / "b.png")
    alone = plot_learning_curve(gt, {}, tmp_path / "c.png")
    assert alone["reward"] == "ground_truth" and alone["mean_return"] == [-150.0, -140.0]
    beside = plot_learning_curve(env, {"fixed": -586.0}, tmp_path / "d.png")
    assert beside["reward"] == "observed"


def test_compare_refuses_a_ground_truth_run_before_any_session(
    tmp_path, capsys, monkeypatch
) -> None:
    """``compare --learning-curve`` always draws the compared policies' returns, so a
    ground-truth run is refused at once, in one line, before a session runs."""
    import rehab_gym.agents.compare
    from rehab_gym.cli import main

    def no_sessions(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("the comparison ran")

    monkeypatch.setattr(rehab_gym.agents.compare, "compare", no_sessions)
    gt = tmp_path / "gt"
    _evaluations(gt / "seed_0", [10], [[-150.0]], lengths=600)
    (gt / "seed_0" / "run_config.json").write_text('{"reward": "ground_truth"}')
    code = main([
        "compare", "--env", "RehabCircle-v1", "--patients", "test", "--policies", "fixed",
        "--plots", str(tmp_path / "plots"), "--out", str(tmp_path / "c.json"),
        "--learning-curve", str(gt),
    ])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--learning-curve gt: trained on the ground-truth reward" in err
    assert "Traceback" not in err and not (tmp_path / "c.json").exists()
