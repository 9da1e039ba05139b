"""Learning curve of a training run against the hand-written policies' returns."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from rehab_gym.plots import save_figure


def plot_learning_curve(
    run_dir: Path, references: dict[str, float], path: Path, patients: str = "validation"
) -> dict[str, Any]:
    """Plot ``run_dir/eval/evaluations.npz`` with horizontal lines for ``references``."""
    npz = Path(run_dir) / "eval" / "evaluations.npz"
    if not npz.exists():
        raise ValueError(f"no evaluations in {run_dir} (expected {npz})")
    data = np.load(npz)
    steps, results = data["timesteps"], data["results"]
    mean, sd = results.mean(axis=1), results.std(axis=1)
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    ax.plot(
        steps, mean, "o-", color="C0", label=f"{Path(run_dir).name} (mean of {results.shape[1]})"
    )
    ax.fill_between(steps, mean - sd, mean + sd, color="C0", alpha=0.2)
    for i, (name, value) in enumerate(references.items()):
        ax.axhline(value, color=f"C{i + 1}", ls="--", label=f"{name} ({value:.0f})")
    ax.set_xlabel("environment decisions (0.1 s each)")
    ax.set_ylabel(f"episode return on {patients} patients")
    ax.set_title("learning curve: periodic evaluation during training")
    ax.legend(fontsize=8)
    save_figure(fig, path)
    return {"timesteps": steps.tolist(), "mean_return": mean.tolist(), "plot": str(path)}
