"""Tracking figure: desired vs actual per axis and the force per joint (paper figs. 2-9)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from rehab_gym.device.physics import CONTINUOUS_TORQUE_NM, PEAK_TORQUE_NM
from rehab_gym.plots import save_figure
from rehab_gym.tracking import TrackingResult


def plot_tracking(result: TrackingResult, path: Path, settle_time: float = 1.0) -> None:
    t = result.time
    fig, axes = plt.subplots(4, 2, figsize=(12, 10), sharex=True)
    for i, name in enumerate("xyz"):
        ax = axes[i, 0]
        ax.plot(t, result.desired[:, i] * 1e3, lw=1.0, color="0.55", label="desired")
        ax.plot(t, result.position[:, i] * 1e3, lw=0.8, color="C0", ls="--", label="actual")
        ax.set_ylabel(f"{name} (mm)")
        if i == 0:
            ax.legend(loc="upper right", fontsize=8)
            ax.set_title(f"{result.trajectory}: tip position (device frame)")
        ax = axes[i, 1]
        ax.plot(t, result.torque[:, i] * 1e3, lw=0.7, color=f"C{i + 1}")
        for s in (-1, 1):
            ax.axhline(s * PEAK_TORQUE_NM * 1e3, color="r", lw=0.6, ls=":")
            ax.axhline(s * CONTINUOUS_TORQUE_NM * 1e3, color="0.6", lw=0.6, ls=":")
        ax.set_ylabel(f"tau{i + 1} (mN m)")
        if i == 0:
            ax.set_title("joint torque (red: peak limit, grey: continuous rating)")
    err = np.linalg.norm(result.error, axis=1) * 1e3
    axes[3, 0].plot(t, err, lw=0.7, color="C0")
    axes[3, 0].axvline(settle_time, color="0.6", ls=":", lw=0.8)
    axes[3, 0].set_yscale("log")
    axes[3, 0].set_ylabel("|error| (mm)")
    axes[3, 0].set_xlabel("time (s)")
    fmag = np.linalg.norm(result.force, axis=1)
    for i, name in enumerate("xyz"):
        axes[3, 1].plot(t, result.force[:, i], lw=0.5, label=f"F{name}")
    axes[3, 1].plot(t, fmag, lw=0.7, color="k", label="|F|")
    after = t >= settle_time
    if np.any(after):  # the start-up transient near home can be far larger; keep it off-scale
        top = 1.15 * float(np.max(fmag[after]))
        axes[3, 1].set_ylim(-top, top)
    axes[3, 1].set_ylabel("tip force F = J^-T tau (N)")
    axes[3, 1].set_xlabel("time (s)")
    axes[3, 1].legend(loc="upper right", fontsize=7, ncol=4)
    fig.tight_layout()
    save_figure(fig, path)
