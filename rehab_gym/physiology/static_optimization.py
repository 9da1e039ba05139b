"""Muscle activations for desired joint torques: minimum squared activation.

Solves, for the moment-arm-weighted muscle gains ``A`` (joints x muscles) and the
residual torque ``r`` the active forces must supply::

    minimise  sum_m (a_m - lower_m)^2 + mu * |A a - r|^2   subject to  lower_m <= a_m <= 1

The penalty ``mu`` makes an infeasible request (a torque the weakened muscles cannot
produce) degrade gracefully into the nearest achievable torque, as a weak patient's
arm does. The solver is a semismooth Newton method in the dual (3 x 3 solves,
as ``A`` has three rows); requests far beyond the muscles' strength, where Newton stalls,
fall back to scipy's bounded least squares. Tests compare both with scipy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

Array = NDArray[np.float64]

#: weight of the torque residual against the activation cost, per (N m)^2
DEFAULT_MU = 1e4


def _dual(a_mat: Array, r: Array, mu: float, lam: Array, upper: Array) -> float:
    z = a_mat.T @ lam
    phi = np.where(z <= 0.0, 0.0, np.where(z >= upper, upper * z - 0.5 * upper**2, 0.5 * z * z))
    return float(lam @ r - lam @ lam / (2.0 * mu) - phi.sum())


def min_activation(
    a_mat: Array,
    r: Array,
    mu: float = DEFAULT_MU,
    lower: Array | float = 0.0,
    tol: float = 1e-10,
    max_iter: int = 60,
    warm_start: Array | None = None,
) -> Array:
    """Activations in ``[lower, 1]`` minimising ``|a - lower|^2 + mu |A a - r|^2``.

    ``lower`` is a floor (e.g. co-contraction) below which no muscle relaxes; the cost
    counts activation above it, and the floor's own torque is accounted for, so a
    co-contraction adds stiffness without disturbing the net torque. ``warm_start``
    (length = joints) holds the multipliers of a previous, similar problem and is
    updated in place with this problem's, which makes a 200 Hz sequence cheap.

    Solved in the dual: with multipliers ``lam`` (one per joint) the optimal activations
    are ``a = clip(A^T lam, 0, 1)`` and ``lam`` solves the piecewise-linear equation
    ``A clip(A^T lam, 0, 1) + lam / mu = r``, which a damped semismooth Newton method
    on the concave dual finds in a few 3 x 3 solves.
    """
    n_j, n_m = a_mat.shape
    lo = np.broadcast_to(np.asarray(lower, dtype=float), (n_m,))
    upper = 1.0 - lo
    r = r - a_mat @ lo
    lam = np.zeros(n_j) if warm_start is None else warm_start.copy()
    eye = np.eye(n_j) / mu
    scale = tol * (1.0 + float(np.abs(r).max(initial=0.0)))
    d_old = _dual(a_mat, r, mu, lam, upper)
    for _ in range(max_iter):
        z = a_mat.T @ lam
        grad = r - lam / mu - a_mat @ np.clip(z, 0.0, upper)
        if np.abs(grad).max() <= scale:
            if warm_start is not None:
                warm_start[:] = lam
            return lo + np.clip(z, 0.0, upper)
        free = (z > 0.0) & (z < upper)
        af = a_mat[:, free]
        step = np.linalg.solve(af @ af.T + eye, grad)
        t, slope = 1.0, float(grad @ step)
        while True:
            d_new = _dual(a_mat, r, mu, lam + t * step, upper)
            if d_new >= d_old + 1e-4 * t * slope or t < 1e-8:
                break
            t *= 0.5
        if t < 1e-8:
            break
        if warm_start is not None and not np.all(np.isfinite(lam + t * step)):
            break
        lam = lam + t * step
        d_old = d_new
    return lo + _bounded_least_squares(a_mat, r, mu, upper)


def _bounded_least_squares(a_mat: Array, r: Array, mu: float, upper: Array) -> Array:
    """Fallback for requests far beyond the muscles' strength: scipy's BVLS."""
    n = a_mat.shape[1]
    sq = np.sqrt(mu)
    design = np.vstack([sq * a_mat, np.eye(n)])
    target = np.concatenate([sq * r, np.zeros(n)])
    return lsq_linear(design, target, bounds=(np.zeros(n), upper), method="bvls", tol=1e-12).x
