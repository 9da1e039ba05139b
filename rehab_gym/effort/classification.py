"""Sylvester's criterion on the Hessian at a critical point (paper eq. 27-29)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_gym.effort.nested_polynomial import NestedPolynomial

KINDS = ("minimum", "maximum", "saddle", "degenerate")


def leading_principal_minors(hessian: ArrayLike) -> tuple[float, ...]:
    """Determinants of the top-left ``k x k`` blocks, ``k = 1..d``."""
    h = np.asarray(hessian, dtype=float)
    return tuple(float(np.linalg.det(h[:k, :k])) for k in range(1, h.shape[0] + 1))


def classify_hessian(hessian: ArrayLike, *, atol: float = 0.0, rtol: float = 1e-9) -> str:
    """Sylvester's criterion (eq. 27-29): ``minimum``, ``maximum``, ``saddle``, ``degenerate``.

    ``det H = 0`` is judged in its scale-aware form: the Hessian is *degenerate* when its
    smallest ``|eigenvalue|`` (its 2-norm distance to a singular matrix) is at most
    ``max(atol, rtol * largest |eigenvalue|)``. Otherwise it is a ``minimum`` if every
    leading principal minor is positive, a ``maximum`` if they alternate in sign starting
    negative, else a ``saddle``.

    Args:
        hessian: symmetric ``(d, d)`` matrix.
        atol: absolute tolerance (the Hessian's uncertainty; 0 judges it against itself).
        rtol: relative tolerance.
    """
    h = np.asarray(hessian, dtype=float)
    if h.ndim != 2 or h.shape[0] != h.shape[1] or h.shape[0] == 0:
        raise ValueError(f"hessian must be a square matrix, got shape {h.shape}")
    size = np.abs(np.linalg.eigvalsh(h))
    if size.max() == 0.0 or size.min() <= max(float(atol), rtol * float(size.max())):
        return "degenerate"
    minors = leading_principal_minors(h)
    if all(m > 0 for m in minors):
        return "minimum"
    if all((-1) ** (k + 1) * m > 0 for k, m in enumerate(minors)):
        return "maximum"
    return "saddle"


def hessian_uncertainty(q: NestedPolynomial, u: NDArray[np.float64], delta: float = 1e-7) -> float:
    """Absolute tolerance for :func:`classify_hessian` at ``u`` (box-scaled coordinates).

    ``delta`` times the larger of (a) the sum of the absolute values of the terms making up
    each Hessian entry (cancellation among them leaves rounding noise of that order) and
    (b) the size of the third derivatives (moving the point by ``delta`` changes the Hessian
    by about that much - a degenerate point is only located to about ``sqrt(eps)``).
    """
    d = q.ndim
    au = np.abs(u)
    worst = 0.0
    for j in range(d):
        for k in range(j, d):
            hjk = q.derivative(j).derivative(k)
            worst = max(worst, float(NestedPolynomial(np.abs(hjk.coefficients))(au)))
            for m in range(k, d):
                third = np.abs(hjk.derivative(m).coefficients)
                worst = max(worst, float(NestedPolynomial(third)(au)))
    return delta * worst
