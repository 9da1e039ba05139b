"""No legend of a comparison figure lies over an axes, where it would hide data."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.legend import Legend

from rehab_gym.plots import compare

POLICIES = [
    "FixedCircle", "PopulationCircle", "NestedPolynomialBaseline", "DwellDesignFit",
    "BayesianOptimization", "ExtremumSeeking", "ProbeAndVerify", "OracleCircle",
]  # fmt: skip


def _comparison(n_patients: int) -> Any:
    """A comparison of the shape ``compare`` plots: every policy on every patient, with
    circles and centre paths all over the effort map (the lower-left corner included)."""
    rng = np.random.default_rng(0)
    axes_m = [np.linspace(-0.03, 0.03, 4), np.linspace(-0.06, 0.07, 6), np.linspace(-0.03, 0.02, 4)]
    patients = [f"test-{k:03d}" for k in range(n_patients)]
    episodes, series = [], {}
    t = np.arange(0, 20, 0.05)
    for pid in patients:
        emap = {"grid_axes_m": axes_m, "grid_effort": rng.uniform(0.01, 0.02, (4, 6, 4))}
        for i, name in enumerate(POLICIES):
            corner = i == 2  # the baseline's circle low in the corner, as on test-000
            center = [-0.055, -0.059, -0.06] if corner else rng.uniform(-0.03, 0.03, 3)
            episodes.append({
                "patient": pid, "policy": name, "oracle_effort_map": emap,
                "oracle_center_m": [0.02, 0.07, 0.015], "final_center_m": list(center),
                "final_radius_m": 0.01 if corner else 0.05,
                "tracking_rmse_xyz_mm": list(rng.uniform(0.3, 3.0, 3)),
            })  # fmt: skip
            path = np.cumsum(rng.normal(0, 0.003, (len(t), 3)), axis=0)
            series[(name, pid)] = {
                "time": t, "effort_truth": rng.uniform(0.01, 0.2, len(t)), "center": path,
            }  # fmt: skip
    return SimpleNamespace(patients=patients, policies=POLICIES, episodes=episodes, series=series)


def _figures(comp: Any, monkeypatch: pytest.MonkeyPatch) -> dict[str, Figure]:
    """Every figure of ``compare``, drawn, by the file it would be written to."""
    figures: dict[str, Figure] = {}
    monkeypatch.setattr(compare, "save_figure", lambda fig, path: figures.update({path.name: fig}))
    compare._circles(comp, Path("circles_on_effort_field.png"), 4)
    compare._effort_series(comp, Path("effort_over_session.png"))
    compare._tracking(comp, Path("tracking_per_axis.png"))
    compare.plot_center_paths(comp, Path("center_paths.png"), population=[-0.01, 0.005, 0.015])
    for fig in figures.values():
        fig.canvas.draw()
    return figures


@pytest.mark.parametrize("n_patients", [1, 3])
def test_no_legend_of_a_comparison_figure_covers_an_axes(
    n_patients: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    figures = _figures(_comparison(n_patients), monkeypatch)
    try:
        assert set(figures) == {
            "circles_on_effort_field.png", "effort_over_session.png",
            "tracking_per_axis.png", "center_paths.png",
        }  # fmt: skip
        covering = []
        for name, fig in figures.items():
            renderer = fig.canvas.get_renderer()
            legends = fig.findobj(Legend)
            assert legends, f"{name} lost its legend"
            for legend in legends:
                box = legend.get_window_extent(renderer)
                for ax in fig.findobj(Axes):  # the panels and their colour bars
                    what = ax.get_title() or ax.get_label() or "untitled axes"
                    # the axes, its tick labels and axis labels, its title
                    parts = {
                        "axes": ax.get_window_extent(renderer),
                        "x axis": ax.xaxis.get_tightbbox(renderer),
                        "y axis": ax.yaxis.get_tightbbox(renderer),
                        "title": ax.title.get_window_extent(renderer) if ax.get_title() else None,
                    }
                    covering += [
                        f"{name}: over the {part} of {what!r}"
                        for part, extent in parts.items()
                        if extent is not None and box.overlaps(extent)
                    ]
                # every policy still named in the legend, in the comparison's order
                labels = [t.get_text().split(" (")[0] for t in legend.get_texts()]
                assert labels[: len(POLICIES)] == POLICIES, name
        assert not covering, "legends over axes: " + "; ".join(covering)
    finally:
        for fig in figures.values():
            plt.close(fig)
