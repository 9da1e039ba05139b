"""Effort-map figure: x-z slices of the ground-truth effort and its gradient, per height.

Like the paper's figures 12 and 14, but of the simulator's ground truth: each panel is
one height of the coarse grid, coloured by effort, with arrows along the descent
direction; refinement points are dots and the oracle a star, on the nearest panel.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from rehab_gym.oracle import EffortMap
from rehab_gym.plots import save_figure


def plot_effort_map(emap: EffortMap, path: Path) -> None:
    if emap.grid_axes is None or emap.grid_effort is None:
        raise ValueError("the effort map has no coarse grid to plot")
    gx, gy, gz = emap.grid_axes
    eff = emap.grid_effort
    vmin, vmax = float(np.min(eff)), float(np.max(eff))
    ncol = min(3, len(gy))
    nrow = int(np.ceil(len(gy) / ncol))
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(4.2 * ncol, 3.9 * nrow), squeeze=False, layout="constrained"
    )
    centers = np.array([c.center for c in emap.circles])
    on_grid = np.array(
        [
            all(np.isclose(a, v).any() for a, v in zip(emap.grid_axes, c, strict=True))
            for c in centers
        ]
    )
    centers = centers[~on_grid]
    nearest = np.argmin(np.abs(centers[:, 1:2] - gy[None, :]), axis=1)
    best = emap.oracle
    best_level = int(np.argmin(np.abs(gy - best.center[1])))
    mesh = None
    for j, ax in enumerate(axes.ravel()):
        if j >= len(gy):
            ax.axis("off")
            continue
        img = eff[:, j, :].T  # rows z, columns x
        mesh = ax.pcolormesh(
            gx * 1e3, gz * 1e3, img, shading="nearest", cmap="magma_r", vmin=vmin, vmax=vmax
        )
        dz, dx = np.gradient(img, gz, gx)
        xx, zz = np.meshgrid(gx, gz)
        ax.quiver(xx * 1e3, zz * 1e3, -dx, -dz, color="c", angles="xy")
        extra = centers[nearest == j]
        ax.plot(extra[:, 0] * 1e3, extra[:, 2] * 1e3, "k.", ms=3)
        if j == best_level:
            ax.plot(
                best.center[0] * 1e3,
                best.center[2] * 1e3,
                "g*",
                ms=16,
                label=f"oracle (y = {best.center[1] * 1e3:+.1f} mm)",
            )
            ax.legend(loc="lower right", fontsize=8)
        ax.set_title(f"y = {gy[j] * 1e3:+.0f} mm")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_aspect("equal")
    assert mesh is not None
    fig.colorbar(mesh, ax=axes, shrink=0.8, label="effort (mean squared activation)")
    fig.suptitle(
        f"{emap.patient_id}: effort of the r = {emap.radius_m} m circle by centre; "
        "arrows: descent direction; dots: refinement"
    )
    save_figure(fig, path)
