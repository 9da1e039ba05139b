"""Comparison figures: circles on the effort field, effort over the session, tracking."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from rehab_gym import paper
from rehab_gym.plots import save_figure

COLORS = {"FixedCircle": "0.4", "NestedPolynomialBaseline": "C1", "Oracle": "C2"}


def _color(name: str, i: int) -> str:
    return COLORS.get(name, f"C{3 + i}")


def plot_comparison(comp: Any, folder: Path, max_patients: int = 4) -> list[Path]:
    folder = Path(folder)
    paths = [
        folder / "circles_on_effort_field.png",
        folder / "effort_over_session.png",
        folder / "tracking_per_axis.png",
    ]
    _circles(comp, paths[0], max_patients)
    _effort_series(comp, paths[1])
    _tracking(comp, paths[2])
    return paths


def _circles(comp: Any, path: Path, max_patients: int) -> None:
    pats = comp.patients[:max_patients]
    fig, axes = plt.subplots(
        1, len(pats), figsize=(4.6 * len(pats), 4.6), squeeze=False, layout="constrained"
    )
    box = paper.admissible_box()
    theta = np.linspace(0, 2 * np.pi, 100)
    for ax, pid in zip(axes[0], pats, strict=True):
        rows = [e for e in comp.episodes if e["patient"] == pid]
        emap = rows[0]["oracle_effort_map"]
        oracle = rows[0]["oracle_center_m"]
        if emap and emap["grid_axes_m"]:
            gx, gy, gz = (np.asarray(a) for a in emap["grid_axes_m"])
            eff = np.asarray(emap["grid_effort"])
            j = int(np.argmin(np.abs(gy - oracle[1])))
            mesh = ax.pcolormesh(
                gx * 1e3, gz * 1e3, eff[:, j, :].T, shading="nearest", cmap="magma_r", alpha=0.85
            )
            fig.colorbar(
                mesh, ax=ax, shrink=0.7, label=f"effort of r=0.05 circles, y={gy[j] * 1e3:+.0f} mm"
            )
        ax.add_patch(
            plt.Rectangle(
                (box.lower[0] * 1e3, box.lower[2] * 1e3),
                (box.upper[0] - box.lower[0]) * 1e3,
                (box.upper[2] - box.lower[2]) * 1e3,
                fill=False,
                ec="r",
                ls=":",
            )
        )
        for i, r in enumerate(rows):
            c, rad = r["final_center_m"], r["final_radius_m"]
            ax.plot(
                (c[0] + rad * np.sin(theta)) * 1e3,
                (c[2] + rad * np.cos(theta)) * 1e3,
                color=_color(r["policy"], i),
                lw=2,
                label=f"{r['policy']} (y {c[1] * 1e3:+.0f} mm, r {rad * 1e3:.0f} mm)",
            )
        ax.plot(oracle[0] * 1e3, oracle[2] * 1e3, "g*", ms=14)
        ax.set_title(pid)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(
        "final circle of each policy on the patient's ground-truth effort field "
        "(star: oracle centre; dotted: admissible box)"
    )
    save_figure(fig, path)


def _effort_series(comp: Any, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
    for i, name in enumerate(comp.policies):
        series = [s for (pol, _), s in comp.series.items() if pol == name and len(s)]
        if not series:
            continue
        n = min(len(s["effort_truth"]) for s in series)
        t = series[0]["time"][:n]
        e = np.mean([s["effort_truth"][:n] for s in series], axis=0)
        # average over two circle periods (2 x 0.63 s at 10 rad/s) to remove the ripple
        k = max(1, round(4 * np.pi / 10.0 / max(t[1] - t[0], 1e-9))) if n > 1 else 1
        smooth = np.convolve(e, np.ones(k) / k, mode="valid")
        ax.plot(t[k - 1 :], smooth, color=_color(name, i), label=name)
    ax.set_xlabel("session time (s)")
    ax.set_ylabel("ground-truth effort (mean sq. activation)")
    ax.set_title(
        f"effort over the session, mean of {len(comp.patients)} patients, 1.26 s moving mean"
    )
    ax.legend()
    save_figure(fig, path)


def _tracking(comp: Any, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    width = 0.8 / max(len(comp.policies), 1)
    for i, name in enumerate(comp.policies):
        rows = np.array([e["tracking_rmse_xyz_mm"] for e in comp.episodes if e["policy"] == name])
        mean, sd = rows.mean(axis=0), rows.std(axis=0)
        ax.bar(np.arange(3) + i * width, mean, width, yerr=sd, color=_color(name, i), label=name)
    ax.set_xticks(np.arange(3) + 0.4 - width / 2, ["x", "y", "z"])
    ax.set_ylabel("tracking RMSE (mm), mean ± sd over patients")
    ax.legend(fontsize=8)
    save_figure(fig, path)
