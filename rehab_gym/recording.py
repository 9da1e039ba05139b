"""One recording format for simulated and real sessions (tip positions + 8 raw EMG channels).

A recording is a NumPy ``.npz`` archive (a zip of ``.npy`` arrays, readable without
pickle) holding exactly these members (format version 1):

=================  ===========  ===============================  ====  ====================
member             shape        dtype                            unit  meaning
=================  ===========  ===============================  ====  ====================
format             ()           str                              --    ``"rehab_gym.recording"``
format_version     ()           int64                            --    ``1``
device_rate_hz     ()           float64                          Hz    nominal device rate
device_time_s      (N,)         float64                          s     device sample times
tip_position_m     (N, 3)       float64                          m     tip (x, y, z), device frame
emg_rate_hz        ()           float64                          Hz    nominal EMG rate (200)
emg_time_s         (M,)         float64                          s     EMG sample times
emg_raw            (M, 8)       any int or float (kept as is)    *     raw armband channels
emg_unit           ()           str                              --    unit of ``emg_raw``
metadata_json      ()           str                              --    JSON object, see below
=================  ===========  ===============================  ====  ====================

Positions are in the device frame (x right, y up, z toward the patient, origin at the
tip's home), in the order (x, y, z) -- not the paper's (x, z, y). Both streams' times
are on one clock (seconds, any origin), strictly increasing, at least 2 samples per
stream. The time stamps are the ones recorded, jitter and gaps included: nothing is
resampled or regularised. Each stream's median sample interval must match its rate
within :data:`RATE_REL_TOL`; dropped samples and jitter are tolerated (for armbands
that deliver samples in packets, give each sample its own time, e.g. back-dated from the
packet's time by ``1 / rate`` per sample, as LSL does). ``emg_raw`` is
stored unfiltered and un-rectified in the armband's own units (``emg_unit``, e.g.
``"counts"`` for a Myo's int8 values). Every tip position must lie within
:data:`REACH_RADIUS_M` + :data:`REACH_TOL_M` of the device shoulder
:data:`REACH_CENTER_M`, a conservative bound on the device's reach: it catches
positions stored in the wrong unit, not a frame offset that keeps them within reach
(:func:`rehab_gym.characterization.characterize` warns about those).

Gaps. A *gap* is an interval between consecutive samples of a stream where at least one
sample is missing. Every interval longer than :data:`GAP_CERTAIN` (2) nominal intervals
is one. A shorter one is a gap when its two samples lie two or more places apart on the
stream's sample grid (:func:`grid_places`: each time stamp less the grid's local phase,
in sample periods, rounded), so that time-stamp jitter well below half an interval
either way (e.g. +-2 ms at 200 Hz) is not taken for a gap while one missing sample
still is (where the grid does not fit the stamps, :data:`GRID_MISFIT`, an interval over
:data:`GAP_FACTOR` nominal intervals is a gap). Bounded jitter is meant: Gaussian
jitter with a spread of a fifth of an interval or more (1 ms at 200 Hz) puts more than
:data:`GRID_MISFIT` of the stamps on a neighbour's place, and the interval rule then
decides for the whole stream. Its length is the time missing from the stream: the
missing samples' nominal intervals on the grid (one dropped 200 Hz sample is a 5 ms
gap, however the jitter moved its neighbours), or, where the grid does not fit, the
interval less one nominal interval. A stream whose rate changes part-way by more than
about 0.1 % while it jitters breaks the grid there (its period is estimated once).
:attr:`Recording.emg_gaps` and :attr:`Recording.device_gaps` report each stream's gaps
(:class:`Gaps`: count, total, longest). Tip positions are interpolated to EMG times only
where the device stream covers them
(:meth:`Recording.emg_position_coverage`); how the EMG filter treats a gap is
:mod:`rehab_gym.characterization`'s rule.

``metadata_json`` is a JSON object. ``"source"`` (``"simulated"`` or ``"real"``) is
required; recommended keys are ``patient_id``, ``device``, ``trajectory``, ``seed`` and
``software_version``; any other JSON-serialisable keys are kept. A recording converted
from XDF (:mod:`rehab_gym.xdf`) names its source streams in ``emg_stream`` and
``position_stream`` and keeps the conversion's details under ``xdf``.

:meth:`Recording.load` validates everything above and raises :class:`RecordingError`
with a one-line message naming the file and the problem. :meth:`Recording.save` writes
atomically (see :mod:`rehab_gym.io_utils`); a save/load round trip is bit-exact.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.device.kinematics import SHOULDER_M
from rehab_gym.io_utils import atomic_open
from rehab_gym.paper import EMG_CHANNELS, EMG_SAMPLE_RATE_HZ, LINK_LENGTHS_M
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES, emg_norm, kernel_filter_streaming

FORMAT_NAME = "rehab_gym.recording"
FORMAT_VERSION = 1
REACH_CENTER_M: tuple[float, float, float] = SHOULDER_M
"""Device shoulder (x, y, z) in metres: the centre of the reach sphere."""
REACH_RADIUS_M = sum(LINK_LENGTHS_M)
"""Reach of the two 0.135 m links: no tip position can be farther from the shoulder."""
REACH_TOL_M = 0.01
"""Allowance beyond :data:`REACH_RADIUS_M` for a real device whose frame differs slightly
from the model's. The reach check still rejects unit mistakes (millimetres or
centimetres stored as metres: the positions land metres away) and a frame offset that
puts positions beyond reach; an offset that keeps them within reach (e.g. positions
measured from the device's shoulder, 0.170 m off in z, which puts them next to it) is
not rejected here: :func:`rehab_gym.characterization.characterize` warns when most
positions lie where the device's joints cannot take the tip."""
RATE_REL_TOL = 0.05
"""Allowed relative mismatch between a stated rate and the median time-stamp interval."""
GAP_FACTOR = 1.5
"""Device intervals up to this many nominal intervals are bridged when positions are
interpolated to the EMG times (:func:`position_max_interval_s`); where a stream's sample
grid does not fit its time stamps (:data:`GRID_MISFIT`), an interval longer than this is
a gap."""
GAP_CERTAIN = 2.0
"""An interval longer than this many nominal intervals is a gap whatever the grid says:
jitter below half an interval either way never makes one."""
GRID_WINDOW = 400
"""Samples either side over which :func:`grid_places` estimates the grid's local phase."""
GRID_MISFIT = 0.01
"""When more than this fraction of a stream's intervals join two samples on one grid
place (which no true grid does), the grid does not fit its time stamps (jitter near half
an interval or more) and :meth:`Gaps.find` falls back on the intervals alone: a gap is
then an interval over :data:`GAP_FACTOR` nominal intervals."""
SOURCES = ("simulated", "real")
TRAINING_COLUMNS = ("x", "z", "y", "n_emg")
"""Column order of :func:`training_matrix` (the paper's MC, eq. 37)."""

_MEMBERS = (
    "format",
    "format_version",
    "device_rate_hz",
    "device_time_s",
    "tip_position_m",
    "emg_rate_hz",
    "emg_time_s",
    "emg_raw",
    "emg_unit",
    "metadata_json",
)


class RecordingError(ValueError):
    """A recording is malformed; the message names the problem in one line."""


def plain(value: Any) -> str:
    """``value`` as a message shows it: numbers as Python writes them (``5002.505``, not
    ``np.float64(5002.505)``), strings quoted, arrays as lists."""
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    return repr(value)


def nonfinite_rows(a: NDArray[Any]) -> NDArray[np.intp]:
    """The rows of ``a`` (first axis) holding a NaN or an inf in any column."""
    a = np.asarray(a)
    if a.dtype.kind not in "fc":
        return np.zeros(0, np.intp)
    finite = np.isfinite(a).reshape(a.shape[0], -1).all(axis=1)
    return np.flatnonzero(~finite)


def _numeric(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    times: NDArray[np.float64] | None = None,
) -> NDArray[Any]:
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise RecordingError(f"{name} must be a real numeric array, got dtype {a.dtype}")
    if a.ndim != len(shape) or any(
        s is not None and s != n for s, n in zip(shape, a.shape, strict=True)
    ):
        dims = ["n" if s is None else str(s) for s in shape]
        want = f"({', '.join(dims)}{',' if len(dims) == 1 else ''})"
        raise RecordingError(f"{name} must have shape {want}, got {a.shape}")
    bad = nonfinite_rows(a)
    if bad.size:
        i = int(bad[0])
        when = f" (t = {plain(float(times[i]))} s)" if times is not None else ""
        if times is None and a.ndim == 1:
            remedy = "every sample needs a finite time"
        else:
            remedy = (
                "leave those samples and their times out (a sample left out is a gap, "
                "which characterize allows for)"
            )
        raise RecordingError(
            f"{name} contains NaN or inf in {bad.size} of {a.shape[0]} samples, the first "
            f"at sample {i}{when}: {remedy}"
        )
    return a


#: the sample rates (Hz) a recording's streams may have: from below any EMG armband's or
#: haptic device's log (the Myo's EMG is 200 Hz, the Touch's servo loop 1 kHz) to above
#: any research EMG amplifier's; outside them the time stamps are in the wrong unit
PLAUSIBLE_RATE_HZ = (10.0, 100_000.0)


def _unit_hint(rate: float) -> str:
    """What a rate outside :data:`PLAUSIBLE_RATE_HZ` suggests: times in ms (or us), or
    a rate or times in another unit ("" inside it)."""
    lo, hi = PLAUSIBLE_RATE_HZ
    if rate < lo:
        return "are the time stamps in milliseconds (or microseconds)? They must be in seconds"
    if rate > hi:
        return "is the rate in another unit than Hz, or are the times in minutes or hours?"
    return ""


def _rate(name: str, value: Any) -> float:
    a = np.asarray(value)
    if a.shape != () or a.dtype.kind not in "iuf":
        raise RecordingError(f"{name} must be a number (Hz), got {plain(value)}")
    rate = float(a)
    if not np.isfinite(rate) or rate <= 0:
        raise RecordingError(f"{name} must be a positive finite rate (Hz), got {plain(rate)}")
    lo, hi = PLAUSIBLE_RATE_HZ
    if not lo <= rate <= hi:
        raise RecordingError(
            f"{name} is {rate:g} Hz, outside the {lo:g} Hz .. {hi:g} Hz of any armband or "
            f"device: {_unit_hint(rate)}"
        )
    return rate


def order_problem(t: NDArray[np.float64], period_s: float | None = None) -> str | None:
    """``"not strictly increasing (...)"`` with the first pair of samples that do not
    increase and the remedy, or ``None`` when the time stamps ``t`` increase.

    ``period_s``, the sampling period, goes into the remedy for repeated time stamps.
    """
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if not bad.size:
        return None
    i = int(bad[0])
    a, b = float(t[i]), float(t[i + 1])
    where = f"samples {i}, {i + 1}: {plain(a)} -> {plain(b)} s"
    if a == b:
        n = int(np.count_nonzero(np.diff(t) == 0))
        period = f" ({plain(period_s)} s)" if period_s is not None else ""
        remedy = (
            f"{n} sample{'' if n == 1 else 's'} repeat the time of the one before; give "
            "each sample its own time, e.g. spread the samples of a packet that share one "
            f"time stamp at the sampling period{period}"
        )
    else:
        remedy = "sort the samples by time, or check the clock"
    return f"not strictly increasing ({where}): {remedy}"


def _check_times(name: str, t: NDArray[np.float64], rate: float, rate_name: str) -> None:
    if t.size < 2:
        raise RecordingError(f"{name} needs at least 2 samples, got {t.size}")
    dt = np.diff(t)
    problem = order_problem(t, 1.0 / rate)
    if problem is not None:
        raise RecordingError(f"{name} is {problem}")
    implied = 1.0 / float(np.median(dt))
    if abs(implied / rate - 1.0) > RATE_REL_TOL:
        hint = _unit_hint(implied)
        raise RecordingError(
            f"{rate_name} is {rate:g} Hz but the median interval of {name} implies "
            f"{implied:.6g} Hz (tolerance {RATE_REL_TOL:.0%})" + (f": {hint}" if hint else "")
        )


@dataclass(frozen=True, eq=False)
class Gaps:
    """The gaps of one stream (see the module docstring for what a gap is).

    Attributes:
        rate_hz: The stream's nominal rate (Hz).
        after: Index ``i`` of each gap: it lies between samples ``i`` and ``i + 1``.
        missing_s: Each gap's length (s): where the sample grid fits the stamps, the
            missing samples' nominal intervals (one missing 200 Hz sample is 5 ms,
            however the jitter moved its neighbours; a pause, to the nearest half
            interval); otherwise the interval less one nominal interval.
    """

    rate_hz: float
    after: NDArray[np.intp]
    missing_s: NDArray[np.float64]

    @classmethod
    def find(cls, t: NDArray[np.float64], rate_hz: float) -> Gaps:
        """The gaps of sample times ``t`` at nominal rate ``rate_hz`` (module docstring)."""
        t = np.asarray(t, dtype=np.float64)
        dt = np.diff(t)
        x = dt * rate_hz  # intervals in nominal intervals
        step = np.diff(grid_places(t, rate_hz))
        misfit = np.count_nonzero(step <= 0) > GRID_MISFIT * step.size
        if misfit:
            lost = x > GAP_FACTOR  # the grid does not fit the stamps: the intervals decide
        else:
            # a step of 2 or more places next to a step of none is one stamp rounded to
            # its neighbour's place, not a missing sample
            beside = np.r_[False, step[:-1] <= 0] | np.r_[step[1:] <= 0, False]
            lost = (x > GAP_CERTAIN) | ((step >= 2) & ~beside & (x > 1.0))
        after = np.flatnonzero(lost)
        missing = dt[after] - 1.0 / rate_hz
        if not misfit:  # the grid counts the missing samples, whatever the jitter
            missing = (step[after] - 1) / rate_hz
        return cls(rate_hz, _frozen(after), _frozen(missing))

    @property
    def count(self) -> int:
        return int(self.after.size)

    @property
    def total_s(self) -> float:
        """Time missing from the stream in all its gaps (s)."""
        return float(self.missing_s.sum())

    @property
    def longest_s(self) -> float:
        """The longest gap (s); 0 without gaps."""
        return float(self.missing_s.max()) if self.count else 0.0

    def describe(self) -> str:
        """One line, e.g. ``"2 gaps, 0.505 s missing in all, longest 0.500 s"``."""
        if not self.count:
            return "no gaps"
        plural = "gap" if self.count == 1 else "gaps"
        return (
            f"{self.count} {plural}, {self.total_s:.3f} s missing in all, "
            f"longest {self.longest_s:.3f} s"
        )

    def to_dict(self) -> dict[str, float | int]:
        return {"count": self.count, "total_s": self.total_s, "longest_s": self.longest_s}


def grid_places(t: NDArray[np.float64], rate_hz: float) -> NDArray[np.int64]:
    """Each sample's place on its stream's sample grid: consecutive places differ by 1
    where no sample is missing, by ``k + 1`` where ``k`` are.

    A stream's samples fall on a grid of period ``P`` (its actual sample period, close
    to ``1 / rate_hz``) shifted by a phase; jitter moves each time stamp off its place,
    a missing sample does not move the others. In units of ``P``, a time stamp's
    fractional part is the grid's phase plus its jitter, whatever the number of missing
    samples before it. The grid's local phase is the circular mean of the stamps' phases
    over up to :data:`GRID_WINDOW` samples either side (not across an interval over
    :data:`GAP_CERTAIN` nominal ones, after which a stream may resume on another phase),
    unwrapped along the samples, and a sample's place is its time stamp less that
    phase, in periods, rounded. ``P`` starts as the median interval; the mean phase
    advance over lags of 4, 16, 64, ... samples refines it (each lag's advance stays
    well under half a period with the period of the lag before), and the least-squares
    slope of the time stamps against their places refines it again, with which the
    places are found once more. Jitter below half a period, less the uncertainty of the
    phase (a few hundredths of a period over hundreds of samples), leaves every place
    exact; the tests check +-0.4 of an interval (+-2 ms at 200 Hz).
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.size
    if n < 3:
        return np.arange(n, dtype=np.int64)
    u = (t - t[0]) * rate_hz  # time in nominal intervals
    du = np.diff(u)
    restart = np.flatnonzero(du > GAP_CERTAIN) + 1  # first sample of each later stretch
    stretch = np.zeros(n, np.intp)
    stretch[restart] = 1
    stretch = np.cumsum(stretch)
    first = np.concatenate([[0], restart])
    last = np.concatenate([restart, [n]])
    k = np.arange(n)

    def places(period: float, half: int) -> NDArray[np.float64]:
        csum = np.concatenate([[0.0], np.cumsum(np.exp(2j * np.pi * u / period))])
        lo = np.maximum(k - half, first[stretch])
        hi = np.minimum(k + half + 1, last[stretch])
        # unwrapped along the samples, so a slow drift of the phase never slips a place
        phase = np.unwrap(np.angle(csum[hi] - csum[lo])) / (2.0 * np.pi)
        return np.round(u / period - phase)

    period = float(np.median(du))
    if not period > 0:
        return k.astype(np.int64)
    lag = 4  # the median interval is within a few percent: 4 x its error is well under 1/2
    while 4 * lag <= n:
        z = np.exp(2j * np.pi * u / period)
        same = stretch[lag:] == stretch[:-lag]
        advance = np.sum(z[lag:][same] * np.conj(z[:-lag][same]))
        if advance == 0:
            break
        period *= 1.0 + float(np.angle(advance)) / (2.0 * np.pi * lag)
        lag *= 4
    # then the least-squares slope of the stamps against their places, within stretches
    # (from a window short enough to follow the phase of a short stream)
    g = places(period, max(8, min(GRID_WINDOW, n // 8)))
    count = np.bincount(stretch).astype(float)
    gc = g - (np.bincount(stretch, g) / count)[stretch]
    uc = u - (np.bincount(stretch, u) / count)[stretch]
    if float(gc @ gc) > 0:
        period = float(gc @ uc) / float(gc @ gc)
        g = places(period, GRID_WINDOW)
    return g.astype(np.int64)


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    out = np.array(a, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False, kw_only=True)
class Recording:
    """A session: device-rate tip positions and armband-rate raw EMG (see module doc).

    Construction validates and copies the data (arrays become read-only); invalid data
    raise :class:`RecordingError`.

    Attributes:
        device_time_s: Device sample times (s), shape ``(N,)``.
        tip_position_m: Tip positions (x, y, z) in the device frame (m), shape ``(N, 3)``.
        device_rate_hz: Nominal device sample rate (Hz), e.g. 1000.
        emg_time_s: EMG sample times (s, same clock), shape ``(M,)``.
        emg_raw: Raw EMG, shape ``(M, 8)``, in ``emg_unit``; its dtype is kept.
        metadata: JSON object; ``"source"`` is ``"simulated"`` or ``"real"``.
        emg_rate_hz: Nominal EMG sample rate (Hz).
        emg_unit: Unit of ``emg_raw`` (e.g. ``"counts"``).
    """

    device_time_s: NDArray[np.float64]
    tip_position_m: NDArray[np.float64]
    device_rate_hz: float
    emg_time_s: NDArray[np.float64]
    emg_raw: NDArray[Any]
    metadata: dict[str, Any]
    emg_rate_hz: float = EMG_SAMPLE_RATE_HZ
    emg_unit: str = "counts"

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("device_rate_hz", _rate("device_rate_hz", self.device_rate_hz))
        put("emg_rate_hz", _rate("emg_rate_hz", self.emg_rate_hz))
        t = _numeric("device_time_s", self.device_time_s, (None,)).astype(np.float64)
        _check_times("device_time_s", t, self.device_rate_hz, "device_rate_hz")
        p = self.tip_position_m
        times = t if np.shape(p)[:1] == t.shape else None
        p = _numeric("tip_position_m", p, (None, 3), times).astype(np.float64)
        if p.shape[0] != t.size:
            raise RecordingError(
                f"tip_position_m has {p.shape[0]} rows but device_time_s has {t.size}"
            )
        dist = np.linalg.norm(p - np.asarray(REACH_CENTER_M), axis=1)
        i = int(np.argmax(dist))
        if dist[i] > REACH_RADIUS_M + REACH_TOL_M:
            raise RecordingError(
                f"tip_position_m sample {i} (x, y, z) = {tuple(np.round(p[i], 4).tolist())} m "
                f"is {dist[i]:.4f} m from the device shoulder, beyond its reach "
                f"{REACH_RADIUS_M} m (+{REACH_TOL_M} m)"
            )
        te = _numeric("emg_time_s", self.emg_time_s, (None,)).astype(np.float64)
        _check_times("emg_time_s", te, self.emg_rate_hz, "emg_rate_hz")
        e = np.asarray(self.emg_raw)
        if e.ndim == 2 and e.shape[1] != EMG_CHANNELS:
            raise RecordingError(f"emg_raw has {e.shape[1]} channels, expected {EMG_CHANNELS}")
        e = _numeric("emg_raw", e, (None, EMG_CHANNELS), te if e.shape[:1] == te.shape else None)
        if e.shape[0] != te.size:
            raise RecordingError(f"emg_raw has {e.shape[0]} rows but emg_time_s has {te.size}")
        if not isinstance(self.emg_unit, str) or not self.emg_unit or "\n" in self.emg_unit:
            raise RecordingError(
                f"emg_unit must be a non-empty one-line string, got {self.emg_unit!r}"
            )
        put("device_time_s", _frozen(t))
        put("tip_position_m", _frozen(p))
        put("emg_time_s", _frozen(te))
        put("emg_raw", _frozen(e))
        put("metadata", _parse_metadata(_dump_metadata(self.metadata)))

    def __eq__(self, other: object) -> bool:
        """Exact equality: same values, dtypes, rates, unit and metadata."""
        if not isinstance(other, Recording):
            return NotImplemented
        arrays = ("device_time_s", "tip_position_m", "emg_time_s", "emg_raw")
        return all(
            getattr(self, n).dtype == getattr(other, n).dtype
            and np.array_equal(getattr(self, n), getattr(other, n))
            for n in arrays
        ) and (self.device_rate_hz, self.emg_rate_hz, self.emg_unit, self.metadata) == (
            other.device_rate_hz,
            other.emg_rate_hz,
            other.emg_unit,
            other.metadata,
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def units(self) -> dict[str, str]:
        """The unit of each data field."""
        return {
            "device_time_s": "s",
            "tip_position_m": "m",
            "device_rate_hz": "Hz",
            "emg_time_s": "s",
            "emg_raw": self.emg_unit,
            "emg_rate_hz": "Hz",
        }

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write atomically to exactly ``path`` (``.npz`` by convention; no suffix is added)."""
        members: dict[str, Any] = {
            "format": np.array(FORMAT_NAME),
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "device_rate_hz": np.array(self.device_rate_hz, dtype=np.float64),
            "device_time_s": self.device_time_s,
            "tip_position_m": self.tip_position_m,
            "emg_rate_hz": np.array(self.emg_rate_hz, dtype=np.float64),
            "emg_time_s": self.emg_time_s,
            "emg_raw": self.emg_raw,
            "emg_unit": np.array(self.emg_unit),
            "metadata_json": np.array(_dump_metadata(self.metadata)),
        }
        with atomic_open(path) as fh:
            np.savez_compressed(fh, **members)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Recording:
        """Read and validate a recording.

        Raises:
            FileNotFoundError: ``path`` does not exist.
            RecordingError: The file is not a valid recording (message names the problem).
        """
        p = Path(path)
        try:
            m = _read_members(p)
            return cls(
                device_time_s=m["device_time_s"],
                tip_position_m=m["tip_position_m"],
                device_rate_hz=m["device_rate_hz"],
                emg_time_s=m["emg_time_s"],
                emg_raw=m["emg_raw"],
                metadata=_parse_metadata(_string(m, "metadata_json")),
                emg_rate_hz=m["emg_rate_hz"],
                emg_unit=_string(m, "emg_unit"),
            )
        except RecordingError as exc:
            raise RecordingError(f"{p}: {exc}") from None

    def emg_positions(self) -> NDArray[np.float64]:
        """Tip positions (x, y, z) at the EMG sample times, by linear interpolation.

        EMG times up to one device sample outside the device time span take the end
        position; farther out they raise :class:`RecordingError`.

        Returns:
            Shape ``(M, 3)``, metres, device frame, order (x, y, z).
        """
        t, te = self.device_time_s, self.emg_time_s
        slack = (1.0 + 1e-9) / self.device_rate_hz
        if te[0] < t[0] - slack or te[-1] > t[-1] + slack:
            raise RecordingError(
                f"EMG times [{te[0]:.6g}, {te[-1]:.6g}] s extend more than one device sample "
                f"beyond the device times [{t[0]:.6g}, {t[-1]:.6g}] s"
            )
        p = self.tip_position_m
        return np.column_stack([np.interp(te, t, p[:, j]) for j in range(3)])

    @cached_property
    def emg_gaps(self) -> Gaps:
        """The EMG stream's gaps (count, total, longest)."""
        return Gaps.find(self.emg_time_s, self.emg_rate_hz)

    @cached_property
    def device_gaps(self) -> Gaps:
        """The device stream's gaps (count, total, longest)."""
        return Gaps.find(self.device_time_s, self.device_rate_hz)

    def emg_position_coverage(self) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Tip positions at the EMG times where the device stream covers them.

        An EMG time is covered when it lies between two device samples that are not a
        device gap (:attr:`device_gaps`), or that are no farther apart than one EMG
        interval (:func:`position_max_interval_s`: a device gap longer than that leaves
        the EMG times inside it without a position), or up to one device sample before
        the first or after the last device sample (these take the end position, as in
        :meth:`emg_positions`). Covered positions are interpolated linearly.

        Returns:
            ``(positions, covered)``: shape ``(M, 3)`` (x, y, z; m; NaN where not
            covered) and the boolean mask, shape ``(M,)``.
        """
        t, te, p = self.device_time_s, self.emg_time_s, self.tip_position_m
        slack = (1.0 + 1e-9) / self.device_rate_hz
        right = np.searchsorted(t, te, side="right")  # t[right - 1] <= te < t[right]
        inside = (right > 0) & (right < t.size)
        gap = np.zeros(max(t.size - 1, 0), np.bool_)
        gap[self.device_gaps.after] = True
        interval = np.full(te.shape, np.inf)
        interval[inside] = t[right[inside]] - t[right[inside] - 1]
        covered = np.zeros(te.shape, np.bool_)
        covered[inside] = ~gap[right[inside] - 1]  # jitter is no gap (the grid rule)
        covered |= interval <= position_max_interval_s(self.device_rate_hz, self.emg_rate_hz)
        covered |= (right > 0) & (t[np.maximum(right - 1, 0)] == te)  # on a device sample
        covered |= ((te >= t[0] - slack) & (te <= t[0])) | ((te >= t[-1]) & (te <= t[-1] + slack))
        pos = np.full((te.size, 3), np.nan)
        for j in range(3):
            pos[covered, j] = np.interp(te[covered], t, p[:, j])
        return pos, covered


def position_max_interval_s(device_rate_hz: float, emg_rate_hz: float) -> float:
    """The longest device interval across which a position is interpolated (s).

    ``max(GAP_FACTOR / device_rate_hz, 1 / emg_rate_hz)``: any device interval up to
    1.5 nominal ones, and longer ones up to one EMG sample interval (5 ms at 200 Hz),
    where linear interpolation errs by at most ``a h^2 / 8`` (0.03 mm at the paper's
    8 m/s^2 circles).
    """
    return max(GAP_FACTOR / device_rate_hz, 1.0 / emg_rate_hz)


def training_matrix(
    recording: Recording, ts: float = DEFAULT_TS_SAMPLES, *, normalize: bool = False
) -> NDArray[np.float64]:
    """The paper's training matrix MC = [x, z, y, N_EMG] (eq. 37), one row per EMG sample.

    Args:
        recording: The session.
        ts: Kernel time constant Ts in EMG samples (see :mod:`rehab_gym.physiology`).
        normalize: Use the unit-DC-gain kernel.

    Returns:
        Shape ``(M, 4)``, columns :data:`TRAINING_COLUMNS`: positions in metres in the
        paper's order (x, z, y), then N_EMG (eq. 33) of the raw channels filtered by
        eq. (1-4) (recursive form, from a zero state at the first EMG sample, so the
        first few ``Ts`` samples ramp up; the raw channels' offset is not removed).

    This form runs one filter pass over all EMG samples as if they were contiguous and
    interpolates positions across device gaps; for a recording with gaps use
    :func:`rehab_gym.characterization.training_rows`, which restarts the filter after
    long EMG gaps and keeps only rows whose position the device stream covers (on a
    recording without gaps it gives these rows less the warm-up).
    """
    pos = recording.emg_positions()
    n_emg = emg_norm(kernel_filter_streaming(recording.emg_raw, ts, normalize=normalize))
    return np.column_stack([pos[:, 0], pos[:, 2], pos[:, 1], n_emg])


def _dump_metadata(metadata: Any) -> str:
    if not isinstance(metadata, dict) or not all(isinstance(k, str) for k in metadata):
        raise RecordingError("metadata must be a dict with string keys")
    try:
        text = json.dumps(metadata, allow_nan=False, ensure_ascii=False)
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"metadata is not JSON-serialisable ({exc})") from None
    return text


def _parse_metadata(text: str) -> dict[str, Any]:
    try:
        md = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(f"metadata_json is not valid JSON ({exc})") from None
    if not isinstance(md, dict):
        raise RecordingError("metadata_json must hold a JSON object")
    if md.get("source") not in SOURCES:
        raise RecordingError(
            f"metadata 'source' must be one of {SOURCES}, got {md.get('source')!r}"
        )
    return md


def _string(members: dict[str, Any], name: str) -> str:
    a = members[name]
    if not isinstance(a, np.ndarray) or a.shape != () or a.dtype.kind != "U":
        raise RecordingError(f"{name} must be a string")
    return str(a[()])


def _read_members(path: Path) -> dict[str, Any]:
    with path.open("rb") as fh:
        head = fh.read(8)
    if not head:
        raise RecordingError("file is empty, not a recording")
    if head.startswith(b"\x93NUMPY"):
        raise RecordingError("file is a single .npy array, not a recording (.npz archive)")
    if not head.startswith(b"PK"):
        raise RecordingError(
            "not a recording: the file is not an .npz (zip) archive; build a "
            "rehab_gym.recording.Recording from its data and save it, or convert an XDF "
            "session with rehab-gym convert (README: Recordings)"
        )
    members: dict[str, Any] = {}
    try:
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            if "format" not in names:
                raise RecordingError(
                    f"not a recording: the {FORMAT_NAME!r} format marker is missing"
                )
            for name in sorted(names & set(_MEMBERS)):
                try:
                    members[name] = z[name]
                except Exception as exc:
                    msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                    raise RecordingError(f"field {name!r} cannot be read ({msg})") from None
    except RecordingError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, zlib.error, EOFError, OSError, ...
        msg = str(exc).splitlines()[0] if str(exc) else ""
        raise RecordingError(
            f"corrupt or truncated archive ({type(exc).__name__}: {msg})"
        ) from None
    marker = members["format"]
    ok = isinstance(marker, np.ndarray) and marker.shape == () and marker.dtype.kind == "U"
    if not ok:
        raise RecordingError("not a recording: the format marker is not a string")
    if str(marker[()]) != FORMAT_NAME:
        shown = str(marker[()])
        raise RecordingError(f"not a recording: format marker is {shown!r}, not {FORMAT_NAME!r}")
    version = members.get("format_version")
    if version is None:
        raise RecordingError("missing field: format_version")
    if not (isinstance(version, np.ndarray) and version.shape == () and version.dtype.kind in "iu"):
        raise RecordingError(f"format_version must be an integer, got {plain(version)}")
    if int(version) != FORMAT_VERSION:
        raise RecordingError(
            f"unsupported format version {int(version)} "
            f"(this software reads version {FORMAT_VERSION})"
        )
    missing = [n for n in _MEMBERS if n not in names]
    if missing:
        raise RecordingError(f"missing field(s): {', '.join(missing)}")
    extra = sorted(names - set(_MEMBERS))
    if extra:
        raise RecordingError(f"unexpected field(s): {', '.join(extra)}")
    return members
