"""Every critical point of a nested polynomial in a box, classified by Sylvester's criterion.

Method (:func:`search_critical_points`):

* ``d = 1``: the derivative's roots are the eigenvalues of its companion matrix
  (:func:`numpy.polynomial.polynomial.polyroots`); real roots in the interval are polished
  by Newton's method. All critical points are found, up to rounding.
* ``d >= 2``: a branch-and-bound search with Bernstein range enclosures and the Krawczyk
  interval-Newton test (:mod:`rehab_gym.effort._subdivision`). When the search reports
  ``complete=True``, every box of the region was either proved free of critical points or
  proved to hold exactly one, which was found - so the list is complete, up to
  floating-point rounding in the enclosures (widened by a margin, not rounded outward).
  Degenerate critical points (singular Hessian) and non-isolated ones (curves, surfaces)
  cannot be certified; they are found by Newton's method from the boxes left unresolved,
  listed with ``certified=False``, and the search then reports ``complete=False``.

Every reported point has a gradient below ``gradient_rtol`` times the gradient's scale on
the box and lies in the closed box. Its kind comes from the leading principal minors of the
Hessian (paper eq. 27-29). The least-effort point built on this search is
:func:`rehab_gym.effort.minimum.find_minimum` (that module imports this one, not the reverse).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_gym.effort import _subdivision, _tensor
from rehab_gym.effort.classification import (
    KINDS,
    classify_hessian,
    hessian_uncertainty,
    leading_principal_minors,
)
from rehab_gym.effort.nested_polynomial import NestedPolynomial

__all__ = [
    "KINDS",
    "CriticalPoint",
    "CriticalPointSearch",
    "classify_hessian",
    "hessian_uncertainty",
    "leading_principal_minors",
    "list_critical_points",
    "search_critical_points",
]


@dataclass(frozen=True, eq=False)
class CriticalPoint:
    """A point where the gradient vanishes, in the polynomial's variable order.

    Attributes:
        point: coordinates, shape ``(d,)``.
        value: polynomial value there.
        kind: one of :data:`KINDS`.
        gradient: gradient there (numerically ~0).
        hessian: Hessian there, ``(d, d)``.
        minors: leading principal minors of ``hessian``.
        eigenvalues: eigenvalues of ``hessian``, ascending.
        certified: whether the method proved this an isolated critical point, the only one
            nearby (Krawczyk test; in 1-D, a root of the derivative by companion matrix).
        variables: variable names.
    """

    point: NDArray[np.float64]
    value: float
    kind: str
    gradient: NDArray[np.float64]
    hessian: NDArray[np.float64]
    minors: tuple[float, ...]
    eigenvalues: NDArray[np.float64]
    certified: bool
    variables: tuple[str, ...]

    def named(self) -> dict[str, float]:
        """The point as ``{variable: coordinate}``."""
        return {v: float(c) for v, c in zip(self.variables, self.point, strict=True)}

    def __repr__(self) -> str:
        coords = ", ".join(f"{v}={c:+.6g}" for v, c in self.named().items())
        return f"CriticalPoint({coords}; value={self.value:.6g}, kind={self.kind!r})"


@dataclass(frozen=True)
class CriticalPointSearch:
    """Result of :func:`search_critical_points`.

    Attributes:
        points: the critical points, sorted by value.
        complete: whether the method proved the list complete (see the module docstring).
        method: ``"companion_roots"`` (1-D) or ``"subdivision"``.
        n_boxes: boxes examined (subdivision).
        n_unresolved: boxes left unresolved (subdivision).
        unresolved_regions: ``(lower, upper)`` bounds of each cluster of unresolved boxes,
            in original units; each may hold a degenerate critical point or a piece of a
            curve or surface of them, and is represented by at most one point.
        lower: lower corner of the box.
        upper: upper corner of the box.
    """

    points: tuple[CriticalPoint, ...]
    complete: bool
    method: str
    n_boxes: int
    n_unresolved: int
    unresolved_regions: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]


def _roots_1d(q: NestedPolynomial) -> tuple[NDArray, bool]:
    """Real roots of ``q'`` in ``[-1, 1]`` (companion eigenvalues, Newton-polished), those
    within 1e-6 outside a face put on it: Newton brings a multiple root only to about the
    square root of the rounding error (1e-8 for a double one), so a double root on a face
    ends up just outside it. Whether a point so placed is critical is the caller's
    gradient test, made at the face."""
    dq = np.trim_zeros(q.derivative(0).coefficients, "b")
    if dq.size == 0 or not np.any(dq):
        return np.empty((0, 1)), False  # constant: every point is critical
    if dq.size == 1:
        return np.empty((0, 1)), True
    roots = np.polynomial.polynomial.polyroots(dq)
    real = roots.real[np.abs(roots.imag) <= 1e-6 * np.maximum(1.0, np.abs(roots))]
    near = real[np.abs(real) <= 1.0 + 1e-6]
    return np.clip(_subdivision.newton(q, near.reshape(-1, 1)), -1.0, 1.0), True


def _sup(coefficients: NDArray) -> float:
    """Bernstein bound of ``max |poly|`` over ``[-1, 1]^d``."""
    d = coefficients.ndim
    low, high = _tensor.bernstein_bounds(coefficients, -np.ones((1, d)), np.ones((1, d)))
    return float(max(abs(low[0]), abs(high[0])))


def _deduplicate(
    u: NDArray, certified: NDArray, labels: NDArray, g_norm: NDArray
) -> NDArray[np.intp]:
    """Indices to report: one per certified root, one per unresolved region.

    Certified roots at most 1e-7 apart (box-scaled, per axis) are one root. Points from
    unresolved regions within 1e-7 of a certified root are dropped; of the rest, each region
    (``labels``) is reported once, by its point of least gradient.
    """
    cert = np.flatnonzero(certified)
    keep: list[int] = []
    for i in cert[np.argsort(g_norm[cert], kind="stable")]:
        if not keep or np.min(np.max(np.abs(u[keep] - u[i]), axis=1)) > 1e-7:
            keep.append(int(i))
    seen: set[int] = set()
    for i in np.flatnonzero(~certified)[np.argsort(g_norm[~certified], kind="stable")]:
        near = bool(keep) and np.min(np.max(np.abs(u[keep] - u[i]), axis=1)) <= 1e-7
        if not near and int(labels[i]) not in seen:
            seen.add(int(labels[i]))
            keep.append(int(i))
    return np.array(keep, dtype=np.intp)


def search_critical_points(
    poly: NestedPolynomial,
    lower: ArrayLike,
    upper: ArrayLike,
    *,
    method: str = "auto",
    gradient_rtol: float = 1e-9,
    degenerate_rtol: float = 1e-9,
    min_width: float = 1e-7,
    max_boxes: int = 200_000,
) -> CriticalPointSearch:
    """Find and classify every critical point of ``poly`` in the closed box.

    Args:
        poly: the polynomial.
        lower: lower corner in the polynomial's variable order (a scalar applies to all).
        upper: upper corner, ``upper > lower``.
        method: ``"auto"`` (companion roots in 1-D, else subdivision), ``"subdivision"``
            or ``"companion_roots"`` (1-D only).
        gradient_rtol: accept a point when ``max |grad|`` (in box-scaled coordinates
            ``u = (x - center) / half_width``) is below this times the gradient's bound on
            the box; points from unresolved boxes must also be Newton-converged (one more
            step of at most 1e-4, loose because degenerate points are located only
            roughly).
        degenerate_rtol: ``rtol`` of :func:`classify_hessian`, applied to the box-scaled
            Hessian with :func:`hessian_uncertainty` as ``atol``.
        min_width: smallest box side (box-scaled, of 2) before a box is left unresolved.
        max_boxes: budget of boxes for the subdivision; boxes left when it is spent are
            unresolved (the search is then not complete).
    """
    lo, hi = _subdivision.as_box(poly.ndim, lower, upper)
    center, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q = poly.compose_affine(half, center)  # u in [-1, 1]^d
    d = poly.ndim
    if method == "auto":
        method = "companion_roots" if d == 1 else "subdivision"
    if method == "companion_roots":
        if d != 1:
            raise ValueError("method 'companion_roots' needs a 1-D polynomial")
        u, complete = _roots_1d(q)
        certified = np.ones(u.shape[0], dtype=bool)
        steps = np.max(np.abs(_subdivision.newton_step(q, u)), axis=1, initial=0.0)
        labels = np.full(u.shape[0], -1, dtype=np.intp)
        n_boxes = n_unresolved = 0
        regions: tuple = ()
    elif method == "subdivision":
        roots = _subdivision.gradient_roots(q, min_width=min_width, max_boxes=max_boxes)
        u = np.vstack([roots.certified, roots.unresolved_roots])
        certified = np.arange(u.shape[0]) < roots.certified.shape[0]
        steps = np.concatenate([np.zeros(roots.certified.shape[0]), roots.unresolved_steps])
        n_boxes, n_unresolved = roots.n_boxes, roots.n_unresolved_boxes
        complete = n_unresolved == 0
        labels = np.concatenate([np.full(roots.certified.shape[0], -1), roots.unresolved_labels])
        regions = tuple((center + half * a, center + half * b) for a, b in roots.regions)
    else:
        raise ValueError(f"unknown method {method!r}")
    g_scale = max(_sup(q.derivative(j).coefficients) for j in range(d))
    g_norm = np.max(np.abs(q.gradient(u)), axis=1, initial=0.0) if u.size else np.empty(0)
    good = (
        np.all(np.isfinite(u), axis=1)
        & np.all(np.abs(u) <= 1.0 + 1e-10, axis=1)
        & (g_norm <= gradient_rtol * max(g_scale, np.finfo(float).tiny))
        & (certified | (steps <= 1e-4))
    )
    u, certified, g_norm = np.clip(u[good], -1.0, 1.0), certified[good], g_norm[good]
    keep = _deduplicate(u, certified, labels[good], g_norm)
    points = []
    for i in keep:
        x = center + half * u[i]
        h = poly.hessian(x)
        atol = hessian_uncertainty(q, u[i])
        kind = classify_hessian(q.hessian(u[i]), atol=atol, rtol=degenerate_rtol)
        points.append(
            CriticalPoint(
                point=x,
                value=float(poly(x)),
                kind=kind,
                gradient=poly.gradient(x),
                hessian=h,
                minors=leading_principal_minors(h),
                eigenvalues=np.linalg.eigvalsh(h),
                certified=bool(certified[i]),
                variables=poly.variables,
            )
        )
    points.sort(key=lambda p: (p.value, tuple(p.point)))
    return CriticalPointSearch(
        points=tuple(points),
        complete=bool(complete),
        method=method,
        n_boxes=int(n_boxes),
        n_unresolved=int(n_unresolved),
        unresolved_regions=regions,
        lower=lo,
        upper=hi,
    )


def list_critical_points(
    poly: NestedPolynomial, lower: ArrayLike, upper: ArrayLike, **options: Any
) -> list[CriticalPoint]:
    """:func:`search_critical_points`'s points; ``RuntimeWarning`` if not proved complete."""
    result = search_critical_points(poly, lower, upper, **options)
    if not result.complete:
        warnings.warn(
            f"critical-point search not proved complete ({result.n_unresolved} unresolved "
            f"boxes): degenerate or non-isolated critical points; the list may be partial",
            RuntimeWarning,
            stacklevel=2,
        )
    return list(result.points)
