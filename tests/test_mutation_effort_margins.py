"""The root search's margins: tolerances, budgets and iteration counts at their edges
(written against the "margin" mutants of docs/mutation.md that mutation testing left alive).

Each test builds an input that lands on, or just past, one bound of the search and checks
the documented behaviour there against a known answer: a closed form, the roots of the
derivative by hand, or a property any correct search has (a budget never exceeded, a zero
of the gradient never lost). Where a bound is only reachable by faults (an overflowing
Krawczyk term, a non-finite Newton step), the fault is injected and the test holds what
the guard is for.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from rehab_gym.effort import _subdivision, search_critical_points
from rehab_gym.effort.critical_points import _deduplicate, _roots_1d
from rehab_gym.effort.nested_polynomial import NestedPolynomial

P = np.polynomial.polynomial


def _two_wells() -> NestedPolynomial:
    """q(u, v) = (u^2 - 0.25)^2 + v^2: minima at (+-0.5, 0), a saddle at (0, 0)."""
    c = np.zeros((5, 3))
    c[0, 0], c[2, 0], c[4, 0], c[0, 2] = 0.0625, -0.5, 1.0, 1.0
    return NestedPolynomial(c)


def _with_derivative(d: list[float]) -> NestedPolynomial:
    """The 1-D polynomial whose derivative has the power-basis coefficients ``d``."""
    return NestedPolynomial(P.polyint(d))


# -- _regions: which unresolved boxes form one region, and where Newton starts ------------


def test_boxes_a_gap_apart_are_separate_regions() -> None:
    """Boxes [0, 1] and [2, 3] do not touch (a gap of one box width): two regions, each
    bounded by its own box. Kills ``_regions`` 21, 22 (reach of two box widths)."""
    starts, labels, regions = _subdivision._regions(
        np.array([[0.0], [2.0]]), np.array([[1.0], [3.0]]), 4096
    )
    assert len(regions) == 2 and sorted(labels.tolist()) == [0, 1]
    bounds = sorted((float(lo[0]), float(hi[0])) for lo, hi in regions)
    assert bounds == [(0.0, 1.0), (2.0, 3.0)]
    np.testing.assert_array_equal(np.sort(starts[:, 0]), [0.5, 2.5])


def test_boxes_touching_only_at_a_corner_are_one_region() -> None:
    """[0, 1]^2 and [1, 2]^2 share the corner (1, 1): touching boxes, one region (a
    degenerate point on the corner must not be split in two). Their centres are 1 apart
    per axis (Chebyshev) but sqrt(2) apart (Euclidean). Kills ``_regions`` 28."""
    _, labels, regions = _subdivision._regions(
        np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[1.0, 1.0], [2.0, 2.0]]), 4096
    )
    assert labels.tolist() == [0, 0]
    [(lo, hi)] = regions
    np.testing.assert_array_equal(lo, [0.0, 0.0])
    np.testing.assert_array_equal(hi, [2.0, 2.0])


def test_a_region_of_fewer_than_eight_boxes_starts_newton_from_each() -> None:
    """Up to 8 starts a region: a region of 3 boxes in a row gets all 3 centres, the last
    box's included. Kills ``_regions`` 75 (``members.size - 2``: the last never a start)."""
    lo = np.array([[0.0], [1.0], [2.0]])
    starts, labels, regions = _subdivision._regions(lo, lo + 1.0, 4096)
    assert len(regions) == 1 and labels.tolist() == [0, 0, 0]
    np.testing.assert_array_equal(np.sort(starts[:, 0]), [0.5, 1.5, 2.5])


# -- newton: its iteration count and its stopping and safety rules --------------------------


def test_newton_runs_80_iterations_by_default() -> None:
    """q(u) = u^5 / 5: the Newton step is u^4 / (4 u^3) = u / 4, so each iteration
    multiplies u by 3/4 exactly (a closed form), and no step falls below 1e-15 within 80.
    From u = 1 the documented default of 80 iterations ends at (3/4)^80.
    Kills ``newton`` 1 (81 iterations)."""
    q = NestedPolynomial([0.0, 0.0, 0.0, 0.0, 0.0, 0.2])
    t = _subdivision.newton(q, np.array([[1.0]]))
    assert t[0, 0] == pytest.approx(0.75**80, rel=1e-12)
    assert _subdivision.newton(q, np.array([[1.0]]), iterations=3)[0, 0] == pytest.approx(
        0.75**3, rel=1e-14
    )


def _scripted_steps(monkeypatch, steps: list[list[float]]) -> list[int]:  # type: ignore[no-untyped-def]
    """Make ``newton_step`` return these steps, one per call (then zeros); count calls."""
    calls: list[int] = []

    def newton_step(q, t):  # type: ignore[no-untyped-def]
        calls.append(1)
        k = len(calls) - 1
        row = steps[k] if k < len(steps) else [0.0] * t.shape[0]
        return np.array(row, dtype=float).reshape(t.shape)

    monkeypatch.setattr(_subdivision, "newton_step", newton_step)
    return calls


def test_newton_stops_only_once_a_step_is_below_1e_15(monkeypatch) -> None:
    """A step of exactly 1e-15 is not below 1e-15: Newton's iteration goes on, and the next
    step (0.25) is taken. Kills ``newton`` 25 (``<=``)."""
    calls = _scripted_steps(monkeypatch, [[1e-15], [0.25]])
    t = _subdivision.newton(None, np.array([[0.5]]))  # type: ignore[arg-type]
    assert t[0, 0] == 0.5 - 1e-15 - 0.25
    assert len(calls) == 3  # 1e-15, 0.25, then 0 (below 1e-15: stop)


def test_a_non_finite_newton_step_leaves_its_point_where_it_is(monkeypatch) -> None:
    """A NaN or infinite step (a singular or overflowing Hessian) is no step: that point
    stays finite and where it was; the other points move. Kills ``newton`` 17 (NaN put in
    its place) and 20 (1)."""
    _scripted_steps(monkeypatch, [[np.nan, np.inf, -np.inf, 0.5]])
    t = _subdivision.newton(None, np.array([[0.1], [0.2], [0.3], [0.4]]))  # type: ignore[arg-type]
    np.testing.assert_array_equal(t[:, 0], [0.1, 0.2, 0.3, 0.4 - 0.5])


# -- _refine: the chord iteration's count and its stopping rule -----------------------------


class _ChordOnly:
    """A stand-in polynomial for the chord iteration: Hessian 1 everywhere, and gradients
    read from a script (one per call, then the last again)."""

    def __init__(self, gradients: list[float]) -> None:
        self.gradients, self.calls = gradients, 0

    def hessian(self, t):  # type: ignore[no-untyped-def]
        return np.ones((t.shape[0], 1, 1))

    def gradient(self, t):  # type: ignore[no-untyped-def]
        g = self.gradients[min(self.calls, len(self.gradients) - 1)]
        self.calls += 1
        return np.full(t.shape, g)


def _refine_by_chords_only(monkeypatch, q: _ChordOnly) -> float:  # type: ignore[no-untyped-def]
    """``_refine`` on the box [0, 1] with Newton made to leave it (so the chord iteration
    runs) and the last Newton polish made a no-op, so that the chord iteration's own end
    is returned."""
    calls: list[int] = []

    def newton(q_, starts, iterations=80):  # type: ignore[no-untyped-def]
        calls.append(iterations)
        return np.full_like(starts, 5.0) if len(calls) == 1 else np.array(starts, dtype=float)

    monkeypatch.setattr(_subdivision, "newton", newton)
    t = _subdivision._refine(q, np.array([[0.5]]), np.array([[0.0]]), np.array([[1.0]]))  # type: ignore[arg-type]
    assert calls == [80, 5]
    return float(t[0, 0])


def test_the_chord_iteration_takes_at_most_2000_steps(monkeypatch) -> None:
    """A chord iteration that never converges (constant step 1e-4 with H = 1) is cut off
    after its 2000 steps: from 0.5 it ends at 0.5 + 2000 * 1e-4 = 0.7, inside the box.
    Kills ``_refine`` 32 (2001 steps)."""
    q = _ChordOnly([-1e-4])
    assert _refine_by_chords_only(monkeypatch, q) == pytest.approx(0.7, abs=1e-9)
    assert q.calls == 2000


def test_the_chord_iteration_stops_only_once_a_step_is_below_1e_15(monkeypatch) -> None:
    """A chord step of exactly 1e-15 is not below 1e-15: the iteration goes on and takes
    the next step (0.25). Kills ``_refine`` 53 (``<=``)."""
    q = _ChordOnly([1e-15, 0.25, 0.0])
    assert _refine_by_chords_only(monkeypatch, q) == 0.5 - 1e-15 - 0.25
    assert q.calls == 3


# -- gradient_roots: exclusion, certification, width and budget at their edges -------------


def test_a_gradient_component_that_is_identically_zero_excludes_nothing() -> None:
    """q(u, v) = u^2 does not depend on v: dq/dv is 0 everywhere (its enclosure is exactly
    [0, 0], on both bounds of the test), and every point (0, v) is a (degenerate)
    critical point. The search must keep the boxes along u = 0, so it is not complete and
    lists points on that line. Kills ``gradient_roots`` 86, 87 (``<`` / ``>``: 0 would
    exclude the whole box, "complete" with no point)."""
    c = np.zeros((3, 1))
    c[2, 0] = 1.0
    result = search_critical_points(NestedPolynomial(c), [-1, -1], [1, 1], max_boxes=50)
    assert not result.complete and result.n_unresolved > 0
    assert len(result.points) >= 1
    for p in result.points:
        assert abs(p.point[0]) < 1e-9 and -1.0 <= p.point[1] <= 1.0
        assert p.kind == "degenerate"


def test_a_budget_of_exactly_the_boxes_the_search_needs_is_enough() -> None:
    """``max_boxes`` is the most boxes examined in all: a budget equal to what the full
    search examines (measured with the default budget) lets it finish, every root
    certified. Kills ``gradient_roots`` 234 (``>=``: stops one level short) and 232 (3
    boxes counted per bisection)."""
    full = _subdivision.gradient_roots(_two_wells())
    assert full.n_unresolved_boxes == 0
    exact = _subdivision.gradient_roots(_two_wells(), max_boxes=full.n_boxes)
    assert exact.n_boxes == full.n_boxes and exact.n_unresolved_boxes == 0
    found = sorted(map(tuple, np.round(exact.certified, 12)))
    assert found == [(-0.5, 0.0), (0.0, 0.0), (0.5, 0.0)]


def test_a_box_exactly_min_width_wide_is_still_bisected() -> None:
    """Boxes *narrower* than ``min_width`` are left unresolved: the first box, 2 wide, is
    bisected when ``min_width`` is 2 (both its sides, 7 boxes in all: each half is still
    2 wide across v), and is left unresolved at once when ``min_width`` is just above 2.
    Kills ``gradient_roots`` 229 (``<=``)."""
    at = _subdivision.gradient_roots(_two_wells(), min_width=2.0)
    assert at.n_boxes == 7 and at.n_unresolved_boxes > 0
    above = _subdivision.gradient_roots(_two_wells(), min_width=float(np.nextafter(2.0, 3.0)))
    assert above.n_boxes == 1 and above.n_unresolved_boxes == 1


def test_the_first_box_is_certified_when_its_krawczyk_image_lies_inside() -> None:
    """q'(u) = u + 0.3 u^2: zeros at 0 and -1/0.3 (outside). On the inflated first box
    X = [-1.01, 1.01], q'' = 1 + 0.6 u ranges over [1 - 0.606, 1 + 0.606] and H(0) = 1,
    so by hand K(X) = 0 - 0 + (1 - [0.394, 1.606]) X = [-0.612, 0.612], inside X: one box,
    certified, the root 0. (An enclosure of q'' three times too wide, radius 1.818, gives
    K(X) = [-1.84, 1.84], not inside.) Kills ``gradient_roots`` 113."""
    roots = _subdivision.gradient_roots(_with_derivative([0.0, 1.0, 0.3]))
    assert roots.n_boxes == 1
    np.testing.assert_allclose(roots.certified, [[0.0]], atol=1e-15)


def test_a_box_whose_inflated_copy_holds_a_zero_is_not_excluded() -> None:
    """q'(u) = u - r with r = 1.01 (1 - 1e-10): the zero lies inside the inflated first
    box [-1.01, 1.01] (by 1e-10 of its half-width), so that box may not be excluded,
    though its Newton point is within the 1e-9 margin of the face; it is bisected (3
    boxes), and the halves, inflated by 1% of their own width, exclude it (r > 1.005).
    Kills ``gradient_roots`` 201, 202 (a margin of ``rad / (1 + 1e-9)`` or
    ``rad * (1 - 1e-9)`` excludes the box holding the zero)."""
    r = 1.01 * (1 - 1e-10)
    assert -1.01 < r < 1.01
    roots = _subdivision.gradient_roots(_with_derivative([-r, 1.0]))
    assert roots.n_boxes == 3
    assert roots.certified.shape == (0, 1) and roots.n_unresolved_boxes == 0


def test_a_box_whose_krawczyk_image_misses_it_is_excluded_at_once() -> None:
    """grad q = (u + v - 1.9, u - v - 1.9): its only zero (1.9, 0) lies outside the
    inflated first box, though each component vanishes somewhere in it (the Bernstein
    test keeps the box). q is quadratic, so K(X) is the Newton point (1.9, 0) itself, and
    it misses the box: excluded, one box examined. Kills ``gradient_roots`` 203, 204 (a
    margin of two box radii keeps it)."""
    c = np.zeros((3, 3))
    c[2, 0], c[1, 1], c[1, 0], c[0, 2], c[0, 1] = 0.5, 1.0, -1.9, -0.5, -1.9
    q = NestedPolynomial(c)
    np.testing.assert_allclose(q.gradient(np.array([[1.9, 0.0]])), [[0.0, 0.0]], atol=1e-15)
    roots = _subdivision.gradient_roots(q)
    assert roots.n_boxes == 1
    assert roots.certified.shape == (0, 2) and roots.n_unresolved_boxes == 0


# -- the Krawczyk tests and the a-priori rounding bound at exact ties ----------------------
#
# The inequalities are evaluated in floating point, so their ties are found here by stepping
# through neighbouring floats, at run time, on an independent account of the quantities the
# search compares: the first box's inflated radius, K(X)'s centre and radius by hand, and
# the rounding bound's documented values (``_rounding_factor``: 16 eps (n + 1) 3^n, n the
# coefficient array's total degree, times the sum of its absolute coefficients). No constant
# of this machine's rounding is written down, and Y = H(m)^+ is exact in both examples, computed
# in closed form in place of LAPACK's pseudo-inverse (1 in 1-D, an integer inverse in 2-D),
# so no LAPACK rounding enters.

_EPS = float(np.finfo(float).eps)
_RAD = 0.5 * 2.0 * (1.0 + 0.01)  # the first box [-1, 1], inflated by 1 %, in each axis


def _rounding_bound(total_degree: int) -> float:
    """The documented a-priori relative rounding bound, 16 eps (n + 1) 3^n, by hand."""
    return {0: 16.0, 1: 96.0, 2: 432.0, 3: 1728.0}[total_degree] * _EPS


def _step_to_tie(f, x: float, target: float) -> float:  # type: ignore[no-untyped-def]
    """The float nearest ``x`` at which the increasing ``f`` equals ``target`` exactly."""
    for _ in range(1000):
        value = f(x)
        if value == target:
            return x
        x = math.nextafter(x, -math.inf if value > target else math.inf)
    raise AssertionError(f"no float near {x!r} lands exactly on {target!r}")


def _closed_form_inverse(h: NDArray) -> NDArray:
    """Batched 1 x 1 or 2 x 2 inverse by the adjugate: exact for the matrices used here."""
    if h.shape[-1] == 1:
        return 1.0 / h
    a, b, c, d = h[..., 0, 0], h[..., 0, 1], h[..., 1, 0], h[..., 1, 1]
    adj = np.stack([np.stack([d, -b], -1), np.stack([-c, a], -1)], -2)
    return adj / (a * d - b * c)[..., None, None]


def test_krawczyk_inclusion_is_strict_at_an_exact_tie(monkeypatch) -> None:
    """q'(u) = c + u on the first box: H = 1, Y = 1 (in closed form), so K(X) =
    -c + [-k, k], with k = (16 eps) * 1.01 + (96 eps) |c| (the Hessian's rounding bound
    times the radius, and the gradient's at m = 0). The box is certified only when
    |c| + k < 1.01 (1 - 1e-9): at the float c where the two sides are equal it is
    bisected (3 boxes, the root -c just
    beyond the halves' inflated copies), one float below it is certified in the first round
    (1 box, the root -c). Kills ``gradient_roots`` 186 (``<=``) and the rounding bound's
    constants (``_rounding_factor`` 5, 7, 9-13): a larger bound fails the float below, a
    smaller one the tie."""
    monkeypatch.setattr(np.linalg, "pinv", _closed_form_inverse)
    edge = _RAD * (1.0 - 1e-9)

    def left(c: float) -> float:
        h_rad = 0.0 + _rounding_bound(0) * 1.0  # q'' = [1]: total degree 0, sum |c| = 1
        g_rad = _rounding_bound(1) * abs(c)  # q' = [c, 1] at |m| = 0
        return abs(c) + (h_rad * _RAD + 1.0 * g_rad)

    tie = _step_to_tie(left, edge, edge)
    inside = math.nextafter(tie, 0.0)
    assert left(inside) < edge
    at_tie = _subdivision.gradient_roots(_with_derivative([tie, 1.0]))
    assert at_tie.n_boxes == 3 and at_tie.certified.shape == (0, 1)
    below = _subdivision.gradient_roots(_with_derivative([inside, 1.0]))
    assert below.n_boxes == 1
    np.testing.assert_allclose(below.certified, [[-inside]], rtol=0, atol=1e-15)


def test_krawczyk_exclusion_is_strict_at_an_exact_tie(monkeypatch) -> None:
    """q = u^2 + u v + v^2 / 2 + (2t - 1/4) u + t v: H = [[2, 1], [1, 1]], Y = [[1, -1],
    [-1, 2]], the zero (1/4 - t, -1/4) and K(X) = -Y g(0) + [-k, k] with k = |Y| (slack of H)
    X's radius + |Y| (slack of g(0)). For t near 1.26 each gradient component vanishes in the
    box (the Bernstein test keeps it), and the first component of K misses it when
    t - 1/4 > k_1 + 1.01 (1 + 1e-9). At the float t where the two sides are equal the box is
    kept (3 boxes); one float beyond it is excluded in the first round (1 box). The inverse
    Y is computed in closed form (exact here) in place of LAPACK's. Kills
    ``gradient_roots`` 199 (``>=``)."""
    monkeypatch.setattr(np.linalg, "pinv", _closed_form_inverse)
    y = np.array([[1.0, -1.0], [-1.0, 2.0]])
    # the Hessian's entries' coefficient arrays have shapes (1, 3), (2, 2), (3, 1): total
    # degree 2, sums 2, 1, 1; the gradient's have shapes (2, 3) and (3, 2): total degree 3
    h_slack = _rounding_bound(2) * np.array([[2.0, 1.0], [1.0, 1.0]])
    rad = np.array([_RAD, _RAD])

    def sides(t: float) -> tuple[float, float]:
        g0 = np.array([2.0 * t - 0.25, t])
        # as the search sums them: the products of |Y| (1 or 2) are exact, those with the
        # radius are not, so that sum is taken by the same einsum the search uses
        a = (np.abs(y) @ h_slack)[None]
        k = np.einsum("bij,bj->bi", a, rad[None])[0] + np.abs(y) @ (_rounding_bound(3) * np.abs(g0))
        return float(abs(y[0] @ g0)), float(k[0] + _RAD * (1.0 + 1e-9))

    def q_of(t: float) -> NestedPolynomial:
        c = np.zeros((3, 3))
        c[2, 0], c[1, 1], c[0, 2], c[1, 0], c[0, 1] = 1.0, 1.0, 0.5, 2.0 * t - 0.25, t
        return NestedPolynomial(c)

    # the left side, (2t - 1/4) - t, grows by about a float of t per step of t, the right
    # side by far less: start where they nearly agree and step t until they are equal
    t = _step_to_tie(lambda s: sides(s)[0] - sides(s)[1], 0.25 + sides(1.26)[1], 0.0)
    assert sides(t)[0] == sides(t)[1]
    beyond = math.nextafter(t, math.inf)
    assert sides(beyond)[0] > sides(beyond)[1]
    for s in (t, beyond):  # each component vanishes on the box's edge u = -1: kept by Bernstein
        g = q_of(s).gradient(np.array([[-1.0, 2.25 - 2.0 * s], [-1.0, 1.0 - s]]))
        assert abs(g[0, 0]) < 1e-12 and abs(g[1, 1]) < 1e-12
        assert -1.0 < 2.25 - 2.0 * s < 1.0 and -1.0 < 1.0 - s < 1.0
    assert _subdivision.gradient_roots(q_of(t)).n_boxes == 3
    excluded = _subdivision.gradient_roots(q_of(beyond))
    assert excluded.n_boxes == 1 and excluded.n_unresolved_boxes == 0
    assert excluded.certified.shape == (0, 2)


class _Faulty(NestedPolynomial):
    """q with its Hessian and gradient replaced at one point (``at``) by given values: a
    stand-in for an overflowing evaluation, which finite test polynomials do not reach."""

    def __init__(self, coefficients, at: float, hessian: float, gradient: float) -> None:  # type: ignore[no-untyped-def]
        super().__init__(coefficients)
        self._fault = (at, hessian, gradient)

    def _rows(self, t):  # type: ignore[no-untyped-def]
        return np.abs(np.asarray(t, dtype=float)[:, 0] - self._fault[0]) < 1e-12

    def hessian(self, points):  # type: ignore[no-untyped-def]
        h = super().hessian(points)
        h[self._rows(points)] = self._fault[1]
        return h

    def gradient(self, points):  # type: ignore[no-untyped-def]
        g = super().gradient(points)
        g[self._rows(points)] = self._fault[2]
        return g


def _certified_rounds(monkeypatch, q) -> tuple[list[list[float]], NDArray]:  # type: ignore[no-untyped-def]
    """Run the search on q, recording the centres of the boxes certified at each round."""
    rounds: list[list[float]] = []
    real = _subdivision._refine

    def refine(q_, mid, lo, hi):  # type: ignore[no-untyped-def]
        rounds.append(sorted(np.round(mid[:, 0], 6).tolist()))
        return real(q_, mid, lo, hi)

    monkeypatch.setattr(_subdivision, "_refine", refine)
    roots = _subdivision.gradient_roots(q)
    return rounds, roots.certified


# q'(u) = u^2 - 0.25: zeros -0.5 and 0.5. After the first bisection (at u = 0.0346) the
# halves' centres are -0.4827 and 0.5173; the right half is certified in that round, the
# left one is bisected again (its zero -0.5 is certified two rounds later).
_WELLS_1D = P.polyint([-0.25, 0.0, 1.0])
_LEFT_CENTRE = 0.5 * (-1.0 + (-1.0 + (0.5 + 0.0173) * 2.0))


def test_the_example_certifies_the_right_half_in_the_second_round(monkeypatch) -> None:
    """The reference for the two fault tests below: without a fault, the first box
    certified is the right half (centre 0.5173), and the zeros are -0.5 and 0.5."""
    rounds, certified = _certified_rounds(monkeypatch, NestedPolynomial(_WELLS_1D))
    assert rounds[0] == [0.5173]
    np.testing.assert_allclose(np.sort(certified[:, 0]), [-0.5, 0.5], atol=1e-12)


def test_an_overflowing_newton_point_leaves_its_box_undecided(monkeypatch) -> None:
    """With the left half's H(m) = 1e-300 and g(m) = 1e10 (Y g(m) overflows to inf, while
    the Krawczyk matrix, about 1e300, stays finite), that box is neither certified nor
    excluded: it is bisected and its zero -0.5 is still found, while the right half is
    certified in the same round as without the fault. Kills ``gradient_roots`` 164
    (``|``: the box is excluded and -0.5 lost), 173, 175 (one box's infinite Newton
    point holds up the whole round)."""
    q = _Faulty(_WELLS_1D, _LEFT_CENTRE, hessian=1e-300, gradient=1e10)
    rounds, certified = _certified_rounds(monkeypatch, q)
    assert rounds[0] == [0.5173]
    np.testing.assert_allclose(np.sort(certified[:, 0]), [-0.5, 0.5], atol=1e-12)


def test_an_overflowing_krawczyk_matrix_leaves_only_its_box_undecided(monkeypatch) -> None:
    """With the left half's H(m) = 1e-308 (Y = 1e308: the Krawczyk matrix overflows,
    while Y g(m) with g(m) = 1e-10 stays finite), that box is bisected, its zero still
    found, and the right half is certified in the same round as without the fault.
    Kills ``gradient_roots`` 166, 168 (the finiteness of the matrix taken over the whole
    round)."""
    q = _Faulty(_WELLS_1D, _LEFT_CENTRE, hessian=1e-308, gradient=1e-10)
    with np.errstate(over="ignore"):
        rounds, certified = _certified_rounds(monkeypatch, q)
    assert rounds[0] == [0.5173]
    np.testing.assert_allclose(np.sort(certified[:, 0]), [-0.5, 0.5], atol=1e-12)


# -- search_critical_points: which points it accepts ---------------------------------------


def test_an_exact_critical_point_is_accepted_whatever_the_gradient_tolerance() -> None:
    """q(x) = x^2: its vertex 0 has a gradient of exactly 0, so it is a critical point for
    every tolerance, even ``gradient_rtol=0``. Kills ``search_critical_points`` 164
    (``g_norm < tol``: rtol 0 would refuse an exact zero)."""
    q = NestedPolynomial([0.0, 0.0, 1.0])
    [p] = search_critical_points(q, -1.0, 1.0, gradient_rtol=0.0).points
    assert p.point[0] == 0.0 and p.kind == "minimum"


def test_a_critical_point_exactly_1e_10_beyond_the_face_is_put_on_it() -> None:
    """q'(u) = u - (1 + 1e-10) on [-1, 1]: the zero lies exactly at the search's rounding
    allowance of 1e-10 beyond the face (within it, inclusive: "within 1e-10 count as on
    the box"), so it is listed, on the face, by both methods. The subdivision's certified
    root is exactly 1 + 1e-10 (checked), where the search's own face test decides
    (the 1-D companion roots are put on the face before it). Kills
    ``search_critical_points`` 159."""
    q = _with_derivative([-(1.0 + 1e-10), 1.0])
    assert _subdivision.gradient_roots(q).certified.tolist() == [[1.0 + 1e-10]]
    for method in ("subdivision", "companion_roots"):
        [p] = search_critical_points(q, -1.0, 1.0, method=method).points
        assert p.point[0] == 1.0


def test_newton_stalled_where_the_gradient_does_not_vanish_is_no_critical_point() -> None:
    """q(u, v) = u^2 + 1e-6 v + u^2 v: grad q = (2u (1 + v), 1e-6 + u^2) never vanishes,
    so there is no critical point. Cut short after one box, the search starts Newton at
    (0, 0), where the Hessian diag(2, 0) is singular and the pseudo-inverse step is 0:
    Newton "converges" there with gradient (0, 1e-6), 2.5e-7 of the gradient's scale, far
    above the default tolerance 1e-9. Kills ``search_critical_points`` 3 (default
    ``gradient_rtol`` 1.000000001)."""
    c = np.zeros((3, 2))
    c[2, 0], c[0, 1], c[2, 1] = 1.0, 1e-6, 1.0
    result = search_critical_points(NestedPolynomial(c), [-1, -1], [1, 1], max_boxes=1)
    assert not result.complete and result.n_unresolved == 1
    assert result.points == ()


def test_a_point_newton_has_not_brought_to_convergence_is_not_listed() -> None:
    """q(u) = u^21 / 21: one degenerate critical point, 0. Newton's step is u / 20, so
    from the centres of the first bisection's halves (-0.4827, 0.5173) 80 iterations end
    at 0.95^80 of them (about 8e-3, a closed form) with a next step of 4e-4, more than the
    1e-4 a point from an unresolved box needs; its gradient (about 1e-42) passes the
    gradient test. Cut short there (3 boxes), the search lists no point. Kills
    ``search_critical_points`` 173 (a step up to 1.0001 accepted)."""
    q = NestedPolynomial(np.r_[np.zeros(21), 1.0 / 21])
    roots = _subdivision.gradient_roots(q, max_boxes=3)
    mids = np.sort(roots.unresolved_roots[:, 0] / 0.95**80)
    np.testing.assert_allclose(mids, [-0.4827, 0.5173], atol=1e-9)
    np.testing.assert_allclose(roots.unresolved_steps, np.abs(roots.unresolved_roots[:, 0]) / 20)
    assert np.all(roots.unresolved_steps > 1e-4)
    result = search_critical_points(q, -1.0, 1.0, method="subdivision", max_boxes=3)
    assert not result.complete and result.points == ()


# -- _roots_1d: the companion roots' tolerances -----------------------------------------------


def test_a_complex_pair_exactly_at_the_imaginary_tolerance_counts_as_real() -> None:
    """q'(u) = u^2 + 1e-12: companion roots exactly +-1e-6 i (checked), on the tolerance
    of 1e-6 for roots of modulus below 1, inclusive: the pair is taken for a double root
    split by rounding and its real part 0 is passed on. Kills ``_roots_1d`` 29 (``<``)."""
    roots = P.polyroots([1e-12, 0.0, 1.0])
    assert np.all(roots.real == 0.0) and np.all(np.abs(roots.imag) == 1e-6)
    u, complete = _roots_1d(_with_derivative([1e-12, 0.0, 1.0]))
    assert complete and u.shape[0] >= 1 and np.all(u == 0.0)


def test_a_complex_pair_just_beyond_the_imaginary_tolerance_is_no_critical_point() -> None:
    """q'(u) = u^2 + (1.5e-6)^2 > 0 has no real zero, so q has no critical point, though at
    the pair's real part 0 the gradient (2.25e-12) is within the acceptance tolerance: the
    pair, 1.5e-6 off the axis, is beyond the 1e-6 allowed for roots of modulus below 1.
    Kills ``_roots_1d`` 31 (tolerance 1.000001), 36 (``max(2, |root|)``: 2e-6)."""
    q = _with_derivative([1.5e-6**2, 0.0, 1.0])
    assert np.all(np.abs(np.roots([1.0, 0.0, 1.5e-6**2]).imag) > 1.4e-6)
    assert search_critical_points(q, -1.0, 1.0).points == ()


def test_a_root_exactly_1e_6_beyond_the_face_is_passed_on_for_polishing() -> None:
    """q'(u) = u - (1 + 1e-6): its root (exact: the companion of a linear polynomial is a
    division) lies on the 1e-6 allowance beyond the face, inclusive, so ``_roots_1d``
    passes it on, put on the face; the search then leaves it out, since the gradient
    there is 1e-6, not zero. Kills ``_roots_1d`` 40 (``<``)."""
    q = _with_derivative([-(1.0 + 1e-6), 1.0])
    u, complete = _roots_1d(q)
    assert complete
    np.testing.assert_array_equal(u, [[1.0]])
    assert search_critical_points(q, -1.0, 1.0).points == ()


def test_a_double_root_beyond_the_allowance_outside_the_face_is_no_critical_point() -> None:
    """q'(u) = (u - f)^2 with f = 1 + 2e-6: the critical point lies outside [-1, 1], beyond
    the 1e-6 within which a companion root is put on the face, so none is listed, though
    the gradient at the face (4e-12) would pass the gradient test there. Kills
    ``_roots_1d`` 42, 43 (roots kept up to 2 + 1e-6 or 2.000001 from the centre)."""
    f = 1.0 + 2e-6
    q = _with_derivative([f * f, -2.0 * f, 1.0])
    assert float(np.max(np.abs(q.gradient(np.array([[1.0]]))))) < 1e-11
    assert search_critical_points(q, -1.0, 1.0).points == ()


@pytest.mark.parametrize("face", [1.0, -1.0])
def test_a_double_root_of_the_derivative_on_a_face_is_found_by_both_methods(face) -> None:
    """q'(u) = (u - f)^2 on [-1, 1], f a face: q's one critical point is f, degenerate
    (q'' = 0 there too). Newton polishes a double root only to about 1e-8, which left the
    companion method's point just outside the face and dropped it; it is now put on the
    face and found, as the subdivision finds it."""
    q = _with_derivative([face * face, -2.0 * face, 1.0])
    for method in ("companion_roots", "subdivision"):
        [point] = search_critical_points(q, -1.0, 1.0, method=method).points
        assert point.kind == "degenerate"
        assert point.point[0] == pytest.approx(face, abs=1e-7), method


# -- _deduplicate: the tie at 1e-7 and ties of the gradient ---------------------------------


def test_an_unresolved_point_exactly_1e_7_from_a_certified_root_is_dropped() -> None:
    """ "Points from unresolved regions within 1e-7 of a certified root are dropped": at
    exactly 1e-7 (0 and 1e-7 differ by exactly the double 1e-7) it is within. Kills
    ``_deduplicate`` 45 (``< 1e-7``)."""
    u = np.array([[0.0], [1e-7]])
    assert abs(u[1, 0] - u[0, 0]) == 1e-7
    keep = _deduplicate(u, np.array([True, False]), np.array([-1, 0]), np.zeros(2))
    assert keep.tolist() == [0]


def test_points_of_equal_gradient_are_taken_in_the_order_given() -> None:
    """Among points of equal gradient the first given represents its cluster, so the list
    does not depend on the sorting algorithm (NumPy's default quicksort reorders equal
    keys: with NumPy 2.4 on x86-64 it picks point 6 of the even ones). Eight points 1e-9 apart (one
    root) with gradient 1 at the even indices, eight at gradient 0 at the odd ones, as
    certified roots and as two unresolved regions. Kills ``_deduplicate`` 5, 7
    (certified) and 28, 30 (unresolved): the default sort for the stable one."""
    n = 16
    g_norm = np.array([1.0, 0.0] * (n // 2))
    odd = np.arange(n) % 2 == 1
    u = np.where(odd, -0.3, 0.3)[:, None] + 1e-9 * np.arange(n)[:, None]
    certified = _deduplicate(u, np.ones(n, dtype=bool), np.full(n, -1), g_norm)
    assert certified.tolist() == [1, 0]
    labels = odd.astype(int)
    unresolved = _deduplicate(u + 10.0, np.zeros(n, dtype=bool), labels, g_norm)
    assert unresolved.tolist() == [1, 0]


def test_certified_roots_exactly_1e_7_apart_are_one_root() -> None:
    """ "Certified roots at most 1e-7 apart (box-scaled, per axis) are one root": 0 and
    1e-7 differ by exactly the double 1e-7, so they are one root, represented by the one
    of smaller gradient; 2e-7 apart they are two. Kills ``_deduplicate`` 20 (``>=``)."""
    one = _deduplicate(
        np.array([[0.0], [1e-7]]), np.ones(2, bool), np.full(2, -1), np.array([1.0, 0.0])
    )
    assert one.tolist() == [1]
    two = _deduplicate(np.array([[0.0], [2e-7]]), np.ones(2, bool), np.full(2, -1), np.zeros(2))
    assert two.tolist() == [0, 1]


def test_an_unresolved_point_whose_next_newton_step_is_exactly_1e_4_is_listed(monkeypatch) -> None:
    """A point from an unresolved box counts as Newton-converged when one more step is at
    most 1e-4. The search of q(u) = u^21 / 21 cut short at 3 boxes (the test above: one
    unresolved region, its Newton points about 8e-3 from the critical point 0) with
    their next steps set to exactly 1e-4 lists the region once, by its Newton point;
    one ulp above 1e-4 it lists none. Kills ``search_critical_points`` 172 (``<``)."""
    from dataclasses import replace

    q = NestedPolynomial(np.r_[np.zeros(21), 1.0 / 21])
    real = _subdivision.gradient_roots

    def with_steps(step: float):  # type: ignore[no-untyped-def]
        def roots(*args, **kwargs):  # type: ignore[no-untyped-def]
            found = real(*args, **kwargs)
            return replace(found, unresolved_steps=np.full(found.unresolved_steps.shape, step))

        return roots

    monkeypatch.setattr(_subdivision, "gradient_roots", with_steps(1e-4))
    listed = search_critical_points(q, -1.0, 1.0, method="subdivision", max_boxes=3)
    [point] = listed.points
    assert abs(point.point[0]) < 0.01 and not listed.complete
    monkeypatch.setattr(_subdivision, "gradient_roots", with_steps(np.nextafter(1e-4, 1.0)))
    assert search_critical_points(q, -1.0, 1.0, method="subdivision", max_boxes=3).points == ()


# -- the default box budget -----------------------------------------------------------------


def _slanted_line(a: float, c: float) -> NestedPolynomial:
    """q(u, v) = (u + a v - c)^2 / 2: its critical points fill the line u + a v = c, so the
    boxes along it are never certified or excluded and the search runs into its budget."""
    k = np.zeros((3, 3))
    k[2, 0], k[1, 1], k[0, 2] = 0.5, a, 0.5 * a * a
    k[1, 0], k[0, 1], k[0, 0] = -c, -a * c, 0.5 * c * c
    return NestedPolynomial(k)


@pytest.mark.slow
def test_the_default_box_budget_is_200_000() -> None:
    """``max_boxes`` defaults to 200 000 in ``gradient_roots`` and in
    ``search_critical_points``: the search stops once the boxes examined plus twice those
    left to bisect exceed it. On a slanted line of critical points whose search reaches
    exactly 200 001 after a round (a and c found by a scan), the default stops there, as
    ``max_boxes=200_000`` does, and ``max_boxes=200_001`` goes a round further. Kills
    ``gradient_roots`` 2 and ``search_critical_points`` 6 (default 200 001). The count
    rests on many exclusion decisions; where another platform's rounding moves it off the
    edge, the test says so and skips."""
    q = _slanted_line(0.23403149850123459, 0.10002213243977932)
    at = _subdivision.gradient_roots(q, max_boxes=200_000)
    if at.n_boxes + 2 * at.n_unresolved_boxes != 200_001:
        pytest.skip("this platform's rounding moves the search off the budget's edge")
    assert _subdivision.gradient_roots(q).n_boxes == at.n_boxes
    assert _subdivision.gradient_roots(q, max_boxes=200_001).n_boxes > at.n_boxes
    searched = search_critical_points(q, [-1.0, -1.0], [1.0, 1.0])
    assert searched.n_boxes == at.n_boxes and not searched.complete
    wider = search_critical_points(q, [-1.0, -1.0], [1.0, 1.0], max_boxes=200_001)
    assert wider.n_boxes > at.n_boxes
