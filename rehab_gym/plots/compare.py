"""Comparison figures: circles on the effort field, effort over the session, tracking."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from rehab_gym import paper
from rehab_gym.plots import save_figure

COLORS = {
    "FixedCircle": "0.4", "NestedPolynomialBaseline": "C1", "OracleCircle": "C2",
    "PopulationCircle": "C0", "DwellDesignFit": "C4", "BayesianOptimization": "C3",
    "ExtremumSeeking": "C5",
}  # fmt: skip


#: colours for the policies COLORS does not name (trained agents, new baselines): none of
#: COLORS' own, so no two policies of a figure share one (up to 24 unnamed policies)
OTHER_COLORS: tuple[Any, ...] = ("C6", "C7", "C8", "C9", *matplotlib.colormaps["tab20b"].colors)


def _color(name: str, policies: Any) -> Any:
    """The colour of policy ``name`` in every figure of a comparison of ``policies``."""
    if name in COLORS:
        return COLORS[name]
    others = [p for p in dict.fromkeys(policies) if p not in COLORS]
    k = others.index(name) if name in others else len(others)
    return OTHER_COLORS[k % len(OTHER_COLORS)]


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
        1, len(pats), figsize=(4.6 * len(pats), 5.4), squeeze=False, layout="constrained"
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
        for r in rows:
            c, rad = r["final_center_m"], r["final_radius_m"]
            ax.plot(
                (c[0] + rad * np.sin(theta)) * 1e3,
                (c[2] + rad * np.cos(theta)) * 1e3,
                color=_color(r["policy"], comp.policies),
                lw=2,
                label=f"{r['policy']} (y {c[1] * 1e3:+.0f} mm, r {rad * 1e3:.0f} mm)",
            )
        ax.plot(oracle[0] * 1e3, oracle[2] * 1e3, "g*", ms=14)
        ax.set_title(pid)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_aspect("equal")
        # below its own panel, clear of the axis label (its labels give this patient's
        # circles); the constrained layout makes room for it, the same in every panel
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    fig.suptitle(
        "final circle of each policy on the patient's ground-truth effort field "
        "(star: oracle centre; dotted: admissible box)"
    )
    save_figure(fig, path)


def _effort_series(comp: Any, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(9, 4.5), layout="constrained")
    for name in comp.policies:
        series = [s for (pol, _), s in comp.series.items() if pol == name and len(s)]
        if not series:
            continue
        n = min(len(s["effort_truth"]) for s in series)
        t = series[0]["time"][:n]
        e = np.mean([s["effort_truth"][:n] for s in series], axis=0)
        # average over two circle periods (2 x 0.63 s at 10 rad/s) to remove the ripple
        k = max(1, round(4 * np.pi / 10.0 / max(t[1] - t[0], 1e-9))) if n > 1 else 1
        smooth = np.convolve(e, np.ones(k) / k, mode="valid")
        ax.plot(t[k - 1 :], smooth, color=_color(name, comp.policies), label=name)
    ax.set_xlabel("session time (s)")
    ax.set_ylabel("ground-truth effort (mean sq. activation)")
    ax.set_title(
        f"effort over the session, mean of {len(comp.patients)} patients, 1.26 s moving mean"
    )
    fig.legend(loc="outside right upper")
    save_figure(fig, path)


def _tracking(comp: Any, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    width = 0.8 / max(len(comp.policies), 1)
    for i, name in enumerate(comp.policies):
        rows = np.array([e["tracking_rmse_xyz_mm"] for e in comp.episodes if e["policy"] == name])
        mean, sd = rows.mean(axis=0), rows.std(axis=0)
        ax.bar(
            np.arange(3) + i * width,
            mean,
            width,
            yerr=sd,
            color=_color(name, comp.policies),
            label=name,
        )
    ax.set_xticks(np.arange(3) + 0.4 - width / 2, ["x", "y", "z"])
    ax.set_ylabel("tracking RMSE (mm), mean ± sd over patients")
    fig.legend(fontsize=8, loc="outside right upper")
    save_figure(fig, path)


def farthest_from(comp: Any, center: Any, n: int = 4) -> list[str]:
    """The ``n`` patients whose oracle centre lies farthest from ``center``."""
    oracle = {e["patient"]: e["oracle_center_m"] for e in comp.episodes}
    dist = {p: float(np.linalg.norm(np.subtract(oracle[p], center))) for p in comp.patients}
    return sorted(comp.patients, key=lambda p: -dist[p])[:n]


def plot_center_paths(
    comp: Any, path: Path, patients: list[str] | None = None, population: Any = None
) -> Path:
    """Each policy's path of the commanded centre on the patient's effort map: y against
    x (top) and y against z (bottom), the map sliced through the oracle's centre.
    Default patients: the 4 whose oracle lies farthest from the population centre."""
    if population is None:
        try:
            from rehab_gym.agents.policies import load_population

            population = load_population()["center_m"]
        except ValueError:
            population = None
    if patients is None:
        patients = (
            farthest_from(comp, population, 4) if population is not None else comp.patients[:4]
        )
    fig, axes = plt.subplots(
        2, len(patients), figsize=(4.1 * len(patients), 8.2), squeeze=False, layout="constrained"
    )
    for col, pid in enumerate(patients):
        rows = [e for e in comp.episodes if e["patient"] == pid]
        emap, oracle = rows[0]["oracle_effort_map"], np.asarray(rows[0]["oracle_center_m"])
        for row, (h, name) in enumerate(((0, "x"), (2, "z"))):
            ax = axes[row, col]
            if emap and emap.get("grid_axes_m"):
                axes_m = [np.asarray(a) for a in emap["grid_axes_m"]]
                eff = np.asarray(emap["grid_effort"])
                other = 2 if h == 0 else 0
                k = int(np.argmin(np.abs(axes_m[other] - oracle[other])))
                # the map's slice as (y, horizontal axis), as pcolormesh takes it
                sl = eff[:, :, k].T if other == 2 else eff[k, :, :]
                mesh = ax.pcolormesh(
                    axes_m[h] * 1e3, axes_m[1] * 1e3, sl, shading="nearest", cmap="magma_r",
                    alpha=0.85,
                )  # fmt: skip
                # each patient's map has its own scale, so each panel its own bar
                fig.colorbar(mesh, ax=ax, shrink=0.8, pad=0.02).set_label(
                    "effort_truth", fontsize=7
                )
            for name_ in comp.policies:
                s_ = comp.series.get((name_, pid))
                if not s_ or "center" not in s_ or len(s_["center"]) == 0:
                    continue
                c = np.asarray(s_["center"]) * 1e3
                ax.plot(c[:, h], c[:, 1], color=_color(name_, comp.policies), lw=1.4, label=name_)
                ax.plot(c[-1, h], c[-1, 1], "o", color=_color(name_, comp.policies), ms=5)
            ax.plot(oracle[h] * 1e3, oracle[1] * 1e3, "g*", ms=15, mec="k", label="oracle")
            if population is not None:
                ax.plot(population[h] * 1e3, population[1] * 1e3, "D", color="C0", mec="k",
                        ms=7, label="population")  # fmt: skip
            ax.plot(0, 0, "k+", ms=10)
            ax.set_xlabel(f"{name} (mm)")
            ax.set_ylabel("y, height (mm)")
            ax.set_title(pid if row == 0 else f"{pid}, y-z")
    # one legend for all panels, below them: inside a panel it would hide a path
    handles: dict[str, Any] = {}
    for ax in axes.flat:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    rows = -(-len(handles) // (3 * len(patients)))  # about 3 entries fit a column's width
    fig.legend(
        handles.values(), handles.keys(), fontsize=6, loc="outside lower center",
        ncols=max(1, -(-len(handles) // max(rows, 1))),
    )  # fmt: skip
    fig.suptitle(
        "path of the commanded centre on the ground-truth effort map (slice through the "
        "oracle; +: start; o: end)"
    )
    save_figure(fig, Path(path))
    return Path(path)
