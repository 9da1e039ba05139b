"""Learning curve of a training run, or of its seeds, against the compared policies' returns."""

from __future__ import annotations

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


def plot_learning_curve(
    run_dir: Path, references: dict[str, float], path: Path, patients: str = "validation"
) -> dict[str, Any]:
    """Plot the periodic evaluations of ``run_dir`` with horizontal lines for
    ``references``. A folder of seeds (``seed_<s>/eval/evaluations.npz``) is drawn seed
    by seed, with the mean over the seeds at the evaluations they all reached."""
    runs = _runs(Path(run_dir))
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    curves: dict[str, dict[str, list[float]]] = {}
    for i, (name, npz) in enumerate(runs.items()):
        data = np.load(npz)
        steps, results = data["timesteps"], data["results"]
        mean = results.mean(axis=1)
        curves[name] = {"timesteps": steps.tolist(), "mean_return": mean.tolist()}
        label = f"{name} (mean of {results.shape[1]} sessions)"
        if len(runs) == 1:
            ax.plot(steps, mean, "o-", color="C0", label=label)
            ax.fill_between(steps, mean - results.std(axis=1), mean + results.std(axis=1),
                            color="C0", alpha=0.2)  # fmt: skip
        else:
            ax.plot(steps, mean, ".-", color="C0", alpha=0.35, lw=1, label=label if i == 0 else
                    None)  # fmt: skip
    out: dict[str, Any] = {"runs": curves, "plot": str(path)}
    if len(runs) == 1:
        out.update(next(iter(curves.values())))
    else:
        common = sorted(set.intersection(*(set(c["timesteps"]) for c in curves.values())))
        steps = np.asarray(common)
        mean = np.mean(
            [[dict(zip(c["timesteps"], c["mean_return"], strict=True))[t] for t in common]
             for c in curves.values()], axis=0,
        )  # fmt: skip
        ax.plot(steps, mean, "o-", color="C0", lw=2.2, label=f"mean over {len(runs)} seeds")
        out.update({"timesteps": steps.tolist(), "mean_return": mean.tolist()})
    for i, (name, value) in enumerate(references.items()):
        ax.axhline(value, color=f"C{i + 1}", ls="--", label=f"{name} ({value:.0f})")
    ax.set_xlabel("environment decisions (0.1 s each)")
    ax.set_ylabel(f"episode return on {patients} patients")
    title = Path(run_dir).name if len(runs) > 1 else "periodic evaluation during training"
    ax.set_title(f"learning curve: {title}")
    ax.legend(fontsize=7)
    save_figure(fig, path)
    return out
