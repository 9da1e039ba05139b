r"""The performance-profile figure (``rehab_gym.agents.aggregate``), held to its specification.

What a reader of the README's figure relies on, as the figure is today:

1. Size: one axes on a figure of 7 x 4.2 inches.
2. Thresholds: tau runs from ``min(-0.5, the lowest score of any method)`` to 1.05 in 121
   evenly spaced steps (``np.linspace``); every method's line and band is drawn at them.
3. Lines: one per method, in the order of ``scores``, solid, 2 points wide, in the method's
   colour: the i-th colour of matplotlib's colour cycle (``rcParams["axes.prop_cycle"]``).
4. Bands: rliable's 95 % bootstrap band of each profile, exactly what
   ``rliable.library.create_performance_profile(scores, taus, reps=reps)`` returns when called
   right after ``np.random.seed(0)``, filled in the method's colour at alpha 0.15. The
   caller's global random state is left as it was.
5. Texts: x label ``gap_closed $\tau$``, y label
   ``fraction of runs x patients with gap_closed > $\tau$`` (both "medium"), title
   ``performance profiles (0: the fixed circle, 1: the oracle)`` ("medium"), tick labels
   "small".
6. Guides: a vertical line at tau = 0 (the fixed circle) and one at tau = 1 (the oracle),
   over the axes' full height, colour "0.6", 0.8 points wide, dotted (``":"``).
7. Legend: in the lower left corner, "small" font, no frame, one entry per method in the
   order of ``scores``, each a 2-point line in the method's colour.
8. ``reps`` defaults to the module's ``BOOTSTRAP_REPS``; ``plot_performance_profiles``
   hands exactly this figure (same scores, same ``reps``) and its path to
   ``rehab_gym.plots.save_figure``.

These are the figure's own choices, so they hold under any matplotlib style: each check
runs under the default settings and under a foreign one (``FOREIGN``) that changes every
default the figure could fall back on. ``tests/test_aggregate.py``'s
``test_the_profile_figure_shows_the_fraction_above_each_threshold`` checks the lines'
values, the thresholds' ends, the legend's texts, the guides' places and the bands'
reproducibility; this module does not repeat it. Mutant names below are mutmut's
(``rehab_gym.agents.aggregate.x_<function>__mutmut_<n>``).
"""

from __future__ import annotations

import inspect
from pathlib import Path

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
import pytest
from cycler import cycler
from matplotlib.colors import to_rgba
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D

from rehab_gym.agents import aggregate
from rehab_gym.agents.aggregate import BOOTSTRAP_REPS, performance_profile_figure

#: a matplotlib style whose every default differs from a choice the figure makes
FOREIGN = {
    "figure.figsize": (5.0, 3.0),
    "axes.prop_cycle": cycler(color=["#aa0000", "#00aa00", "#0000aa", "#aaaa00"]),
    "axes.titlesize": "xx-large",
    "axes.labelsize": "xx-large",
    "xtick.labelsize": "xx-large",
    "ytick.labelsize": "xx-large",
    "legend.fontsize": "xx-large",
    "legend.frameon": True,
    "legend.loc": "upper right",
    "lines.linewidth": 3.3,
    "lines.linestyle": "--",
}
STYLES = pytest.mark.parametrize("style", [{}, FOREIGN], ids=["default-style", "foreign-style"])
REPS = 7  # few repetitions: the spec holds for any number


def _scores() -> dict[str, np.ndarray]:
    """Three methods (3, 1 and 2 runs x 4 patients), the lowest score below -0.5."""
    rng = np.random.default_rng(11)
    return {
        "ppo": rng.uniform(-0.9, 0.8, (3, 4)),
        "fixed": np.zeros((1, 4)),
        "bo": rng.uniform(0.1, 1.2, (2, 4)),
    }


def _method_lines(ax) -> list[Line2D]:
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]


def _size(name: str) -> float:
    """A named font size in points under the current settings."""
    return FontProperties(size=name).get_size_in_points()


@STYLES
def test_the_figure_has_its_size_and_its_texts_in_full(style: dict) -> None:
    """Spec 1 and 5: 7 x 4.2 in; the labels' and the title's texts exactly, labels and
    title "medium", tick labels "small". Kills performance_profile_figure 31, 32, 33
    (size), 51, 52, 60, 61, 65-68 (label texts), 63, 69, 70 (label size), 55, 64, 71, 72
    (tick label size), 125, 127, 129, 130 (title text), 128, 131, 132 (title size)."""
    with mpl.rc_context(style):
        fig = performance_profile_figure(_scores(), reps=REPS)
        ax = fig.axes[0]
        assert len(fig.axes) == 1
        assert tuple(fig.get_size_inches()) == (7.0, 4.2)
        assert ax.get_xlabel() == r"gap_closed $\tau$"
        assert ax.get_ylabel() == r"fraction of runs x patients with gap_closed > $\tau$"
        assert ax.get_title() == "performance profiles (0: the fixed circle, 1: the oracle)"
        medium, small = _size("medium"), _size("small")
        assert small < medium
        assert ax.xaxis.label.get_fontsize() == medium
        assert ax.yaxis.label.get_fontsize() == medium
        assert ax.title.get_fontsize() == medium
        fig.canvas.draw()  # the tick labels as drawn
        ticks = ax.get_xticklabels() + ax.get_yticklabels()
        assert ticks and {t.get_fontsize() for t in ticks} == {small}
    plt.close(fig)


@pytest.mark.parametrize("shift", [0.0, 1.5], ids=["lowest-below-0.5", "all-above-0.5"])
def test_the_thresholds_are_121_even_steps_up_to_1_05(shift: float) -> None:
    """Spec 2: every line and band is drawn at exactly np.linspace(low, 1.05, 121), low =
    min(-0.5, the lowest score). Kills performance_profile_figure 17 (50 steps), 19 (122)
    and, with the thresholds' ends, 6, 7 (the lowest threshold +0.5 or -1.5)."""
    scores = {m: x + shift for m, x in _scores().items()}
    low = min(-0.5, min(float(x.min()) for x in scores.values()))
    taus = np.linspace(low, 1.05, 121)
    fig = performance_profile_figure(scores, reps=REPS)
    ax = fig.axes[0]
    lines = _method_lines(ax)
    assert len(lines) == 3
    for line in lines:
        np.testing.assert_array_equal(line.get_xdata(), taus)
    for band in ax.collections:
        xs = band.get_paths()[0].vertices[:, 0]
        assert set(xs) == set(taus)
    plt.close(fig)


def _reference_bands(scores: dict, taus: np.ndarray, reps: int) -> list[np.ndarray]:
    """rliable called directly after np.random.seed(0), its bands drawn by matplotlib's
    fill_between on a scratch axes: the band outlines the figure must hold."""
    from rliable import library as rly

    np.random.seed(0)  # noqa: NPY002  (rliable draws from the global generator)
    _, cis = rly.create_performance_profile(dict(scores), taus, reps=reps)
    fig, ax = plt.subplots()
    out = [ax.fill_between(taus, *cis[m]).get_paths()[0].vertices for m in scores]
    plt.close(fig)
    return out


@pytest.mark.parametrize("reps", [REPS, 12])
def test_the_bands_are_rliables_bootstrap_under_global_seed_0(reps: int) -> None:
    """Spec 4: each band is rliable's create_performance_profile(scores, taus, reps)
    band computed right after np.random.seed(0), in the method's colour at alpha 0.15,
    and the caller's random state is left alone. Kills performance_profile_figure 21
    (seed 1), 25, 28 (rliable's own default of 2000 repetitions), 49, 58 (no bands)."""
    scores = _scores()
    low = min(-0.5, min(float(x.min()) for x in scores.values()))
    taus = np.linspace(low, 1.05, 121)
    expected = _reference_bands(scores, taus, reps)
    # the bands are not flat: the seed and the repetitions show in them
    assert np.ptp(expected[0][:, 1]) > 0
    np.random.seed(123)  # noqa: NPY002
    fig = performance_profile_figure(scores, reps=reps)
    after = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    assert after == np.random.random()  # noqa: NPY002
    ax = fig.axes[0]
    assert len(ax.collections) == len(scores)
    for band, want, line in zip(ax.collections, expected, _method_lines(ax), strict=True):
        np.testing.assert_array_equal(band.get_paths()[0].vertices, want)
        np.testing.assert_array_equal(band.get_facecolor()[0], to_rgba(line.get_color(), 0.15))
    plt.close(fig)


@STYLES
def test_each_method_has_a_solid_2pt_line_in_its_cycle_colour(style: dict) -> None:
    """Spec 3: the i-th method's line is the i-th colour of the colour cycle, solid, 2 pt.
    Kills performance_profile_figure 50 (rliable's own palette)."""
    with mpl.rc_context(style):
        cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        fig = performance_profile_figure(_scores(), reps=REPS)
    lines = _method_lines(fig.axes[0])
    assert [to_rgba(ln.get_color()) for ln in lines] == [to_rgba(c) for c in cycle[:3]]
    assert [(ln.get_linewidth(), ln.get_linestyle()) for ln in lines] == [(2.0, "-")] * 3
    plt.close(fig)


@STYLES
def test_the_guides_at_0_and_1_are_thin_grey_dotted_lines(style: dict) -> None:
    """Spec 6: two vertical guides, at tau 0 and 1, over the full height, colour "0.6",
    0.8 pt, dotted. Kills performance_profile_figure 74, 78 (colour), 75, 79, 83
    (width), 76, 80 (style) at 0; 86, 90 (colour), 87, 91, 95 (width), 88, 92 (style)
    at 1."""
    with mpl.rc_context(style):
        fig = performance_profile_figure(_scores(), reps=REPS)
    guides = [ln for ln in fig.axes[0].get_lines() if len(ln.get_xdata()) == 2]
    assert [list(ln.get_xdata()) for ln in guides] == [[0.0, 0.0], [1.0, 1.0]]
    for ln in guides:
        assert list(ln.get_ydata()) == [0, 1]
        assert to_rgba(ln.get_color()) == to_rgba("0.6")
        assert ln.get_linewidth() == 0.8
        assert ln.get_linestyle() == ":"
    plt.close(fig)


@STYLES
def test_the_legend_sits_lower_left_small_frameless_with_a_line_per_method(style: dict) -> None:
    """Spec 7: the legend's box lies in the axes' lower left corner, its texts are
    "small", it has no frame, and each entry is a 2-pt line in the method's colour, in
    order. Kills performance_profile_figure 111, 116 (place), 112, 117 (font), 113, 118,
    124 (frame), 100, 104 (handle colour), 101, 105, 108 (handle width), 109, 114 (labels
    on the axes' own artists: a band becomes an entry)."""
    with mpl.rc_context(style):
        fig = performance_profile_figure(_scores(), reps=REPS)
        ax = fig.axes[0]
        legend = ax.get_legend()
        assert [t.get_text() for t in legend.get_texts()] == ["ppo", "fixed", "bo"]
        assert {t.get_fontsize() for t in legend.get_texts()} == {_size("small")}
        assert legend.get_frame_on() is False
        handles = legend.legend_handles
        assert all(isinstance(h, Line2D) for h in handles)
        assert [to_rgba(h.get_color()) for h in handles] == [
            to_rgba(ln.get_color()) for ln in _method_lines(ax)
        ]
        assert [h.get_linewidth() for h in handles] == [2.0] * 3
        fig.canvas.draw()
        box, axes = legend.get_window_extent(), ax.get_window_extent()
        # the box's lower left corner near the axes' (a few points of padding)
        pad = 20 * fig.dpi / 72
        assert abs(box.x0 - axes.x0) < pad and abs(box.y0 - axes.y0) < pad
        assert box.x1 < (axes.x0 + axes.x1) / 2 and box.y1 < (axes.y0 + axes.y1) / 2
    plt.close(fig)


def test_the_default_repetitions_are_the_modules_and_the_plot_writes_this_figure(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Spec 8: both functions default reps to BOOTSTRAP_REPS, and
    plot_performance_profiles saves the figure performance_profile_figure draws for the
    same scores and reps, at the path given. Kills plot_performance_profiles 2, 6, 8 (the
    path or the repetitions not passed on)."""
    for f in (aggregate.performance_profile_figure, aggregate.plot_performance_profiles):
        assert inspect.signature(f).parameters["reps"].default == BOOTSTRAP_REPS
    import rehab_gym.plots

    saved = []
    monkeypatch.setattr(rehab_gym.plots, "save_figure", lambda fig, path: saved.append((fig, path)))
    scores, path = _scores(), tmp_path / "profiles.png"
    aggregate.plot_performance_profiles(scores, path, REPS)
    [(fig, where)] = saved
    assert where == path
    want = performance_profile_figure(scores, reps=REPS)
    got_bands = [c.get_paths()[0].vertices for c in fig.axes[0].collections]
    want_bands = [c.get_paths()[0].vertices for c in want.axes[0].collections]
    assert len(got_bands) == len(want_bands) == 3
    for got, expected in zip(got_bands, want_bands, strict=True):
        np.testing.assert_array_equal(got, expected)
    plt.close(fig)
    plt.close(want)


@STYLES
def test_more_methods_than_colours_take_the_cycle_round_again(style: dict) -> None:
    """Spec 3 past the cycle's end: method i takes colour i modulo the cycle's length, so
    a comparison of more methods than colours (11 with matplotlib's 10, 5 with the
    foreign style's 4) is drawn, every line in its turn's colour. (This raised a
    ``KeyError`` in rliable before the colours went round.)"""
    rng = np.random.default_rng(3)
    with mpl.rc_context(style):
        cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        n = len(cycle) + 1
        scores = {f"m{i}": rng.uniform(-0.2, 1.0, (1, 4)) for i in range(n)}
        fig = performance_profile_figure(scores, reps=REPS)
    lines = _method_lines(fig.axes[0])
    assert [to_rgba(ln.get_color()) for ln in lines] == [
        to_rgba(cycle[i % len(cycle)]) for i in range(n)
    ]
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == list(scores)
    plt.close(fig)
