"""Workspace figure: manipulability slices with the admissible region and Table 4 box."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from rehab_gym.geometry import Box
from rehab_gym.plots import save_figure
from rehab_gym.workspace import WorkspaceMap

#: (horizontal axis, vertical axis, sliced axis) for the three views
VIEWS = (
    (0, 2, 1, "top view, y = 0"),
    (0, 1, 2, "front view, z = 0"),
    (2, 1, 0, "side view, x = 0"),
)
NAMES = "xyz"


def plot_workspace(wmap: WorkspaceMap, box: Box, path: Path) -> None:
    rel = wmap.manipulability / wmap.home_manipulability
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), layout="constrained")
    for ax, (h, v, s, title) in zip(axes, VIEWS, strict=True):
        k = int(np.argmin(np.abs(wmap.axes[s])))
        sl: list[object] = [slice(None)] * 3
        sl[s] = k
        img = rel[tuple(sl)]
        adm = wmap.admissible[tuple(sl)].astype(float)
        if h > v:  # arrays are indexed [x, y, z]; put the horizontal axis first
            img, adm = img.T, adm.T
        hx, vx = wmap.axes[h] * 1e3, wmap.axes[v] * 1e3
        mesh = ax.pcolormesh(hx, vx, img.T, shading="nearest", cmap="viridis", vmin=0, vmax=1.6)
        ax.contour(hx, vx, adm.T, levels=[0.5], colors="w", linewidths=1.2)
        ax.add_patch(
            Rectangle(
                (box.lower[h] * 1e3, box.lower[v] * 1e3),
                (box.upper[h] - box.lower[h]) * 1e3,
                (box.upper[v] - box.lower[v]) * 1e3,
                fill=False,
                ec="r",
                lw=1.5,
            )
        )
        ax.set_xlabel(f"{NAMES[h]} (mm)")
        ax.set_ylabel(f"{NAMES[v]} (mm)")
        ax.set_title(title)
        ax.set_aspect("equal")
    fig.colorbar(mesh, ax=axes, shrink=0.85, label="manipulability / home value")
    fig.suptitle(
        "Device manipulability sqrt(det(J J^T)); white: admissible region; red: paper's Table 4 box"
    )
    save_figure(fig, path)
