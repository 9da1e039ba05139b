"""Learning curves of training runs, or of their seeds, against the compared policies' returns."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from rehab_gym.plots import save_figure

EVALUATIONS = Path("eval") / "evaluations.npz"


def _runs(run_dir: Path) -> dict[str, Path]:
    """The evaluation files of a run folder (``name -> npz``): its own, or one per
    ``seed_<s>`` folder (``rehab-gym train --seeds``), in seed order."""
    own = run_dir / EVALUATIONS
    if own.exists():
        return {run_dir.name: own}
    seeds = sorted(
        (p for p in run_dir.glob("seed_*") if (p / EVALUATIONS).exists()),
        key=lambda p: int(p.name.removeprefix("seed_")) if p.name[5:].isdigit() else -1,
    )
    if not seeds:
        raise ValueError(f"no evaluations in {run_dir} (expected {own} or seed_<s>/{EVALUATIONS})")
    return {p.name: p / EVALUATIONS for p in seeds}


def ground_truth_runs(run_dirs: Path | Sequence[Path]) -> list[str]:
    """The folders among ``run_dirs`` with a run trained on the ground-truth reward
    (``reward: ground_truth`` in a ``run_config.json``), whose validation returns are
    not on the env's scale."""
    dirs = [Path(run_dirs)] if isinstance(run_dirs, str | Path) else [Path(d) for d in run_dirs]
    return [
        d.name for d in dirs if any(_reward_of(npz) == "ground_truth" for npz in _runs(d).values())
    ]


def _reward_of(npz: Path) -> str:
    """What a run's evaluation returns are in: ``observed`` (the env's reward) or
    ``ground_truth``, from the ``run_config.json`` beside its ``eval/`` folder."""
    record = npz.parents[1] / "run_config.json"
    settings = json.loads(record.read_text("utf-8")) if record.exists() else {}
    return str(settings.get("reward", "observed"))


#: why a ground-truth run is not drawn against the env's returns
GROUND_TRUTH_REFUSED = (
    "trained on the ground-truth reward (reward: ground_truth), whose validation returns "
    "are in units of each patient's effort gap, not on the scale of the env's returns; "
    "draw such runs on their own, or compare their models with rehab-gym compare"
)


def learning_curves(run_dir: Path) -> dict[str, Any]:
    """A run folder's evaluations: per run (the folder itself, or each seed) the
    evaluation steps and mean returns, and their mean over the runs at the steps every
    run reached."""
    curves: dict[str, dict[str, list[float]]] = {}
    for name, npz in _runs(Path(run_dir)).items():
        data = np.load(npz)
        curves[name] = {
            "reward": _reward_of(npz),
            "timesteps": data["timesteps"].tolist(),
            "mean_return": data["results"].mean(axis=1).tolist(),
            "sd_return": data["results"].std(axis=1).tolist(),
            "sessions": int(data["results"].shape[1]),
            # decisions in an evaluation session (SB3 records each episode's length)
            "decisions": (
                float(np.mean(data["ep_lengths"])) if "ep_lengths" in data.files else None
            ),
        }
    common = sorted(set.intersection(*(set(c["timesteps"]) for c in curves.values())))
    mean = np.mean(
        [[dict(zip(c["timesteps"], c["mean_return"], strict=True))[t] for t in common]
         for c in curves.values()], axis=0,
    )  # fmt: skip
    return {"runs": curves, "timesteps": common, "mean_return": mean.tolist()}


def plot_learning_curve(
    run_dirs: Path | Sequence[Path],
    references: dict[str, float],
    path: Path,
    patients: str = "validation",
    reference_decisions: float | None = None,
) -> dict[str, Any]:
    """Plot the periodic evaluations of each of ``run_dirs`` with horizontal lines for
    ``references``. A folder of seeds (``seed_<s>/eval/evaluations.npz``) is drawn seed
    by seed, faint, with the mean over its seeds bold; one run with its spread over the
    evaluation's sessions. Returns the curves (:func:`learning_curves`) by folder name,
    and for a single folder its curve's keys at the top level too.

    ``reference_decisions`` is the references' decisions a session. Where a run's
    evaluation sessions had another number (a model trained at longer decisions), a
    session's return is no longer on the references' scale, so every curve and line is
    drawn as the mean reward per decision instead (``per_decision`` in the result)."""
    dirs = [Path(run_dirs)] if isinstance(run_dirs, str | Path) else [Path(d) for d in run_dirs]
    fig, ax = plt.subplots(figsize=(10, 4.5), layout="constrained")
    out: dict[str, Any] = {"curves": {}, "plot": str(path)}
    found = {run_dir.name: learning_curves(run_dir) for run_dir in dirs}
    rewards = {r["reward"] for c in found.values() for r in c["runs"].values()}
    ground_truth = sorted(
        n for n, c in found.items() if any(r["reward"] != "observed" for r in c["runs"].values())
    )
    if ground_truth and (len(rewards) > 1 or references):
        raise ValueError(f"{', '.join(ground_truth)}: {GROUND_TRUTH_REFUSED}")
    (out["reward"],) = rewards  # one kind, by the check above
    lengths = {r["decisions"] for c in found.values() for r in c["runs"].values()}
    per_decision = reference_decisions is not None and lengths != {float(reference_decisions)}
    if per_decision and None in lengths:
        raise ValueError(
            "the runs' evaluations do not record their sessions' decisions (ep_lengths), "
            "so returns of sessions of different lengths cannot be put on one scale"
        )
    out["per_decision"] = per_decision
    for k, run_dir in enumerate(dirs):
        color = f"C{k}"
        c = found[run_dir.name]
        out["curves"][run_dir.name] = c
        if per_decision:
            c = _per_decision(c)
        runs = c["runs"]
        if len(runs) == 1:
            r = next(iter(runs.values()))
            steps, mean, sd = (
                np.asarray(r[key]) for key in ("timesteps", "mean_return", "sd_return")
            )
            ax.plot(steps, mean, "o-", color=color,
                    label=f"{run_dir.name} (mean of {r['sessions']} sessions)")  # fmt: skip
            ax.fill_between(steps, mean - sd, mean + sd, color=color, alpha=0.2)
            continue
        for r in runs.values():
            ax.plot(r["timesteps"], r["mean_return"], ".-", color=color, alpha=0.3, lw=1)
        label = f"{run_dir.name}: mean over {len(runs)} seeds (faint: each seed)"
        ax.plot(c["timesteps"], c["mean_return"], "o-", color=color, lw=2.2, label=label)
    if len(dirs) == 1:
        out.update(out["curves"][dirs[0].name])
    for i, (name, value) in enumerate(references.items()):
        if per_decision:
            value = value / float(reference_decisions)  # type: ignore[arg-type]
        text = f"{value:.3f}" if per_decision else f"{value:.0f}"
        ax.axhline(value, color=f"C{len(dirs) + i}", ls="--", lw=1, label=f"{name} ({text})")
    if per_decision:
        ax.set_xlabel("training sessions (a run's decisions / its decisions a session)")
        ax.set_ylabel(f"mean reward per decision, mean over {patients} sessions")
    else:
        ax.set_xlabel("environment decisions (0.1 s each)")
        what = "ground-truth return (in gaps)" if ground_truth else "episode return"
        ax.set_ylabel(f"{what}, mean over {patients} sessions")
    ax.set_title("learning curves: periodic evaluation during training")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, path)
    return out


def _per_decision(curves: dict[str, Any]) -> dict[str, Any]:
    """:func:`learning_curves`' returns divided by the run's decisions a session, and its
    evaluation steps turned into training sessions the same way (for the plot). The
    seeds of one run are sessions of one configuration, of one length."""
    lengths = {r["decisions"] for r in curves["runs"].values()}
    if len(lengths) != 1:
        raise ValueError(f"the seeds of one run evaluated sessions of {sorted(lengths)} decisions")
    n = lengths.pop()
    runs = {
        name: {
            **r,
            "timesteps": [t / n for t in r["timesteps"]],
            "mean_return": [v / n for v in r["mean_return"]],
            "sd_return": [v / n for v in r["sd_return"]],
        }
        for name, r in curves["runs"].items()
    }
    return {
        "runs": runs,
        "timesteps": [t / n for t in curves["timesteps"]],
        "mean_return": [v / n for v in curves["mean_return"]],
    }
