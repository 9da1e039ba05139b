"""Characterisation figure: the fitted effort field, its gradient, critical points, circle.

Like the paper's figures 12-14. Each panel is an x-z slice of the fitted polynomial (at a
fixed height y for the 3-D fit; the single x-z field for the 2-D fit), coloured by the
predicted N_EMG over the explored box, with arrows along the descent direction -grad p
(x-z components), the recorded positions near that height as grey dots (where the field
is data, not extrapolation), the critical points by kind on the panel nearest their
height, the least-effort point, the Table 4 admissible box and both adapted circles
(the paper's, solid; the improved variant, dashed) on the panel at the circle's height.
The colour scale spans the field's 2nd to 98th percentiles; the colour bar's arrows mark
the ends beyond which the field is clipped to the end colours.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle

from rehab_gym import paper
from rehab_gym.characterization import Characterization
from rehab_gym.plots import save_figure

_MARKERS = {
    "minimum": ("v", "lime"),
    "maximum": ("^", "red"),
    "saddle": ("X", "orange"),
    "degenerate": ("o", "grey"),
}
_GRID = 80
_ARROWS = 11


def colorbar_extend(values: np.ndarray, vmin: float, vmax: float) -> str:
    """The colour bar's ``extend``: the ends at which ``values`` go beyond the colour
    scale ``[vmin, vmax]`` (drawn as arrows, so the clipped regions show as such)."""
    below, above = bool(np.any(values < vmin)), bool(np.any(values > vmax))
    return {(True, True): "both", (True, False): "min", (False, True): "max"}.get(
        (below, above), "neither"
    )


def _heights(c: Characterization, n: int = 3) -> list[float]:
    """Slice heights (m): ``n`` quantiles of the recorded y (so slices cut through data),
    the least-effort point's height and the adapted circle's height, merged within 10 mm."""
    y = c.training[:, 2]
    levels = [float(np.quantile(y, q)) for q in np.linspace(0.5 / n, 1 - 0.5 / n, n)]
    out = sorted({c.minimum_xyz[1], c.circle.center[1]})
    for v in levels:
        if all(abs(v - u) > 0.01 for u in out):
            out.append(v)
    return sorted(out)


def _field(c: Characterization, y: float | None) -> tuple[np.ndarray, ...]:
    """Grid axes (m) and the field and its x-z gradient on them, rows z, columns x."""
    ix, iz = c.variables.index("x"), c.variables.index("z")
    gx = np.linspace(c.box_lower[ix], c.box_upper[ix], _GRID)
    gz = np.linspace(c.box_lower[iz], c.box_upper[iz], _GRID)
    xx, zz = np.meshgrid(gx, gz)
    cols = [xx, zz] if y is None else [xx, zz, np.full_like(xx, y)]
    pts = np.stack(cols, axis=-1)
    g = c.polynomial.gradient(pts)
    return gx, gz, np.asarray(c.polynomial(pts)), g[..., ix], g[..., iz]


def _panel(
    ax: Axes, c: Characterization, y: float | None, vmin: float, vmax: float, near: np.ndarray
) -> object:
    gx, gz, f, dx, dz = _field(c, y)
    mm = 1e3
    mesh = ax.pcolormesh(gx * mm, gz * mm, f, shading="auto", cmap="viridis", vmin=vmin, vmax=vmax)
    ax.contour(gx * mm, gz * mm, f, levels=10, colors="k", linewidths=0.4, alpha=0.5)
    step = max(1, _GRID // _ARROWS)
    s = (slice(step // 2, None, step), slice(step // 2, None, step))
    norm = np.hypot(dx[s], dz[s])
    norm[norm == 0] = 1.0
    xx, zz = np.meshgrid(gx, gz)
    ax.quiver(
        xx[s] * mm,
        zz[s] * mm,
        -dx[s] / norm,
        -dz[s] / norm,
        color="white",
        angles="xy",
        scale=28,
        width=0.004,
        alpha=0.8,
    )
    ax.plot(near[:, 0] * mm, near[:, 1] * mm, ".", color="0.55", ms=1.0, alpha=0.4)
    box = paper.admissible_box()
    ax.add_patch(
        Rectangle(
            (box.lo[0] * mm, box.lo[2] * mm),
            (box.hi[0] - box.lo[0]) * mm,
            (box.hi[2] - box.lo[2]) * mm,
            fill=False,
            ec="red",
            ls=":",
            lw=1.2,
        )
    )
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_aspect("equal")
    return mesh


def _circles(ax: Axes, c: Characterization) -> None:
    for circ, ls, color in ((c.circle, "-", "magenta"), (c.circle_improved, "--", "cyan")):
        x, _, z = circ.center
        ax.add_patch(
            Circle((x * 1e3, z * 1e3), circ.radius * 1e3, fill=False, ec=color, ls=ls, lw=2)
        )


def _legend_handles(c: Characterization, three_d: bool) -> list[Line2D]:
    kinds = sorted({p.kind for p in c.critical_points}, key=list(_MARKERS).index)
    handles = [
        Line2D([], [], ls="", marker=_MARKERS[k][0], color=_MARKERS[k][1], mec="k", ms=10, label=k)
        for k in kinds
    ]
    how = "interior minimum" if c.minimum.interior else "box-constrained minimum"
    return [
        *handles,
        Line2D(
            [], [], ls="", marker="*", color="gold", mec="k", ms=15, label=f"least effort ({how})"
        ),
        Line2D(
            [],
            [],
            color="magenta",
            lw=2,
            label=f"circle, paper sec. 6: r = {c.circle.radius * 1e3:.0f} mm",
        ),
        Line2D(
            [],
            [],
            color="cyan",
            ls="--",
            lw=2,
            label=f"circle, improved (largest fit): r = {c.circle_improved.radius * 1e3:.0f} mm",
        ),
        Line2D(
            [],
            [],
            ls="",
            marker=".",
            color="0.55",
            label="recorded positions" + (" (within 10 mm of the slice)" if three_d else ""),
        ),
        Line2D([], [], color="red", ls=":", label="Table 4 admissible box"),
    ]


def plot_characterization(c: Characterization, path: Path, *, title: str = "") -> None:
    """Write the characterisation figure (see the module docstring) to ``path``."""
    three_d = "y" in c.variables
    heights: list[float | None] = list(_heights(c)) if three_d else [None]
    fields = [_field(c, h)[2] for h in heights]
    values = np.concatenate([f.ravel() for f in fields])
    vmin, vmax = np.percentile(values, [2, 98])
    extend = colorbar_extend(values, vmin, vmax)
    ncol = 1 if len(heights) == 1 else 2 if len(heights) == 4 else 3
    nrow = int(np.ceil(len(heights) / ncol))
    fig, axes = plt.subplots(
        nrow,
        ncol,
        figsize=(5.2 * ncol + 1.5, 4.8 * nrow + 1.2),
        squeeze=False,
        layout="constrained",
    )
    pos = c.training[:, :3]  # x, z, y
    ix, iz = c.variables.index("x"), c.variables.index("z")
    box = paper.admissible_box()
    xlim = (min(c.box_lower[ix], box.lo[0]) * 1e3 - 5, max(c.box_upper[ix], box.hi[0]) * 1e3 + 5)
    zlim = (min(c.box_lower[iz], box.lo[2]) * 1e3 - 5, max(c.box_upper[iz], box.hi[2]) * 1e3 + 5)
    y_min, y_circle = c.minimum_xyz[1], c.circle.center[1]
    mesh = None
    for k, ax in enumerate(axes.ravel()):
        if k >= len(heights):
            ax.axis("off")
            continue
        h = heights[k]
        near = pos if h is None else pos[np.abs(pos[:, 2] - h) <= 0.01]
        mesh = _panel(ax, c, h, vmin, vmax, near[:, :2])
        for p in c.critical_points:
            named = p.named()
            if h is not None:
                nearest = min(heights, key=lambda v: abs(named["y"] - v))  # type: ignore[operator]
                if nearest != h:
                    continue
            marker, color = _MARKERS[p.kind]
            x, z = named["x"] * 1e3, named["z"] * 1e3
            ax.plot(x, z, marker, color=color, mec="k", ms=11)
            if h is not None:
                ax.annotate(
                    f"y {named['y'] * 1e3:+.0f}",
                    (x, z),
                    xytext=(7, 5),
                    textcoords="offset points",
                    fontsize=8,
                    bbox={"fc": "white", "alpha": 0.7, "lw": 0, "pad": 1},
                )
        roles = []
        if h is None or h == y_min:
            m = c.minimum_xyz
            ax.plot(
                m[0] * 1e3, m[2] * 1e3, "*", color="gold", mec="k", ms=17, zorder=5, clip_on=False
            )
            roles.append("least effort")
        if h is None or h == y_circle:
            _circles(ax, c)
            roles.append("adapted circles")
        label = "" if h is None else f"y = {h * 1e3:+.1f} mm"
        ax.set_title(label + (f" ({', '.join(roles)})" if roles and h is not None else ""))
        ax.set_xlim(*xlim)
        ax.set_ylim(*zlim)
    assert mesh is not None
    clipped = {"both": " (clipped both ends)", "min": " (clipped below)", "max": " (clipped above)"}
    fig.colorbar(
        mesh,
        ax=axes,
        shrink=0.8,
        extend=extend,
        label=f"fitted N_EMG ({c.n_emg_unit}){clipped.get(extend, '')}",
    )
    fig.legend(handles=_legend_handles(c, three_d), loc="outside lower center", ncol=3, fontsize=8)
    report = c.polynomial.fit_report
    fit = f"R² {report.r2:.2f}, cross-validated R² {c.cv_r2:.2f}" if report is not None else ""
    kind = "x-z slices at fixed heights y" if three_d else "x-z field"
    fig.suptitle(
        f"{title + ': ' if title else ''}fitted N_EMG p({', '.join(c.variables)}), {fit}\n"
        f"{kind}; arrows: descent direction (-grad p in x-z)"
    )
    save_figure(fig, path)
