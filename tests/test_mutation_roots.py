"""The root search's internals on inputs with known answers (written against the mutants
mutation testing left alive, see docs/mutation.md).

The paths exercised here are the search's safety nets: no polynomial of the suite reaches
them, so the tests force them and compare with roots computed another way
(``numpy.roots`` of the derivative's coefficients).
"""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.effort import _subdivision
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
