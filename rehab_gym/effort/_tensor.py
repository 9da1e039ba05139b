"""Array kernels for tensor-product ("nested") polynomials.

A d-dimensional nested polynomial is stored as an array ``C`` of shape
``(n_1 + 1, ..., n_d + 1)``; ``C[i_1, ..., i_d]`` multiplies ``x_1^i_1 ... x_d^i_d``.
Every function here works on such arrays; none knows about variable names or units.
"""

from __future__ import annotations

from math import comb

import numpy as np
from numpy.typing import NDArray

_LETTERS = "abcdefghijklmnopqrstuvwx"


def horner(coefficients: NDArray[np.float64], points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Evaluate by nested Horner (paper eq. 16-18): the last axis first, then the next.

    Args:
        coefficients: array of shape ``(n_1 + 1, ..., n_d + 1)``.
        points: array of shape ``(N, d)``.

    Returns:
        Values, shape ``(N,)``.
    """
    n = points.shape[0]
    acc: NDArray[np.float64] = np.broadcast_to(coefficients, (n, *coefficients.shape))
    for axis in reversed(range(coefficients.ndim)):
        xa = points[:, axis].reshape((n,) + (1,) * axis)
        result = acc[..., -1]
        for k in range(acc.shape[-1] - 2, -1, -1):
            result = result * xa + acc[..., k]
        acc = result
    return np.array(acc, dtype=float).reshape(n)


def differentiate(coefficients: NDArray[np.float64], axis: int) -> NDArray[np.float64]:
    """Coefficients of the partial derivative along ``axis`` (paper eq. 39).

    The derivative's degree along ``axis`` drops by one; a degree-0 axis gives an array of
    zeros of the same shape (so the result is always a valid coefficient array).
    """
    n = coefficients.shape[axis]
    if n == 1:
        return np.zeros_like(coefficients)
    shape = [1] * coefficients.ndim
    shape[axis] = n - 1
    k = np.arange(1, n, dtype=float).reshape(shape)
    return np.take(coefficients, np.arange(1, n), axis=axis) * k


def affine_matrices(
    degree: int, scale: NDArray[np.float64], offset: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Matrices ``M[..., k, i] = comb(k, i) offset^(k - i) scale^i`` (zero for ``i > k``).

    They map the monomial coefficients of ``p(x)`` along one axis to those of
    ``p(offset + scale * u)`` in ``u`` (binomial expansion). ``scale`` and ``offset``
    broadcast together; the result has their shape plus ``(degree + 1, degree + 1)``.
    """
    k = np.arange(degree + 1)
    binom = np.array([[comb(int(a), int(b)) for b in k] for a in k], dtype=float)
    power = k[:, None] - k[None, :]
    lower = power >= 0
    s = np.asarray(scale, dtype=float)[..., None, None]
    o = np.asarray(offset, dtype=float)[..., None, None]
    m = binom * np.power(o, np.where(lower, power, 0)) * np.power(s, k[None, :].astype(float))
    return np.where(lower, m, 0.0)


def contract_axes(
    coefficients: NDArray[np.float64], matrices: list[NDArray[np.float64]]
) -> NDArray[np.float64]:
    """Contract axis ``j`` of ``coefficients`` with ``matrices[j][..., k, i]`` over ``k``.

    Each matrix may carry leading batch dimensions (all the same); the result then has
    shape ``(*batch, m_1, ..., m_d)``.
    """
    d = coefficients.ndim
    if d > len(_LETTERS) - 1:
        raise ValueError(f"at most {len(_LETTERS) - 1} dimensions are supported")
    axes = _LETTERS[:d]
    batched = matrices[0].ndim > 2
    result = coefficients
    for j, mat in enumerate(matrices):
        src = ("Z" if batched and j > 0 else "") + axes
        new = axes[:j] + "y" + axes[j + 1 :]
        mat_sub = ("Z" if batched else "") + axes[j] + "y"
        dst = ("Z" if batched else "") + new
        result = np.einsum(f"{src},{mat_sub}->{dst}", result, mat, optimize=False)
    return result


def compose_affine(
    coefficients: NDArray[np.float64], scale: NDArray[np.float64], offset: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Coefficients of ``u -> p(offset + scale * u)``, per axis, exactly (binomial expansion).

    ``scale`` and ``offset`` have shape ``(d,)`` or ``(B, d)`` (a batch of maps).
    """
    scale = np.asarray(scale, dtype=float)
    offset = np.asarray(offset, dtype=float)
    mats = [
        affine_matrices(n - 1, scale[..., j], offset[..., j])
        for j, n in enumerate(coefficients.shape)
    ]
    return contract_axes(coefficients, mats)


def bernstein_matrix(degree: int) -> NDArray[np.float64]:
    """``B[i, m] = comb(m, i) / comb(n, i)``: monomial to Bernstein coefficients on [0, 1]."""
    n = degree
    b = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for m in range(i, n + 1):
            b[i, m] = comb(m, i) / comb(n, i)
    return b


def bernstein_bounds(
    coefficients: NDArray[np.float64], lower: NDArray[np.float64], upper: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Enclosure ``[lo, hi]`` of the polynomial's range over each box ``lower <= x <= upper``.

    The Bernstein coefficients of a polynomial on a box bound its values there (convex-hull
    property). ``lower`` and ``upper`` have shape ``(B, d)``; the results have shape ``(B,)``.
    Computed in floating point (no directed rounding).
    """
    width = upper - lower
    mats = []
    for j, n in enumerate(coefficients.shape):
        mats.append(affine_matrices(n - 1, width[:, j], lower[:, j]) @ bernstein_matrix(n - 1))
    b = contract_axes(coefficients, mats).reshape(lower.shape[0], -1)
    return b.min(axis=1), b.max(axis=1)


def tensor_vandermonde(u: NDArray[np.float64], degrees: tuple[int, ...]) -> NDArray[np.float64]:
    """The nested (row-wise Kronecker) Vandermonde matrix of paper eq. (14-15).

    Row ``r`` holds every monomial ``u_r1^i_1 ... u_rd^i_d`` in C order of the coefficient
    array, so ``V @ C.ravel()`` evaluates the polynomial at each row of ``u`` (shape ``(N, d)``).
    """
    n = u.shape[0]
    v = np.ones((n, 1))
    for j, deg in enumerate(degrees):
        vj = np.power(u[:, j, None], np.arange(deg + 1, dtype=float))
        v = (v[:, :, None] * vj[:, None, :]).reshape(n, -1)
    return v
