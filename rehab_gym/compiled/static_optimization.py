"""Minimum squared activation, compiled: one problem at a time, no allocation.

The same problem and method as :mod:`rehab_gym.physiology.static_optimization` (the
reference, which the tests compare this with): a damped semismooth Newton method in
the dual, with the reference's tolerance, iteration limit and line search. Requests it
cannot finish (far beyond the muscles' strength) go to an exact primal active-set
method for the bounded least-squares problem, where the reference calls scipy's BVLS;
the problem is strictly convex, so both find its one minimum.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: a step this short means the Newton iteration stalled (as in the reference)
_MIN_STEP = 1e-8


@njit(cache=True)
def _solve_spd(h, b, n, out):  # type: ignore[no-untyped-def]
    """Solve ``h[:n, :n] x = b[:n]`` (symmetric positive definite) by Cholesky, in place."""
    for j in range(n):
        s = h[j, j]
        for k in range(j):
            s -= h[j, k] * h[j, k]
        d = np.sqrt(s)
        h[j, j] = d
        for i in range(j + 1, n):
            s = h[i, j]
            for k in range(j):
                s -= h[i, k] * h[j, k]
            h[i, j] = s / d
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= h[i, k] * out[k]
        out[i] = s / h[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= h[k, i] * out[k]
        out[i] = s / h[i, i]


@njit(cache=True)
def _dual(lam, r, inv2mu, z, zc):  # type: ignore[no-untyped-def]
    total = 0.0
    for i in range(lam.shape[0]):
        total += lam[i] * (r[i] - lam[i] * inv2mu)
    for m in range(z.shape[0]):
        total -= zc[m] * (z[m] - 0.5 * zc[m])
    return total


@njit(cache=True)
def _project(a_mat, lam, upper, z, zc):  # type: ignore[no-untyped-def]
    """``z = A^T lam`` and ``zc = clip(z, 0, upper)``."""
    n_j, n_m = a_mat.shape
    for m in range(n_m):
        s = 0.0
        for i in range(n_j):
            s += a_mat[i, m] * lam[i]
        z[m] = s
        zc[m] = min(max(s, 0.0), upper[m])


@njit(cache=True)
def min_activation(a_mat, r, lower, mu, tol, max_iter, warm, out):  # type: ignore[no-untyped-def]
    """Activations ``out`` in ``[lower, 1]`` minimising ``|a - lower|^2 + mu |A a - r|^2``.

    ``a_mat`` (joints, muscles), ``r`` (joints,), ``lower`` (muscles,). The dual Newton
    iteration starts from the multipliers ``warm`` (joints,), which are overwritten with
    the solution's when it converges. Returns True if Newton converged, False if the
    active-set fallback solved it (or the request was not finite: then ``out`` is not
    either, and ``warm`` is left as it was).
    """
    n_j, n_m = a_mat.shape
    upper = 1.0 - lower
    rr = np.empty(n_j)
    for i in range(n_j):
        s = r[i]
        for m in range(n_m):
            s -= a_mat[i, m] * lower[m]
        rr[i] = s
    scale = 0.0
    for i in range(n_j):
        scale = max(scale, abs(rr[i]))  # a NaN request leaves no problem converged (above)
    scale = tol * (1.0 + scale)
    inv2mu = 0.5 / mu
    lam = warm.copy()
    lam_new = np.empty(n_j)
    z, zc = np.empty(n_m), np.empty(n_m)
    z_new, zc_new = np.empty(n_m), np.empty(n_m)
    grad, step = np.empty(n_j), np.empty(n_j)
    hess = np.empty((n_j, n_j))
    _project(a_mat, lam, upper, z, zc)
    d_old = _dual(lam, rr, inv2mu, z, zc)
    converged = False
    for _ in range(max_iter):
        small = True  # written so that a NaN never counts as converged
        for i in range(n_j):
            s = rr[i] - lam[i] / mu
            for m in range(n_m):
                s -= a_mat[i, m] * zc[m]
            grad[i] = s
            if not abs(s) <= scale:
                small = False
        if small:
            converged = True
            break
        for i in range(n_j):
            for k in range(n_j):
                s = 1.0 / mu if i == k else 0.0
                for m in range(n_m):
                    if 0.0 < z[m] < upper[m]:
                        s += a_mat[i, m] * a_mat[k, m]
                hess[i, k] = s
        _solve_spd(hess, grad, n_j, step)
        armijo = 0.0
        for i in range(n_j):
            armijo += grad[i] * step[i]
        armijo *= 1e-4
        t = 1.0
        while True:  # backtracking line search on the concave dual
            for i in range(n_j):
                lam_new[i] = lam[i] + t * step[i]
            _project(a_mat, lam_new, upper, z_new, zc_new)
            d_new = _dual(lam_new, rr, inv2mu, z_new, zc_new)
            if d_new < d_old + t * armijo and t >= _MIN_STEP:
                t *= 0.5
            else:
                break
        if t < _MIN_STEP:
            break  # stalled: the fallback finishes it
        lam[:] = lam_new
        z[:] = z_new
        zc[:] = zc_new
        d_old = d_new
    if converged:
        warm[:] = lam
        for m in range(n_m):
            out[m] = lower[m] + zc[m]
        return True
    _bounded_least_squares(a_mat, rr, mu, upper, out)
    for m in range(n_m):
        out[m] += lower[m]
    return False


@njit(cache=True)
def _bounded_least_squares(a_mat, r, mu, upper, out):  # type: ignore[no-untyped-def]
    """``argmin |a|^2 + mu |A a - r|^2`` over ``0 <= a <= upper``: primal active set.

    The quadratic ``a^T Q a / 2 - c^T a`` with ``Q = I + mu A^T A`` (positive definite)
    and ``c = mu A^T r``; starts with every variable at its lower bound and adds or
    releases one bound per iteration (Nocedal & Wright, Numerical Optimization, 16.5).
    """
    n_j, n_m = a_mat.shape
    q = np.empty((n_m, n_m))
    c = np.empty(n_m)
    for i in range(n_m):
        s = 0.0
        for j in range(n_j):
            s += a_mat[j, i] * r[j]
        c[i] = mu * s
        for k in range(n_m):
            s = 0.0
            for j in range(n_j):
                s += a_mat[j, i] * a_mat[j, k]
            q[i, k] = mu * s + (1.0 if i == k else 0.0)
    tol = 0.0
    for i in range(n_m):
        tol = max(tol, abs(c[i]))
    tol = 1e-12 * (1.0 + tol)
    x = np.zeros(n_m)
    state = np.full(n_m, -1)  # -1 at the lower bound, +1 at the upper bound, 0 free
    free = np.empty(n_m, np.int64)
    sub = np.empty((n_m, n_m))
    rhs, y = np.empty(n_m), np.empty(n_m)
    for _ in range(10 * n_m + 10):
        n_free = 0
        for i in range(n_m):
            if state[i] == 0:
                free[n_free] = i
                n_free += 1
        for a in range(n_free):  # the minimum over the free variables, bounds held
            i = free[a]
            s = c[i]
            for k in range(n_m):
                if state[k] != 0:
                    s -= q[i, k] * x[k]
            rhs[a] = s
            for b in range(n_free):
                sub[a, b] = q[i, free[b]]
        _solve_spd(sub, rhs, n_free, y)
        alpha, blocking, side = 1.0, -1, 0
        for a in range(n_free):
            i = free[a]
            move = y[a] - x[i]
            if move < 0.0 and y[a] < 0.0:
                step = -x[i] / move
                if step < alpha:
                    alpha, blocking, side = step, i, -1
            elif move > 0.0 and y[a] > upper[i]:
                step = (upper[i] - x[i]) / move
                if step < alpha:
                    alpha, blocking, side = step, i, 1
        for a in range(n_free):
            i = free[a]
            x[i] += alpha * (y[a] - x[i])
        if blocking >= 0:  # a bound became active
            x[blocking] = 0.0 if side < 0 else upper[blocking]
            state[blocking] = side
            continue
        # at the minimum with these bounds: release the bound whose multiplier is most negative
        worst, release = -tol, -1
        for i in range(n_m):
            if state[i] == 0:
                continue
            g = -c[i]
            for k in range(n_m):
                g += q[i, k] * x[k]
            multiplier = g if state[i] < 0 else -g
            if multiplier < worst:
                worst, release = multiplier, i
        if release < 0:
            break
        state[release] = 0
    for i in range(n_m):
        out[i] = x[i]
