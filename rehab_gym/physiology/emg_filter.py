"""The paper's EMG kernel filter (eq. 1-4) and effort norm (eq. 33).

Each EMG channel ``F`` is rectified and smoothed by the alpha-function kernel

    alpha(I) = (I / Ts) * exp(1 - I / Ts)   for I >= 0,   0 for I < 0,

which peaks at ``I = Ts`` with ``alpha(Ts) = 1``. The filtered channel is the causal
superposition ``S(k) = sum_{i <= k} |F(i)| * alpha(k - i)``, i.e. the convolution of
``|F|`` with ``alpha``. Because ``alpha(0) = 0``, ``S(k)`` depends on samples before
``k`` only. ``Ts`` is in samples and should be much shorter than the recording
(the paper's "Ts << N").

Two equivalent forms are provided:

* :func:`kernel_filter_direct` -- the convolution itself (reference form);
* :func:`kernel_filter_streaming` and :class:`StreamingKernelFilter` -- the recursion.
  With ``p = exp(-1/Ts)``, ``alpha(n) = (e/Ts) n p^n`` has the z-transform
  ``(e/Ts) p z^-1 / (1 - p z^-1)^2``: a critically damped second-order filter,

      y[k] = 2p y[k-1] - p^2 y[k-2] + (e/Ts) p |x[k-1]|,

  costing O(1) per sample.

DC gain: a constant input ``|x| = c`` settles at ``c * G`` with
``G = sum_n alpha(n) = (e/Ts) p / (1 - p)^2`` (:func:`kernel_dc_gain`), about
``e * Ts`` for ``Ts >> 1`` (27.16 for the default ``Ts = 10``). With ``normalize=True``
the kernel is divided by ``G`` so that ``S`` is in the units of the rectified input.

``Ts`` is not given in the paper. :data:`DEFAULT_TS_SAMPLES` = 10 samples (50 ms at the
armband's 200 Hz) is our choice.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter, oaconvolve
from scipy.special import lambertw

DEFAULT_TS_SAMPLES: float = 10.0
"""Default kernel time constant Ts in samples (our choice: 50 ms at 200 Hz)."""

KERNEL_TAIL_REL: float = 1e-16
"""The direct form truncates the kernel where ``alpha`` falls below this (its peak is 1)."""

# alpha(u * Ts) = u * exp(1 - u) = KERNEL_TAIL_REL on the decaying side (u > 1): u ~= 41.57.
_TAIL_U: float = float(-lambertw(-KERNEL_TAIL_REL / math.e, k=-1).real)


def _check_ts(ts: float) -> float:
    if isinstance(ts, bool) or not isinstance(ts, Real) or not math.isfinite(ts) or ts <= 0:
        raise ValueError(f"Ts must be a positive finite number of samples, got {ts!r}")
    return float(ts)


def _as_signal(emg: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(emg)
    if x.dtype.kind not in "iuf":
        raise ValueError(f"EMG must be a real numeric array, got dtype {x.dtype}")
    if x.ndim not in (1, 2):
        raise ValueError(
            f"EMG must have shape (n_samples,) or (n_samples, n_channels), got {x.shape}"
        )
    x = x.astype(np.float64, copy=False)
    if not np.all(np.isfinite(x)):
        raise ValueError("EMG contains NaN or inf")
    return x


def alpha_kernel(n: int, ts: float = DEFAULT_TS_SAMPLES) -> NDArray[np.float64]:
    """The kernel of eq. (1) at lags ``0 .. n-1`` samples.

    Args:
        n: Number of lags (>= 0).
        ts: Time constant Ts in samples (> 0, may be non-integer).

    Returns:
        ``alpha(I) = (I/Ts) exp(1 - I/Ts)`` for ``I = 0 .. n-1``, shape ``(n,)``.
    """
    ts = _check_ts(ts)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
        raise ValueError(f"kernel length must be a non-negative integer, got {n!r}")
    u = np.arange(n, dtype=np.float64) / ts
    return u * np.exp(1.0 - u)


def kernel_length(ts: float = DEFAULT_TS_SAMPLES) -> int:
    """Lags the direct form keeps: up to where ``alpha`` < :data:`KERNEL_TAIL_REL`."""
    return max(2, math.ceil(_TAIL_U * _check_ts(ts)) + 1)


def kernel_dc_gain(ts: float = DEFAULT_TS_SAMPLES) -> float:
    """``sum_n alpha(n) = (e/Ts) p / (1 - p)^2`` with ``p = exp(-1/Ts)`` (about ``e * Ts``)."""
    ts = _check_ts(ts)
    p = math.exp(-1.0 / ts)
    return math.e / ts * p / (-math.expm1(-1.0 / ts)) ** 2


def kernel_filter_direct(
    emg: ArrayLike, ts: float = DEFAULT_TS_SAMPLES, *, normalize: bool = False
) -> NDArray[np.float64]:
    """Eq. (2-4) as a causal convolution of ``|emg|`` with ``alpha`` (reference form).

    The kernel is truncated at :func:`kernel_length` lags (or the signal length if
    shorter), where it has fallen below :data:`KERNEL_TAIL_REL` of its peak; the
    convolution uses overlap-add FFTs, so its round-off (~1e-15) is relative to the
    output's peak, not to each sample; the output is clipped at 0 (every term is >= 0).

    Args:
        emg: Raw EMG, shape ``(n_samples,)`` or ``(n_samples, n_channels)``.
        ts: Time constant Ts in samples.
        normalize: Divide the kernel by :func:`kernel_dc_gain` (unit DC gain).

    Returns:
        ``S`` with the shape of ``emg``, float64.
    """
    x = _as_signal(emg)
    ts = _check_ts(ts)
    n = x.shape[0]
    if n == 0:
        return np.zeros(x.shape)
    k = alpha_kernel(min(n, kernel_length(ts)), ts)
    if normalize:
        k = k / kernel_dc_gain(ts)
    if x.ndim == 2:
        k = k[:, None]
    return np.maximum(oaconvolve(np.abs(x), k, mode="full", axes=0)[:n], 0.0)


def _coefficients(ts: float, normalize: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    ts = _check_ts(ts)
    p = math.exp(-1.0 / ts)
    gain = math.e / ts * p
    if normalize:
        gain /= kernel_dc_gain(ts)
    return np.array([0.0, gain, 0.0]), np.array([1.0, -2.0 * p, p * p])


def initial_state(n_channels: int | None = None) -> NDArray[np.float64]:
    """Zero filter state: shape ``(2,)`` for 1-D signals, ``(2, n_channels)`` otherwise."""
    return np.zeros(2 if n_channels is None else (2, n_channels))


@overload
def kernel_filter_streaming(
    emg: ArrayLike, ts: float = ..., *, zi: None = None, normalize: bool = ...
) -> NDArray[np.float64]: ...
@overload
def kernel_filter_streaming(
    emg: ArrayLike, ts: float = ..., *, zi: ArrayLike, normalize: bool = ...
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def kernel_filter_streaming(
    emg: ArrayLike,
    ts: float = DEFAULT_TS_SAMPLES,
    *,
    zi: ArrayLike | None = None,
    normalize: bool = False,
) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Eq. (2-4) by the exact second-order recursion (``scipy.signal.lfilter``).

    Args:
        emg: Raw EMG, shape ``(n_samples,)`` or ``(n_samples, n_channels)``.
        ts: Time constant Ts in samples.
        zi: Filter state from the previous chunk (``(2,)`` or ``(2, n_channels)``;
            :func:`initial_state` gives the zero state). When given, the final state is
            returned too, so consecutive chunks reproduce a single pass exactly.
        normalize: Divide the kernel by :func:`kernel_dc_gain` (unit DC gain).

    Returns:
        ``S`` (shape of ``emg``), or ``(S, zf)`` when ``zi`` is given.
    """
    x = _as_signal(emg)
    b, a = _coefficients(ts, normalize)
    if zi is None:
        return lfilter(b, a, np.abs(x), axis=0)
    z = np.asarray(zi, dtype=np.float64)
    if z.shape != (2, *x.shape[1:]):
        raise ValueError(f"zi must have shape {(2, *x.shape[1:])}, got {z.shape}")
    if x.shape[0] == 0:  # lfilter returns an uninitialised zf for empty input
        return np.zeros(x.shape), z.copy()
    y, zf = lfilter(b, a, np.abs(x), axis=0, zi=z)
    return y, zf


class StreamingKernelFilter:
    """Stateful multi-channel kernel filter, one sample at a time in O(1).

    Its :attr:`state` is the transposed-direct-form state used by
    :func:`kernel_filter_streaming`, shape ``(2, n_channels)``, so the two interoperate.

    Args:
        n_channels: Number of EMG channels.
        ts: Time constant Ts in samples.
        normalize: Divide the kernel by :func:`kernel_dc_gain` (unit DC gain).
    """

    def __init__(
        self, n_channels: int, ts: float = DEFAULT_TS_SAMPLES, *, normalize: bool = False
    ) -> None:
        if isinstance(n_channels, bool) or not isinstance(n_channels, int) or n_channels < 1:
            raise ValueError(f"n_channels must be a positive integer, got {n_channels!r}")
        self.n_channels = n_channels
        self.ts = _check_ts(ts)
        self.normalize = normalize
        self._b, self._a = _coefficients(self.ts, normalize)
        self._z = initial_state(n_channels)

    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the filter state, shape ``(2, n_channels)``."""
        return self._z.copy()

    @state.setter
    def state(self, value: ArrayLike) -> None:
        z = np.asarray(value, dtype=np.float64)
        if z.shape != self._z.shape or not np.all(np.isfinite(z)):
            raise ValueError(f"state must be a finite array of shape {self._z.shape}")
        self._z = z.copy()

    def reset(self) -> None:
        """Return to the zero state (no past input)."""
        self._z[:] = 0.0

    def compiled_args(self) -> tuple[tuple[float, float, float], NDArray[np.float64]]:
        """``((b1, a1, a2), state)`` for compiled code that runs this filter's recursion
        (:func:`rehab_gym.compiled.interval.finish_interval`): the nonzero coefficients
        and the state array itself, which that code advances in place."""
        return (float(self._b[1]), float(self._a[1]), float(self._a[2])), self._z

    def step(self, sample: ArrayLike) -> NDArray[np.float64]:
        """Feed one sample (shape ``(n_channels,)``) and return ``S`` at that sample."""
        x = np.asarray(sample, dtype=np.float64)
        if x.shape != (self.n_channels,) or not np.all(np.isfinite(x)):
            raise ValueError(f"sample must be a finite array of shape ({self.n_channels},)")
        y = self._z[0].copy()  # b0 = 0: the output depends on past samples only
        self._z[0] = self._b[1] * np.abs(x) - self._a[1] * y + self._z[1]
        self._z[1] = -self._a[2] * y
        return y

    def process(self, block: ArrayLike) -> NDArray[np.float64]:
        """Feed a block (shape ``(n_samples, n_channels)``) and return ``S`` for it."""
        x = _as_signal(block)
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise ValueError(f"block must have shape (n_samples, {self.n_channels}), got {x.shape}")
        if x.shape[0] == 0:  # lfilter returns an uninitialised zf for empty input
            return np.zeros(x.shape)
        y, self._z = lfilter(self._b, self._a, np.abs(x), axis=0, zi=self._z)
        return y


def emg_norm(s: ArrayLike) -> NDArray[np.float64]:
    """Eq. (33): ``N_EMG = sqrt(sum_i S_i^2)`` over the channel (last) axis.

    Args:
        s: Filtered EMG, shape ``(..., n_channels)``.

    Returns:
        N_EMG with the channel axis removed (shape ``(n_samples,)`` for 2-D input).
    """
    a = np.asarray(s, dtype=np.float64)
    if a.ndim == 0:
        raise ValueError("emg_norm needs at least one (channel) axis")
    return np.sqrt(np.sum(a * a, axis=-1))
