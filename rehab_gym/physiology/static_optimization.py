"""Muscle activations for desired joint torques: minimum squared activation.

Solves, for the moment-arm-weighted muscle gains ``A`` (joints x muscles) and the
residual torque ``r`` the active forces must supply::

    minimise  sum_m (a_m - lower_m)^2 + mu * |A a - r|^2   subject to  lower_m <= a_m <= 1

The penalty ``mu`` makes an infeasible request (a torque the weakened muscles cannot
produce) degrade gracefully into the nearest achievable torque, as a weak patient's
arm does. The solver is a semismooth Newton method in the dual (3 x 3 solves,
as ``A`` has three rows); requests far beyond the muscles' strength, where Newton stalls,
fall back to scipy's bounded least squares. Tests compare both with scipy.

:func:`min_activation_batch` solves many such problems at once (the patient
controller plans several 200 Hz ticks together), :func:`min_activation` one. The
session's compiled loop uses :mod:`rehab_gym.compiled.static_optimization`, the same
method one problem at a time, which the tests compare with these.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

Array = NDArray[np.float64]

#: weight of the torque residual against the activation cost, per (N m)^2
DEFAULT_MU = 1e4


def _dual_batch(lam: Array, r: Array, inv2mu: float, z: Array, zc: Array) -> Array:
    """The dual of every problem at multipliers ``lam`` (``z = A^T lam``, ``zc`` = clipped)."""
    # phi = 0, z^2 / 2 or upper z - upper^2 / 2 by the piece = zc (z - zc / 2)
    return (lam * (r - lam * inv2mu)).sum(1) - (zc * (z - 0.5 * zc)).sum(1)


def min_activation_batch(
    a_mat: Array,
    r: Array,
    mu: float = DEFAULT_MU,
    lower: Array | float = 0.0,
    tol: float = 1e-10,
    max_iter: int = 60,
    warm_start: Array | None = None,
) -> Array:
    """:func:`min_activation` for ``k`` problems at once: ``a_mat`` (k, joints, muscles).

    ``r`` is (k, joints); ``lower`` is shared by all problems; ``warm_start`` (joints,)
    starts every problem from the same multipliers and is updated in place with the last
    problem's, so a sequence of blocks keeps warm-starting. Returns (k, muscles).

    Solved in the dual: with multipliers ``lam`` (one per joint) the optimal activations
    are ``a = clip(A^T lam, 0, 1 - lower)`` above the floor and ``lam`` solves the
    piecewise-linear equation ``A clip(A^T lam, 0, 1 - lower) + lam / mu = r``, which a
    damped semismooth Newton method on the concave dual finds in a few 3 x 3 solves. The
    iteration runs on all problems together (a converged problem no longer moves); any
    that do not converge fall back to scipy's BVLS.
    """
    k, n_j, n_m = a_mat.shape
    lo = np.broadcast_to(np.asarray(lower, dtype=float), (n_m,))
    upper = 1.0 - lo
    r = r - a_mat @ lo
    a_t = a_mat.transpose(0, 2, 1)
    lam = np.zeros((k, n_j)) if warm_start is None else np.repeat(warm_start[None], k, 0)
    eye = np.eye(n_j) / mu
    inv2mu = 0.5 / mu
    scale = tol * (1.0 + np.abs(r).max(axis=1))
    z = (a_t @ lam[:, :, None])[:, :, 0]
    zc = np.minimum(np.maximum(z, 0.0), upper)
    d_old = _dual_batch(lam, r, inv2mu, z, zc)
    active = np.ones(k, dtype=bool)  # neither converged nor stalled
    converged = np.zeros(k, dtype=bool)
    for _ in range(max_iter):
        grad = r - lam / mu - (a_mat @ zc[:, :, None])[:, :, 0]
        conv = np.abs(grad).max(axis=1) <= scale
        converged |= conv & active
        active &= ~conv
        if not active.any():
            break
        free = (z > 0.0) & (z < upper)
        hess = (a_mat * free[:, None, :]) @ a_t + eye
        step = np.linalg.solve(hess, grad[:, :, None])[:, :, 0]
        step[~active] = 0.0
        armijo = 1e-4 * (grad * step).sum(1)
        t = np.ones(k)
        while True:  # backtracking, only on the problems whose step is too long
            lam_new = lam + t[:, None] * step
            z_new = (a_t @ lam_new[:, :, None])[:, :, 0]
            zc_new = np.minimum(np.maximum(z_new, 0.0), upper)
            d_new = _dual_batch(lam_new, r, inv2mu, z_new, zc_new)
            short = active & (d_new < d_old + t * armijo) & (t >= 1e-8)
            if not short.any():
                break
            t[short] *= 0.5
        stalled = active & (t < 1e-8)
        if stalled.any():  # keep the stalled problems where they were; BVLS finishes them
            active &= ~stalled
            keep = ~stalled[:, None]
            lam_new, z_new = np.where(keep, lam_new, lam), np.where(keep, z_new, z)
            zc_new, d_new = (
                np.minimum(np.maximum(z_new, 0.0), upper),
                np.where(keep[:, 0], d_new, d_old),
            )
        lam, z, zc, d_old = lam_new, z_new, zc_new, d_new
    out = lo + zc
    for i in np.flatnonzero(~converged):
        out[i] = lo + _bounded_least_squares(a_mat[i], r[i], mu, upper)
    if warm_start is not None and converged[-1]:
        warm_start[:] = lam[-1]
    return out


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

    One problem: ``a_mat`` (joints, muscles), ``r`` (joints,); solved as a batch of one
    by :func:`min_activation_batch`. ``lower`` is a floor (e.g. co-contraction) below
    which no muscle relaxes; the cost counts activation above it, and the floor's own
    torque is accounted for, so a co-contraction adds stiffness without disturbing the
    net torque. ``warm_start`` (length = joints) holds the multipliers of a previous,
    similar problem and is updated in place with this problem's, which makes a 200 Hz
    sequence cheap.
    """
    return min_activation_batch(
        a_mat[None], np.asarray(r, dtype=float)[None], mu, lower, tol, max_iter, warm_start
    )[0]


def _bounded_least_squares(a_mat: Array, r: Array, mu: float, upper: Array) -> Array:
    """Fallback for requests far beyond the muscles' strength: scipy's BVLS."""
    n = a_mat.shape[1]
    sq = np.sqrt(mu)
    design = np.vstack([sq * a_mat, np.eye(n)])
    target = np.concatenate([sq * r, np.zeros(n)])
    return lsq_linear(design, target, bounds=(np.zeros(n), upper), method="bvls", tol=1e-12).x
