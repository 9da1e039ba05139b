"""Least-squares fitting of nested polynomials (paper eq. 14-15), stable and checked.

Method: each input is mapped to ``u = (x - c) / h`` in ``[-1, 1]`` by its data range
(``c`` the midpoint, ``h`` the half-range), the nested Vandermonde matrix is built in ``u``
and solved by SVD (:func:`numpy.linalg.lstsq`), and the coefficients are converted back to
the original units by the binomial expansion of the affine change of variable, one axis at
a time (a tensor contraction) - algebraically exact, so the result is the least-squares
polynomial in the original variables.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_gym.effort import _tensor
from rehab_gym.effort.fit_report import FitReport
from rehab_gym.effort.nested_polynomial import NestedPolynomial

__all__ = [
    "FitReport",
    "check_samples",
    "cross_validated_r2",
    "fit_nested_polynomial",
    "normalize_degrees",
    "r_squared",
    "unscale",
]


def normalize_degrees(degree: int | Sequence[int], d: int) -> tuple[int, ...]:
    """``degree`` as a tuple of ``d`` non-negative ints (an int applies to every dimension)."""
    if isinstance(degree, (int, np.integer)) and not isinstance(degree, bool):
        degrees = (int(degree),) * d
    else:
        try:
            degrees = tuple(degree)  # type: ignore[arg-type]
        except TypeError:
            raise ValueError(
                f"degree must be an int or a sequence of ints, got {degree!r}"
            ) from None
        if len(degrees) != d or not all(
            isinstance(n, (int, np.integer)) and not isinstance(n, bool) for n in degrees
        ):
            raise ValueError(
                f"degree must be an int or {d} ints (one per dimension), got {degree!r}"
            )
        degrees = tuple(int(n) for n in degrees)
    if any(n < 0 for n in degrees):
        raise ValueError(f"degrees must be >= 0, got {degrees}")
    return degrees


def check_samples(X: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validate and return ``X`` as ``(N, d)`` (a 1-D ``X`` is ``N`` samples of ``d = 1``)."""
    x = np.asarray(X, dtype=float)
    t = np.asarray(y, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] == 0:
        raise ValueError(f"X must have shape (n_samples, d), got {np.shape(X)}")
    if t.ndim != 1 or t.shape[0] != x.shape[0]:
        raise ValueError(
            f"y must have shape ({x.shape[0]},) to match X {x.shape}, got {np.shape(y)}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError("X contains NaN or inf")
    if not np.all(np.isfinite(t)):
        raise ValueError("y contains NaN or inf")
    return x, t


def r_squared(y: NDArray[np.float64], residual_ss: float) -> float:
    """``1 - SS_res / SS_tot``; NaN when ``y`` is constant."""
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return float("nan") if ss_tot == 0.0 else 1.0 - residual_ss / ss_tot


def unscale(
    scaled: NDArray[np.float64], center: NDArray[np.float64], half_width: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Coefficients in ``x`` of the polynomial given in ``u = (x - center) / half_width``."""
    return _tensor.compose_affine(scaled, 1.0 / half_width, -center / half_width)


def fit_nested_polynomial(
    X: ArrayLike,
    y: ArrayLike,
    degree: int | Sequence[int],
    variables: Sequence[str] | None = None,
) -> NestedPolynomial:
    """Fit a nested polynomial to ``y ~ p(X)`` by least squares.

    Args:
        X: inputs, shape ``(N, d)`` in the order of ``variables``.
        y: targets, shape ``(N,)``.
        degree: one degree for every dimension, or one per dimension.
        variables: optional variable names.

    Returns:
        The polynomial in the original units, with :class:`FitReport` as ``fit_report``.

    Raises:
        ValueError: on a shape mismatch, NaN/inf, fewer samples than coefficients, a
            dimension with no spread or with fewer distinct values than its degree + 1, or a
            rank-deficient design (the data cannot determine the coefficients).
    """
    x, t = check_samples(X, y)
    n, d = x.shape
    degrees = normalize_degrees(degree, d)
    n_coef = int(np.prod([k + 1 for k in degrees]))
    if n < n_coef:
        raise ValueError(f"{n} samples cannot determine {n_coef} coefficients (degrees {degrees})")
    if variables is not None and (isinstance(variables, str) or len(variables) != d):
        raise ValueError(f"need {d} variable names, got {variables!r}")
    lo, hi = x.min(axis=0), x.max(axis=0)
    names = variables if variables is not None else [f"x{j + 1}" for j in range(d)]
    for j in range(d):
        if degrees[j] == 0:
            continue
        if hi[j] == lo[j]:
            raise ValueError(f"input {names[j]!r} has no spread (all values {lo[j]!r})")
        distinct = np.unique(x[:, j]).size
        if distinct <= degrees[j]:
            raise ValueError(
                f"input {names[j]!r} takes {distinct} distinct values; degree {degrees[j]} "
                f"needs at least {degrees[j] + 1}"
            )
    center = np.where(hi > lo, 0.5 * (lo + hi), lo)
    half = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
    v = _tensor.tensor_vandermonde((x - center) / half, degrees)
    sol, _, rank, sv = np.linalg.lstsq(v, t, rcond=None)
    if rank < n_coef:
        raise ValueError(
            f"rank-deficient design: rank {rank} < {n_coef} coefficients; the samples do not "
            f"determine the polynomial (e.g. they lie on a curve or surface)"
        )
    residual = t - v @ sol
    rss = float(residual @ residual)
    report = FitReport(
        n_samples=n,
        n_coefficients=n_coef,
        rank=int(rank),
        condition_number=float(sv[0] / sv[-1]),
        r2=r_squared(t, rss),
        residual_rms=float(np.sqrt(rss / n)),
        degrees=degrees,
        scale_center=tuple(float(c) for c in center),
        scale_half_width=tuple(float(h) for h in half),
        method="batch_svd",
    )
    coefficients = unscale(sol.reshape([k + 1 for k in degrees]), center, half)
    return NestedPolynomial(coefficients, variables, fit_report=report)


def _out_of_fold(
    x: NDArray[np.float64],
    t: NDArray[np.float64],
    degree: int | Sequence[int],
    folds: int,
    order: NDArray[np.intp],
    *,
    within_range: bool,
) -> NDArray[np.float64]:
    """Each sample's prediction by the fit on the other folds (contiguous chunks of
    ``order``); with ``within_range``, only the samples inside the range the other
    folds span in every input, NaN elsewhere."""
    n = x.shape[0]
    if not isinstance(folds, (int, np.integer)) or not 2 <= folds <= n:
        raise ValueError(f"folds must be an int in [2, {n}], got {folds!r}")
    predicted = np.full(n, np.nan)
    for k, test in enumerate(np.array_split(order, folds)):
        train = np.setdiff1d(order, test, assume_unique=True)
        try:
            poly = fit_nested_polynomial(x[train], t[train], degree)
        except ValueError as err:
            raise ValueError(f"fold {k + 1} of {folds}: {err}") from err
        if within_range:
            lo, hi = x[train].min(axis=0), x[train].max(axis=0)
            test = test[np.all((x[test] >= lo) & (x[test] <= hi), axis=1)]
        predicted[test] = poly(x[test])
    return predicted


def cross_validated_r2(
    X: ArrayLike,
    y: ArrayLike,
    degree: int | Sequence[int],
    folds: int = 5,
    *,
    seed: int | None = None,
) -> float:
    """Pooled out-of-fold R² (Q²) of the nested-polynomial fit, by k-fold cross-validation.

    Every sample is predicted by the fit on the other folds; the result is
    ``1 - sum((y - y_oof)^2) / sum((y - mean(y))^2)``.

    Args:
        X: inputs, shape ``(N, d)``.
        y: targets, shape ``(N,)``.
        degree: as for :func:`fit_nested_polynomial`.
        folds: number of folds, ``2 <= folds <= N``.
        seed: ``None`` for contiguous folds in sample order (honest for time series such as
            a recorded trajectory); an int for folds drawn by a seeded random permutation.

    Raises:
        ValueError: for bad ``folds``, constant ``y``, or a training fold that cannot be fitted
            (the message names the fold).
    """
    x, t = check_samples(X, y)
    n = x.shape[0]
    order = np.arange(n) if seed is None else np.random.default_rng(seed).permutation(n)
    predicted = _out_of_fold(x, t, degree, folds, order, within_range=False)
    r2 = r_squared(t, float(np.sum((t - predicted) ** 2)))
    if np.isnan(r2):
        raise ValueError("y is constant; R² is undefined")
    return r2


def interpolated_cv_r2(
    X: ArrayLike, y: ArrayLike, degree: int | Sequence[int], folds: int = 5
) -> tuple[float, float]:
    """Out-of-fold R² over the held-out samples that need no extrapolation, and the
    fraction of samples so tested (an extension of ours beside :func:`cross_validated_r2`).

    Contiguous folds in sample order, as :func:`cross_validated_r2`'s with ``seed=None``;
    a held-out sample is predicted, and scored, only where it lies within the range the
    other folds' samples span in every input. A fit used inside the region its samples
    explore is so judged there: a fold at an end of the region (a spiral's lowest or
    highest turn) would otherwise test the polynomial outside the others' region, where
    it is never used, and a few such samples can dominate the error. The result is
    ``1 - sum((y - y_oof)^2) / sum((y - mean(y))^2)`` over the tested samples.

    Raises:
        ValueError: for bad ``folds``, a training fold that cannot be fitted (the message
            names the fold), no sample inside the others' range, or constant ``y`` there.
    """
    x, t = check_samples(X, y)
    predicted = _out_of_fold(x, t, degree, folds, np.arange(x.shape[0]), within_range=True)
    tested = ~np.isnan(predicted)
    if not tested.any():
        raise ValueError("no held-out sample lies within the other folds' range")
    r2 = r_squared(t[tested], float(np.sum((t[tested] - predicted[tested]) ** 2)))
    if np.isnan(r2):
        raise ValueError("y is constant over the tested samples; R² is undefined")
    return r2, float(tested.mean())
