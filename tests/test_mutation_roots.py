"""The root search's internals on inputs with known answers (written against the mutants
mutation testing left alive, see docs/mutation.md).

The paths exercised here are the search's safety nets: no polynomial of the suite reaches
them, so the tests force them and compare with roots computed another way
(``numpy.roots`` of the derivative's coefficients).
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import rehab_gym
from rehab_gym.effort import _subdivision, _tensor, list_critical_points, search_critical_points
from rehab_gym.effort.critical_points import _deduplicate
from rehab_gym.effort.nested_polynomial import NestedPolynomial

# q(u) = (u^2 - 0.16)^2: gradient 4u(u^2 - 0.16), zeros at -0.4, 0 and +0.4
Q = NestedPolynomial([0.0256, 0.0, -0.32, 0.0, 1.0])
B1, B2, B3 = (0.35, 0.48), (-0.47, -0.36), (-0.05, 0.06)  # around +0.4, -0.4 and 0


def test_the_example_polynomials_zeros_by_a_second_method() -> None:
    grad = np.polynomial.polynomial.polyder(Q.coefficients)
    np.testing.assert_allclose(np.sort(np.roots(grad[::-1]).real), [-0.4, 0.0, 0.4], atol=1e-12)


def _boxes_and_newton_ends():  # type: ignore[no-untyped-def]
    """Boxes, and where a Newton run from their centres is made to end: far outside, just
    inside or just beyond the tolerance of 1e-9 box widths on either side, or NaN."""
    rows = [
        (B1, 5.0, 0.4),  # left the box: the chord iteration must find the box's zero
        (B2, B2[0] - 0.5e-9 * (B2[1] - B2[0]), None),  # within the tolerance: kept
        (B2, B2[0] - 1.5e-9 * (B2[1] - B2[0]), -0.4),  # beyond it: replaced
        (B3, B3[1] + 0.5e-9 * (B3[1] - B3[0]), None),
        (B3, B3[1] + 1.5e-9 * (B3[1] - B3[0]), 0.0),
        (B1, float("nan"), 0.4),
        (B1, B1[0] - 1e-9 * (B1[1] - B1[0]), None),  # exactly on the tolerance: kept
        (B3, B3[1] + 1e-9 * (B3[1] - B3[0]), None),
    ]
    lo = np.array([[r[0][0]] for r in rows])
    hi = np.array([[r[0][1]] for r in rows])
    ends = np.array([[r[1]] for r in rows])
    expected = np.array([[r[1] if r[2] is None else r[2]] for r in rows])
    return lo, hi, ends, expected


@pytest.mark.parametrize("final_newton", ["real", "none"])
def test_where_newton_leaves_a_certified_box_the_chord_iteration_finds_its_zero(
    monkeypatch, final_newton
) -> None:
    """``_refine`` keeps Newton's results that lie in their box (up to 1e-9 of its width)
    and replaces the others by the chord iteration ``t <- t - H(m)^-1 g(t)`` clipped to
    the box. With the last Newton polish done (``real``) or skipped (``none``: the chord
    iteration alone must converge), the replaced rows are the box's zero."""
    lo, hi, ends, expected = _boxes_and_newton_ends()
    mid = 0.5 * (lo + hi)
    real = _subdivision.newton
    calls = []

    def newton(q, starts, iterations=80):  # type: ignore[no-untyped-def]
        calls.append(iterations)
        if len(calls) == 1:
            assert q is Q
            np.testing.assert_array_equal(starts, mid)
            return ends.copy()
        if final_newton == "none":
            return np.array(starts, dtype=float)
        return real(q, starts, iterations=iterations)

    monkeypatch.setattr(_subdivision, "newton", newton)
    t = _subdivision._refine(Q, mid, lo, hi)
    assert calls == [80, 5]
    np.testing.assert_allclose(t, expected, rtol=0, atol=1e-12)
    kept = np.isfinite(ends[:, 0]) & np.isin(np.arange(len(ends)), [1, 3, 6, 7])
    np.testing.assert_array_equal(t[kept], ends[kept])  # bit for bit: not re-solved


def test_newton_from_the_centres_is_all_when_it_stays_in_the_boxes(monkeypatch) -> None:
    lo = np.array([[B1[0]], [B2[0]], [B3[0]]])
    hi = np.array([[B1[1]], [B2[1]], [B3[1]]])
    calls = []
    real = _subdivision.newton

    def newton(q, starts, iterations=80):  # type: ignore[no-untyped-def]
        calls.append(iterations)
        return real(q, starts, iterations=iterations)

    monkeypatch.setattr(_subdivision, "newton", newton)
    t = _subdivision._refine(Q, 0.5 * (lo + hi), lo, hi)
    assert calls == [80]
    np.testing.assert_allclose(t, [[0.4], [-0.4], [0.0]], atol=1e-12)


# -- the one-dimensional search (companion-matrix roots of the derivative) ------------------


def test_a_one_dimensional_quadratic_has_its_vertex_as_the_only_critical_point() -> None:
    """q(x) = 2 (x - 0.3)^2 + 1 on [-1, 2]: a linear derivative, one root, the minimum."""
    q = NestedPolynomial([2 * 0.09 + 1, -2 * 2 * 0.3, 2.0])
    result = search_critical_points(q, -1.0, 2.0)
    assert result.method == "companion_roots" and result.complete
    [p] = result.points
    assert p.kind == "minimum" and p.point[0] == pytest.approx(0.3, abs=1e-12)
    assert p.value == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("upper", [2.0, 1.5])
def test_a_one_dimensional_critical_point_on_the_boxs_face_is_included(upper) -> None:
    """q(x) = (x - 1.5)^2 (x + 3): q'(x) = (x - 1.5)(3x + 4.5), critical points at +1.5
    and -1.5. On [0, upper] only the minimum at 1.5 lies in the box; with upper = 1.5 it
    is on the box's face (u = 1 exactly in the search's coordinates) and is still listed."""
    c = np.polynomial.polynomial.polyfromroots([1.5, 1.5, -3.0])  # (x - 1.5)^2 (x + 3)
    q = NestedPolynomial(c)
    roots = np.roots(np.polynomial.polynomial.polyder(c)[::-1]).real
    inside = sorted(r for r in roots if 0.0 <= r <= upper)
    assert inside == pytest.approx([1.5])
    [p] = search_critical_points(q, 0.0, upper).points
    assert p.kind == "minimum" and p.point[0] == pytest.approx(1.5, abs=1e-9)


@pytest.mark.parametrize(
    "real_roots, pair",
    [((0.25,), (-0.3, 0.4)), ((-0.6, 0.5), (0.1, 0.05)), ((), (0.2, 0.9))],
)
def test_complex_roots_of_the_derivative_are_not_critical_points(real_roots, pair) -> None:
    """A derivative with a complex pair a +- bi (b well above the 1e-6 tolerance) has only
    its real roots as critical points, however close the pair lies to the real axis."""
    a, b = pair
    d = np.polynomial.polynomial.polyfromroots([*real_roots, complex(a, b), complex(a, -b)]).real
    q = NestedPolynomial(np.polynomial.polynomial.polyint(d))
    result = search_critical_points(q, -1.0, 1.0)
    found = sorted(float(p.point[0]) for p in result.points)
    assert found == pytest.approx(sorted(real_roots), abs=1e-9)


def test_a_critical_points_repr_names_each_coordinate() -> None:
    c = np.zeros((3, 3))
    c[0, 0], c[2, 0], c[0, 2], c[1, 0], c[0, 1] = 1.0, 1.0, 1.0, -0.2, 0.5  # min (0.1, -0.25)
    q = NestedPolynomial(c, variables=("x", "y"))
    [p] = search_critical_points(q, [-1, -1], [1, 1]).points
    assert repr(p) == "CriticalPoint(x=+0.1, y=-0.25; value=0.9275, kind='minimum')"


def test_the_incomplete_search_warning_points_at_the_caller() -> None:
    with pytest.warns(RuntimeWarning, match="not proved complete") as caught:
        list_critical_points(NestedPolynomial([5.0]), -1, 1)
    [w] = caught
    where = Path(w.filename)
    assert not where.is_relative_to(Path(rehab_gym.__file__).parent)  # not the library's line
    if "mutmut" not in where.parts:  # mutation testing's trampoline adds a frame of its own
        assert w.filename == __file__


# -- gradient_roots: its count of boxes and its own defaults ---------------------------------


def _two_wells() -> NestedPolynomial:
    """q(u, v) = (u^2 - 0.25)^2 + v^2: minima at (+-0.5, 0), a saddle at (0, 0)."""
    c = np.zeros((5, 3))
    c[0, 0], c[2, 0], c[4, 0], c[0, 2] = 0.0625, -0.5, 1.0, 1.0
    return NestedPolynomial(c)


def test_the_count_of_boxes_is_every_box_the_enclosures_were_computed_for(monkeypatch) -> None:
    """n_boxes, against a spy on the Bernstein enclosures: every box examined gets the
    enclosure of the first gradient component, once, before anything else is decided."""
    q = _two_wells()
    first = q.derivative(0).coefficients
    sizes: list[int] = []
    real = _tensor.bernstein_bounds

    def spy(c, lo, hi):  # type: ignore[no-untyped-def]
        if c.shape == first.shape and np.array_equal(c, first):
            sizes.append(lo.shape[0])
        return real(c, lo, hi)

    monkeypatch.setattr(_tensor, "bernstein_bounds", spy)
    roots = _subdivision.gradient_roots(q)
    assert len(sizes) > 2  # the search bisected several times
    assert roots.n_boxes == sum(sizes)
    found = sorted(map(tuple, np.round(roots.certified, 12)))
    assert found == [(-0.5, 0.0), (0.0, 0.0), (0.5, 0.0)]


def test_by_default_the_search_resolves_what_needs_a_few_bisections() -> None:
    """The documented defaults (boxes down to 1e-7 wide, 200 000 boxes): the two wells
    need boxes far narrower than the first, and every root is certified."""
    roots = _subdivision.gradient_roots(_two_wells())
    assert roots.n_unresolved_boxes == 0 and roots.unresolved_roots.shape == (0, 2)
    assert roots.certified.shape == (3, 2)


def test_a_box_is_excluded_when_any_one_gradient_component_cannot_vanish() -> None:
    """q(u, v) = u: the gradient (1, 0) never vanishes, though its second component is 0
    everywhere. The first enclosure excludes the whole box at once."""
    c = np.zeros((2, 2))
    c[1, 0] = 1.0
    roots = _subdivision.gradient_roots(NestedPolynomial(c))
    assert roots.n_boxes == 1 and roots.n_unresolved_boxes == 0
    assert roots.certified.shape == (0, 2) and roots.unresolved_roots.shape == (0, 2)


@pytest.mark.parametrize("max_boxes", [7, 20, 34])
def test_the_box_budget_is_never_exceeded(max_boxes) -> None:
    """``max_boxes`` is the most boxes examined in all; a search it cuts short leaves the
    rest unresolved (the two wells need 35 boxes in all)."""
    roots = _subdivision.gradient_roots(_two_wells(), max_boxes=max_boxes)
    assert roots.n_boxes <= max_boxes
    assert roots.n_unresolved_boxes > 0


def test_separate_degenerate_points_are_separate_unresolved_regions() -> None:
    """q(u) = ((u - 0.5)(u + 0.4))^4: its derivative has triple zeros at 0.5 and -0.4
    (degenerate minima, never certified) and a simple one at 0.05 (the maximum between).
    The unresolved boxes form two regions, one round each degenerate point, and Newton's
    method from each region's boxes ends at that region's point."""
    f = np.polynomial.polynomial.polyfromroots([0.5, -0.4])
    roots = _subdivision.gradient_roots(NestedPolynomial(np.polynomial.polynomial.polypow(f, 4)))
    np.testing.assert_allclose(roots.certified, [[0.05]], atol=1e-12)
    assert len(roots.regions) == 2
    for k, point in enumerate(sorted([-0.4, 0.5])):
        lo, hi = sorted(roots.regions, key=lambda r: float(r[0][0]))[k]
        assert lo[0] <= point <= hi[0] and hi[0] - lo[0] < 1e-3
    for label in (0, 1):
        ends = roots.unresolved_roots[roots.unresolved_labels == label, 0]
        target = -0.4 if ends.mean() < 0 else 0.5
        np.testing.assert_allclose(ends, target, atol=1e-4)
    assert set(np.unique(roots.unresolved_labels)) == {0, 1}


def test_each_region_gets_at_most_eight_newton_starts_within_the_budget() -> None:
    """Up to 8 starts a region, and never more than ``max_newton`` in all while each
    region still gets one (2 regions: 8 + 8 by default, 1 + 1 for a budget of 2 or 3)."""
    f = np.polynomial.polynomial.polyfromroots([0.5, -0.4])
    q = NestedPolynomial(np.polynomial.polynomial.polypow(f, 4))
    for max_newton, per in [(4096, 8), (16, 8), (15, 7), (3, 1), (2, 1)]:
        roots = _subdivision.gradient_roots(q, max_newton=max_newton)
        counts = np.bincount(roots.unresolved_labels)
        assert counts.tolist() == [per, per], max_newton
        assert roots.unresolved_roots.shape == (2 * per, 1)


def test_the_bounds_of_a_two_dimensional_unresolved_region_are_per_axis() -> None:
    """q(u, v) = (u - 0.3)^4 + (v + 0.6)^4: one degenerate minimum; its region's corners
    enclose it on each axis, not the least coordinate on both."""
    c = np.zeros((5, 5))
    for k, b in enumerate(np.polynomial.polynomial.polypow([-0.3, 1.0], 4)):
        c[k, 0] += b
    for k, b in enumerate(np.polynomial.polynomial.polypow([0.6, 1.0], 4)):
        c[0, k] += b
    roots = _subdivision.gradient_roots(NestedPolynomial(c), max_boxes=20_000)
    [(lo, hi)] = roots.regions
    assert lo.shape == hi.shape == (2,)
    assert lo[0] <= 0.3 <= hi[0] and lo[1] <= -0.6 <= hi[1]
    assert np.all(hi - lo < 0.05)


def test_a_degenerate_point_counts_against_the_gradients_sup_over_the_box() -> None:
    """Points are accepted if their gradient is small against the gradient's largest value
    over the whole box. q'(u) = (u - 0.2)^3 (u - 1) vanishes at the box's face u = 1, so a
    scale taken there (0) would refuse every point found only approximately."""
    d = np.polynomial.polynomial.polymul(np.polynomial.polynomial.polypow([-0.2, 1.0], 3), [-1, 1])
    q = NestedPolynomial(np.polynomial.polynomial.polyint(d))
    result = search_critical_points(q, -1.0, 1.0, method="subdivision")
    found = sorted(float(p.point[0]) for p in result.points)
    assert found == pytest.approx([0.2, 1.0], abs=1e-4)


def test_duplicates_are_dropped_against_every_kept_root() -> None:
    """``_deduplicate`` by hand: certified roots closer than 1e-7 (box-scaled, per axis) are
    one root, whichever earlier root they are near; an unresolved point near a certified
    root is dropped, and each unresolved region is reported once, by its least gradient."""
    u = np.array(
        [
            [0.1, 0.1],  # 0 certified
            [0.5, 0.5],  # 1 certified
            [0.5 + 5e-8, 0.5],  # 2 certified, a duplicate of 1
            [0.1, 0.1 - 5e-8],  # 3 certified, a duplicate of 0
            [0.5, 0.5 + 5e-8],  # 4 unresolved, near 1: dropped
            [-0.7, 0.2],  # 5 unresolved, region 0
            [-0.7 + 1e-3, 0.2],  # 6 unresolved, region 0, smaller gradient
            [0.9, -0.9],  # 7 unresolved, region 1
        ]
    )
    certified = np.array([True, True, True, True, False, False, False, False])
    labels = np.array([-1, -1, -1, -1, 2, 0, 0, 1])
    g_norm = np.array([1e-12, 2e-12, 3e-12, 4e-12, 1e-13, 5e-10, 1e-10, 1e-9])
    keep = _deduplicate(u, certified, labels, g_norm)
    assert sorted(keep.tolist()) == [0, 1, 6, 7]


def test_the_companion_method_refuses_a_polynomial_of_two_variables() -> None:
    with pytest.raises(ValueError, match=r"^method 'companion_roots' needs a 1-D polynomial$"):
        search_critical_points(
            NestedPolynomial(np.ones((2, 2))), [-1, -1], [1, 1], method="companion_roots"
        )


# -- search_critical_points: what it passes on, and what it keeps ----------------------------


def test_unresolved_regions_are_reported_in_the_boxs_own_units() -> None:
    """q(x) = (x - 3)^4 on [2, 5]: a degenerate minimum at x = 3; the region round it,
    mapped back from the search's [-1, 1] to metres, encloses x = 3 and is narrow."""
    q = NestedPolynomial(np.polynomial.polynomial.polypow([-3.0, 1.0], 4))
    result = search_critical_points(q, 2.0, 5.0, method="subdivision")
    assert not result.complete
    [(lo, hi)] = result.unresolved_regions
    assert lo[0] <= 3.0 <= hi[0] and 0 < hi[0] - lo[0] < 1e-3
    [p] = result.points
    assert p.kind == "degenerate" and p.point[0] == pytest.approx(3.0, abs=1e-4)


def test_the_companion_method_examines_no_boxes() -> None:
    result = search_critical_points(NestedPolynomial([0.0, -3.0, 0.0, 1.0]), -2, 2)
    assert result.method == "companion_roots"
    assert (result.n_boxes, result.n_unresolved, result.unresolved_regions) == (0, 0, ())


def test_the_subdivisions_width_and_budget_are_the_callers() -> None:
    wide = search_critical_points(_two_wells(), [-1, -1], [1, 1], min_width=0.5)
    assert not wide.complete and wide.n_unresolved > 0
    short = search_critical_points(_two_wells(), [-1, -1], [1, 1], max_boxes=7)
    assert not short.complete and short.n_boxes <= 7
    full = search_critical_points(_two_wells(), [-1, -1], [1, 1])
    assert full.complete and len(full.points) == 3


def test_critical_points_just_outside_the_box_are_left_out() -> None:
    """q'(x) = (x - 0.3)(x - 1.0000005) on [-1, 1]: the second root is outside the box by
    5e-7, more than the search's 1e-10; only 0.3 is listed."""
    d = np.polynomial.polynomial.polyfromroots([0.3, 1.0 + 5e-7])
    q = NestedPolynomial(np.polynomial.polynomial.polyint(d))
    [p] = search_critical_points(q, -1.0, 1.0).points
    assert p.point[0] == pytest.approx(0.3, abs=1e-12)


def test_critical_points_within_rounding_of_the_faces_are_put_on_them() -> None:
    """q'(x) = x^2 - (1 + 5e-11)^2 on [-1, 1]: roots within 1e-10 outside both faces count
    as on the box, and are reported on its faces, never outside."""
    q = NestedPolynomial(np.polynomial.polynomial.polyint([-((1 + 5e-11) ** 2), 0.0, 1.0]))
    points = search_critical_points(q, -1.0, 1.0).points
    assert sorted(float(p.point[0]) for p in points) == [-1.0, 1.0]


def test_the_degeneracy_tolerance_is_the_callers() -> None:
    """q = u^2 + 1e-6 v^2: Hessian eigenvalues 2 and 2e-6. A minimum at the default
    relative tolerance (1e-9), degenerate at 1e-3."""
    c = np.zeros((3, 3))
    c[2, 0], c[0, 2] = 1.0, 1e-6
    q = NestedPolynomial(c)
    [default] = search_critical_points(q, [-1, -1], [1, 1]).points
    [loose] = search_critical_points(q, [-1, -1], [1, 1], degenerate_rtol=1e-3).points
    assert (default.kind, loose.kind) == ("minimum", "degenerate")


def test_the_result_records_the_box_it_searched() -> None:
    for q, lo, hi in [
        (NestedPolynomial([0.0, -3.0, 0.0, 1.0]), [-2.0], [2.5]),
        (_two_wells(), [-1.0, -0.5], [1.0, 0.75]),
    ]:
        result = search_critical_points(q, lo, hi)
        np.testing.assert_array_equal(result.lower, lo)
        np.testing.assert_array_equal(result.upper, hi)


def test_a_box_with_one_infinite_corner_is_refused() -> None:
    for lower, upper in [([0.0, np.nan], [1.0, 1.0]), ([0.0, 0.0], [1.0, np.inf])]:
        with pytest.raises(ValueError, match=r"^box corners must be finite$"):
            _subdivision.as_box(2, lower, upper)


# -- the polynomial model and its kernels -------------------------------------------------


def test_derivatives_and_affine_maps_keep_the_variables_names() -> None:
    q = NestedPolynomial(np.arange(6.0).reshape(2, 3), variables=("x", "y"))
    assert q.derivative(0).variables == q.derivative(1).variables == ("x", "y")
    assert q.compose_affine([2.0, 0.5], [0.1, -0.2]).variables == ("x", "y")


def test_a_derivative_along_a_missing_axis_is_refused() -> None:
    q = NestedPolynomial(np.ones((2, 3)))
    for axis in (2, -1, 5):
        with pytest.raises(ValueError, match=rf"^axis must be in \[0, 2\), got {axis}$"):
            q.derivative(axis)


def test_the_tensor_kernels_support_up_to_23_dimensions() -> None:
    """Axes are named by 24 letters, one of them kept for the contraction: 23 dimensions
    contract (here all of size 1: the constant 3), 24 are refused with a message."""
    ones = [np.ones((1, 1))] * 23
    out = _tensor.contract_axes(np.full((1,) * 23, 3.0), ones)
    assert out.shape == (1,) * 23 and float(out.ravel()[0]) == 3.0
    with pytest.raises(ValueError, match=r"^at most 23 dimensions are supported$"):
        _tensor.contract_axes(np.full((1,) * 24, 3.0), [*ones, np.ones((1, 1))])


def test_the_model_holds_float_coefficients_whatever_numbers_it_is_given() -> None:
    for given in ([1, 2, 3], [True, False], [Fraction(1, 3), 2, 0.5]):
        c = NestedPolynomial(given).coefficients
        assert c.dtype == np.float64 and not c.flags.writeable
    np.testing.assert_array_equal(NestedPolynomial([Fraction(1, 4), 2]).coefficients, [0.25, 2.0])


def test_non_finite_coefficients_are_refused_with_the_message() -> None:
    for bad in ([1.0, np.nan], [np.inf], [[0.0, -np.inf]]):
        with pytest.raises(ValueError, match=r"^coefficients must be finite \(no NaN or inf\)$"):
            NestedPolynomial(bad)


def test_box_corners_given_as_exact_numbers_are_accepted() -> None:
    q = NestedPolynomial([0.0, -3.0, 0.0, 1.0])  # x^3 - 3x: minimum at 1, maximum at -1
    result = search_critical_points(q, [Fraction(-3, 2)], [Fraction(5, 2)])
    assert [p.kind for p in result.points] == ["minimum", "maximum"]
    assert result.lower.dtype == np.float64 and result.upper.tolist() == [2.5]
