"""Branch-and-bound search for every zero of a polynomial gradient in the box ``[-1, 1]^d``.

Works on ``q(u)``, the polynomial mapped to ``u`` in ``[-1, 1]^d``. Each box of a queue is

1. *excluded* if the Bernstein enclosure of some gradient component over the box does not
   contain 0 (then no critical point lies in it), or if the Krawczyk operator
   ``K(X) = m - Y g(m) + (I - Y H(X)) (X - m)`` (``Y = H(m)^+``, ``H(X)`` the Bernstein
   enclosure of the Hessian) misses the box;
2. *certified* if ``K(X)`` lies inside the box: then the box holds exactly one critical
   point, which Newton's method from ``m`` finds;
3. otherwise bisected across its widest side, until a minimum width or a budget of boxes,
   where it is left *unresolved* and Newton's method from its centre is tried.

Boxes are inflated by 1% before the tests so that a root on a face is inside some box.
Enclosures and ``g(m)`` are widened by a-priori bounds of their floating-point rounding
error, but without directed rounding: the proofs hold up to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from rehab_gym.effort import _tensor
from rehab_gym.effort.nested_polynomial import NestedPolynomial

_INFLATE = 0.01
_SPLIT = 0.5 + 0.0173  # off-centre bisection, so that roots at "round" u are not on faces
_EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class GradientRoots:
    """Zeros of ``grad q`` found in (or near) ``[-1, 1]^d``.

    Unresolved boxes are grouped into regions (connected clusters of touching boxes);
    Newton's method runs from a few box centres of each region.

    Attributes:
        certified: roots each proved unique in its (inflated) box, shape ``(k, d)``.
        unresolved_roots: Newton's results from unresolved boxes' centres, to be verified
            by the caller, shape ``(m, d)``.
        unresolved_labels: the region of each of those, shape ``(m,)``.
        unresolved_steps: size of one more Newton step from each (convergence), ``(m,)``.
        regions: bounding box ``(lo, hi)`` of each unresolved region.
        n_boxes: boxes examined.
        n_unresolved_boxes: boxes left unresolved.
    """

    certified: NDArray[np.float64]
    unresolved_roots: NDArray[np.float64]
    unresolved_labels: NDArray[np.intp]
    unresolved_steps: NDArray[np.float64]
    regions: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...]
    n_boxes: int
    n_unresolved_boxes: int


def as_box(d: int, lower: ArrayLike, upper: ArrayLike) -> tuple[NDArray, NDArray]:
    """Validate a search box: corners of shape ``(d,)`` (scalars broadcast), finite, lo < hi."""
    try:
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (d,)).copy()
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (d,)).copy()
    except ValueError:
        raise ValueError(
            f"box corners must have {d} components, got {lower!r}, {upper!r}"
        ) from None
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("box corners must be finite")
    if np.any(hi <= lo):
        raise ValueError(f"box needs upper > lower in every dimension, got {lo} and {hi}")
    return lo, hi


def newton_step(q: NestedPolynomial, t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Newton steps ``H(t)^+ grad q(t)`` for a batch of points (pseudo-inverse)."""
    if t.shape[0] == 0:
        return np.zeros_like(t)
    return np.einsum("bij,bj->bi", np.linalg.pinv(q.hessian(t)), q.gradient(t))


def newton(q: NestedPolynomial, starts: NDArray[np.float64], iterations: int = 80) -> NDArray:
    """Batched Newton iteration on ``grad q = 0``, shape ``(N, d)``."""
    t = np.array(starts, dtype=float)
    for _ in range(iterations):
        if t.shape[0] == 0:
            break
        step = newton_step(q, t)
        step[~np.isfinite(step)] = 0.0
        t = t - step
        if np.max(np.abs(step)) < 1e-15:
            break
    return t


def _rounding_factor(coefficients: NDArray) -> float:
    """Generous a-priori bound of the relative rounding error of our polynomial kernels:
    ``16 eps (n + 1) 3^n``, with ``n`` the total degree of the coefficient array (the sum of
    its degrees per axis). The search widens an enclosure by it times the sum of the
    absolute coefficients, and ``g(m)`` by it times ``|grad q|(|m|)``."""
    total = int(sum(n - 1 for n in coefficients.shape))
    return 16.0 * _EPS * (total + 1) * 3.0**total


def gradient_roots(
    q: NestedPolynomial,
    *,
    min_width: float = 1e-7,
    max_boxes: int = 200_000,
    max_newton: int = 4096,
) -> GradientRoots:
    """Find every zero of ``grad q`` in ``[-1, 1]^d`` (see the module docstring).

    Args:
        q: the polynomial in box-scaled coordinates.
        min_width: boxes narrower than this are left unresolved.
        max_boxes: most boxes examined in all; beyond it every remaining box is unresolved.
        max_newton: most unresolved boxes from whose centres Newton's method is run
            (up to 8 per region, at least one: with more regions than ``max_newton``
            every region still gets its one start).
    """
    d = q.ndim
    grads = [q.derivative(j).coefficients for j in range(d)]
    abs_grads = [NestedPolynomial(np.abs(c)) for c in grads]
    hess = {
        (j, k): q.derivative(j).derivative(k).coefficients for j in range(d) for k in range(j, d)
    }
    g_slack = [_rounding_factor(c) * np.abs(c).sum() for c in grads]
    h_slack = {jk: _rounding_factor(c) * np.abs(c).sum() for jk, c in hess.items()}
    g_err = np.array([_rounding_factor(c) for c in grads])
    lo, hi = -np.ones((1, d)), np.ones((1, d))
    found: list[NDArray] = []
    stuck_lo: list[NDArray] = []
    stuck_hi: list[NDArray] = []
    n_boxes = 0
    eye = np.eye(d)
    while lo.shape[0] > 0:
        n_boxes += lo.shape[0]
        mid = 0.5 * (lo + hi)
        rad = 0.5 * (hi - lo) * (1.0 + _INFLATE)
        big_lo, big_hi = mid - rad, mid + rad
        keep = np.ones(lo.shape[0], dtype=bool)
        for c, s in zip(grads, g_slack, strict=True):
            g_lo, g_hi = _tensor.bernstein_bounds(c, big_lo, big_hi)
            keep &= (g_lo <= s) & (g_hi >= -s)
        lo, hi, mid, rad, big_lo, big_hi = (a[keep] for a in (lo, hi, mid, rad, big_lo, big_hi))
        if lo.shape[0] == 0:
            break
        h_c = np.empty((lo.shape[0], d, d))
        h_r = np.empty_like(h_c)
        for (j, k), c in hess.items():
            e_lo, e_hi = _tensor.bernstein_bounds(c, big_lo, big_hi)
            h_c[:, j, k] = h_c[:, k, j] = 0.5 * (e_lo + e_hi)
            h_r[:, j, k] = h_r[:, k, j] = 0.5 * (e_hi - e_lo) + h_slack[(j, k)]
        y = np.linalg.pinv(q.hessian(mid))
        g_mid = q.gradient(mid)
        g_rad = g_err * np.stack([a(np.abs(mid)) for a in abs_grads], axis=-1)
        yg = np.einsum("bij,bj->bi", y, g_mid)
        a = np.abs(eye - y @ h_c) + np.abs(y) @ h_r
        k_rad = np.einsum("bij,bj->bi", a, rad) + np.einsum("bij,bj->bi", np.abs(y), g_rad)
        ok = np.all(np.isfinite(a), axis=(1, 2)) & np.all(np.isfinite(yg), axis=1)
        certified = ok & np.all(np.abs(yg) + k_rad < rad * (1.0 - 1e-9), axis=1)
        empty = ok & np.any(np.abs(yg) > k_rad + rad * (1.0 + 1e-9), axis=1)
        if np.any(certified):
            found.append(_refine(q, mid[certified], big_lo[certified], big_hi[certified]))
        rest = ~certified & ~empty
        lo, hi = lo[rest], hi[rest]
        width = hi - lo
        stop = np.max(width, axis=1) < min_width
        if n_boxes + 2 * lo.shape[0] > max_boxes:
            stop[:] = True
        stuck_lo.append(lo[stop])
        stuck_hi.append(hi[stop])
        lo, hi, width = lo[~stop], hi[~stop], width[~stop]
        axis = np.argmax(width, axis=1)
        rows = np.arange(lo.shape[0])
        cut = lo[rows, axis] + _SPLIT * width[rows, axis]
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[rows, axis] = cut
        right_lo[rows, axis] = cut
        lo, hi = np.vstack([lo, right_lo]), np.vstack([left_hi, hi])
    s_lo = np.vstack(stuck_lo) if stuck_lo else np.empty((0, d))
    s_hi = np.vstack(stuck_hi) if stuck_hi else np.empty((0, d))
    starts, labels, regions = _regions(s_lo, s_hi, max_newton)
    roots = newton(q, starts)
    return GradientRoots(
        certified=np.vstack(found) if found else np.empty((0, d)),
        unresolved_roots=roots,
        unresolved_labels=labels,
        unresolved_steps=np.max(np.abs(newton_step(q, roots)), axis=1, initial=0.0),
        regions=regions,
        n_boxes=n_boxes,
        n_unresolved_boxes=s_lo.shape[0],
    )


def _regions(lo: NDArray, hi: NDArray, max_newton: int) -> tuple[NDArray, NDArray, tuple]:
    """Group boxes into touching clusters; pick up to 8 start centres per cluster."""
    n, d = lo.shape
    if n == 0:
        return np.empty((0, d)), np.empty(0, dtype=np.intp), ()
    mid = 0.5 * (lo + hi)
    reach = float(np.max(hi - lo)) * (1.0 + 1e-9)
    pairs = cKDTree(mid).query_pairs(reach, p=np.inf, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_comp, labels = connected_components(graph, directed=False)
    per = max(1, min(8, max_newton // n_comp))
    starts, start_labels, regions = [], [], []
    for k in range(n_comp):
        members = np.flatnonzero(labels == k)
        pick = members[
            np.unique(np.linspace(0, members.size - 1, min(per, members.size)).astype(int))
        ]
        starts.append(mid[pick])
        start_labels.append(np.full(pick.size, k, dtype=np.intp))
        regions.append((lo[members].min(axis=0), hi[members].max(axis=0)))
    return np.vstack(starts), np.concatenate(start_labels), tuple(regions)


def _refine(q: NestedPolynomial, mid: NDArray, lo: NDArray, hi: NDArray) -> NDArray[np.float64]:
    """Newton from each certified box's centre; chord steps where Newton leaves the box."""
    t = newton(q, mid)
    span = hi - lo
    bad = ~np.all((t >= lo - 1e-9 * span) & (t <= hi + 1e-9 * span) & np.isfinite(t), axis=1)
    if np.any(bad):
        # Chord iteration t <- t - Y g(t): it maps the box into K(X), inside the box.
        yb = np.linalg.pinv(q.hessian(mid[bad]))
        tb = mid[bad]
        for _ in range(2000):
            step = np.einsum("bij,bj->bi", yb, q.gradient(tb))
            tb = np.clip(tb - step, lo[bad], hi[bad])
            if np.max(np.abs(step)) < 1e-15:
                break
        t[bad] = newton(q, tb, iterations=5)
    return t
