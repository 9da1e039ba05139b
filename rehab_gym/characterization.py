"""The paper's offline workflow on a recording: from EMG to the least-effort circle.

:func:`characterize` runs the paper's steps on a :class:`~rehab_gym.recording.Recording`
(simulated or from a real device):

1. filter each raw EMG channel by the kernel of eq. (1-4) (time constant ``ts`` samples)
   and combine the channels into N_EMG (eq. 33);
2. align the tip positions to the EMG sample times and build the training matrix
   MC = [x, z, y, N_EMG] (eq. 37, :func:`training_rows`); the first :data:`WARMUP_TS`
   x ``ts`` rows are dropped, while the filter still rises from its zero state (our
   choice; the paper does not discuss it);
3. fit the nested polynomial N_EMG ~ p(x, z, y), degree 2 per dimension by default
   (``dims="xz"``: the 2-D p(x, z) of eq. 36, for horizontal recordings);
4. find every critical point in the explored box (the bounding box of the training
   positions, paper order), classified by Sylvester's criterion, and the minimum: the
   least interior local minimum, else the box-constrained minimum;
5. adapt the therapy circle to the Table 4 box (paper section 6, :func:`adapt_circle`)
   and, beside it, the improved variant :func:`adapt_circle_largest_fit`. In 2-D the
   circle's height is the mean recorded height.

Fit quality is judged by the cross-validated R² over :data:`CV_FOLDS` folds of
interleaved :data:`CV_BLOCK_S` time blocks: each fold spans the whole trajectory
(contiguous folds would hold out whole heights of a spiral and test extrapolation), and
whole blocks keep the filter's correlated neighbours on one side (random rows would leak
them). A held-out row is scored only inside the range the other folds explore
(:func:`~rehab_gym.effort.interpolated_cv_r2`, our rule): the blocks at a spiral's ends
would otherwise test the polynomial where the whole fit is never used, and a few such
rows dominated the score (0.17 for a fit of training R² 0.995); with fewer than
:data:`CV_MIN_TESTED` of the rows so tested, the fit quality is reported unknown.
:attr:`Characterization.warnings` says, in plain words, when the cross-validated
R² is below :data:`POOR_FIT_CV_R2`, the design is ill-conditioned, the critical-point
search is not proved complete, there is no interior minimum, the minimum lies on the
explored box's boundary, more than :data:`EXTRAPOLATION_M` from every recorded position,
or where the polynomial predicts a negative N_EMG.

Gaps (our rule; the paper's recordings have none). The kernel is a recursion over
samples, so a gap in the EMG (see :mod:`rehab_gym.recording`) breaks its time axis. An
EMG gap missing more than :data:`GAP_RESTART_TS` x ``ts`` samples' worth of time (25 ms,
5 samples, at the default) *restarts* the filter from its zero state at the first sample
after the gap, and the next warm-up rows are dropped, as at the start. A shorter gap is
closed up: the filter runs on as if the samples on either side were adjacent, which
shifts the weight of the samples before it by less than ``ts / 2`` (the kernel peaks at
``ts`` and has its centroid at ``2 ts``), where a restart would cost ``5 ts`` rows. EMG
is never interpolated or filled in across a gap. A row is kept only where the device
stream covers its time
(:meth:`~rehab_gym.recording.Recording.emg_position_coverage`); device gaps cost rows
but never restart the filter. For its gaps, :func:`characterize` refuses a recording
only when fewer rows are left than the polynomial has coefficients, and says how many
were left and where the others went (:class:`DataUse`); it warns when gaps cost more
than :data:`GAP_LOSS_WARN` of the EMG samples. (It also refuses a recording that does
not explore a fitted dimension, :data:`MIN_SPREAD_M`, and one whose N_EMG is constant.)

Saturated channels (our rule). A channel that reads one value at its rail for
:data:`SATURATED_RUN_S` or longer (10 samples at 200 Hz; a rail: a magnitude at least
:data:`RAIL_FRACTION` of the channel's largest in the recording) is stuck, as an
electrode driven into saturation is; band-limited EMG changes every sample, and a
relaxed channel's repeated small values are not at its rail. The rows of such a run
carry no information about effort and are dropped before the filter, as if their
packets had been lost: the run is then a gap under the rule above (:func:`saturated_rows`;
:attr:`DataUse.saturated_rows` counts them). A lifted electrode (its gain falls, its noise
rises) is not detected: it biases N_EMG while it lasts.

Flat channels (our rule). A channel that reads one value in every sample (a dead
electrode, an unplugged pod) carries no signal; it is left out of the saturation test
(its one value would be its rail) and named in a warning
(:attr:`DataUse.flat_channels`). When every channel is flat, N_EMG is constant and the
recording is refused.

Frame (our check). :func:`characterize` warns when more than
:data:`OUTSIDE_WORKSPACE_WARN` of the tip positions lie where the device cannot take the
tip (:func:`outside_workspace`): a recording in a shifted frame stays within the
device's reach (:data:`~rehab_gym.recording.REACH_TOL_M`) but not within its workspace.

Limitation of the paper's pipeline (kept as is): the kernel delays N_EMG by about
``2 * ts`` samples (its centroid; 100 ms at the default), so on a fast trajectory each
N_EMG is paired with a position the hand has already left. On the paper's 10 rad/s
circles that is about 1 rad of phase: the fitted field is rotated about the spiral's axis
and its off-axis features are attenuated. Slow explorations are not affected.
"""

from __future__ import annotations

import functools
import itertools
import math
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.adaptation import AdaptedCircle, adapt_circle, adapt_circle_largest_fit
from rehab_gym.effort import (
    BoxMinimum,
    CriticalPoint,
    NestedPolynomial,
    find_minimum,
    fit_nested_polynomial,
    interpolated_cv_r2,
    search_critical_points,
)
from rehab_gym.effort.fitting import normalize_degrees
from rehab_gym.physiology.emg_filter import (
    DEFAULT_TS_SAMPLES,
    emg_norm,
    kernel_dc_gain,
    kernel_filter_streaming,
)
from rehab_gym.recording import Gaps, Recording, plain

DIMS: dict[str, tuple[str, ...]] = {"xzy": ("x", "z", "y"), "xz": ("x", "z")}
"""Fitted variables per ``dims`` choice, in the paper's order (columns of MC)."""
WARMUP_TS = 5.0
"""Rows dropped at the start, in units of ``ts``: the filter's step response reaches
``1 - 6 e^-5`` (96 %) of its final value after ``5 ts``."""
CV_FOLDS = 5
CV_MIN_TESTED = 0.5
"""The least fraction of rows the cross-validation must score (those inside the other
folds' range); below it the fit quality is unknown."""
CV_BLOCK_S = 2.0
"""Cross-validation block length (s): long against the filter's memory (``5 ts``, 0.25 s
at the default), so filter-correlated neighbours rarely straddle training and test."""
POOR_FIT_CV_R2 = 0.3
"""Below this cross-validated R² the polynomial explains less than 30 % of N_EMG's
variance out of sample, too little to trust its minimum (our threshold; the paper gives
none). The simulated default patient's 56 s assessment (``rehab-gym assess --patient
default``) scores 0.282 and is flagged (training R² 0.534); the slow synthetic helix of
the tests scores above 0.9."""
ILL_CONDITIONED = 1e6
"""Condition number of the scaled design above which the fit is called ill-conditioned."""
EXTRAPOLATION_M = 0.02
"""A least-effort point farther than this (20 mm) from every training position is
called an extrapolation: the bounding box includes corners the trajectory never
visited (a spiral explores a cylinder, not a box)."""
MIN_SPREAD_M = 0.01
"""A fitted dimension must span at least this (10 mm, the paper's smallest exploration
step) or the polynomial would extrapolate across it."""
GAP_RESTART_TS = 0.5
"""An EMG gap missing more than this many ``ts`` of samples restarts the filter (more
than 5 samples at the default ``ts`` = 10: gaps longer than 25 ms at 200 Hz); see the
module docstring."""
MIN_TS_SAMPLES = 0.1
"""The shortest kernel time constant Ts the fit takes (EMG samples), as the environments
(:data:`rehab_gym.envs.session_env.MIN_TS_SAMPLES`): the kernel weighs the last sample by
about ``exp(-1/Ts)``, so below about 0.0025 samples the filtered EMG underflows to 0 and
N_EMG reads constant (the paper's Ts: 10 samples)."""
GAP_LOSS_WARN = 0.1
"""Warn when gaps (warm-up after restarts, rows without a position) cost more than this
fraction of the EMG samples."""
SATURATED_RUN_S = 0.05
"""A channel at its rail for this long or longer is saturated (module docstring)."""
RAIL_FRACTION = 0.95
"""A channel's rail: magnitudes at least this fraction of its largest in the recording."""
OUTSIDE_WORKSPACE_WARN = 0.5
"""Warn when more than this fraction of the tip positions lie outside the device's
workspace (:func:`outside_workspace`): most of the recording where the device cannot
be is a frame or origin mistake (e.g. positions measured from the device's shoulder,
0.170 m off in z), not a movement."""
SHORT_RECORDING_S = CV_FOLDS * CV_BLOCK_S
"""Training rows spanning less than this (10 s: one 2 s block per cross-validation
fold) make a short recording: a dimension it does not explore is blamed on its length,
not taken for a horizontal recording."""


class CharacterizationError(ValueError):
    """The recording cannot be characterised; the message names the problem in one line."""


@dataclass(frozen=True)
class DataUse:
    """Where a recording's EMG samples went on their way to the training matrix.

    Attributes:
        emg_samples: EMG samples in the recording.
        emg_rate_hz: Nominal EMG rate (Hz).
        restart_gap_s: EMG gaps longer than this (missing time, s) restart the filter.
        segments: Filter runs: 1 + the restarts after gaps.
        warmup_rows: Rows dropped as filter warm-up, in all segments.
        restart_warmup_rows: Of these, rows dropped after restarts.
        no_position_rows: Rows past the warm-up dropped for want of a device position.
        training_rows: Rows left: the training matrix.
        saturated_rows: EMG samples dropped before the filter because a channel was
            saturated (:func:`saturated_rows`); they are not counted in the others.
        emg_gaps: The EMG stream's gaps.
        device_gaps: The device stream's gaps.
        flat_channels: Columns of ``emg_raw`` (0-based) that read one value in every
            sample (:func:`flat_channels`); warnings name them by channel number, 1-8.
    """

    emg_samples: int
    emg_rate_hz: float
    restart_gap_s: float
    segments: int
    warmup_rows: int
    restart_warmup_rows: int
    no_position_rows: int
    training_rows: int
    emg_gaps: Gaps
    device_gaps: Gaps
    saturated_rows: int = 0
    flat_channels: tuple[int, ...] = ()

    @property
    def gap_loss_rows(self) -> int:
        """Rows the gaps cost: warm-up after restarts, rows without a position and rows
        with a saturated channel."""
        return self.restart_warmup_rows + self.no_position_rows + self.saturated_rows

    def describe(self) -> str:
        """One line: what was left of the EMG samples and where the rest went."""
        r = self.emg_rate_hz
        restarts = self.segments - 1
        return (
            f"{self.training_rows} rows ({self.training_rows / r:.2f} s) left of "
            f"{self.emg_samples} EMG samples ({self.emg_samples / r:.2f} s), "
            f"{self.warmup_rows} dropped as filter warm-up ({restarts} restart"
            f"{'' if restarts == 1 else 's'} after EMG gaps > {1e3 * self.restart_gap_s:g} ms) "
            f"and {self.no_position_rows} without a device position"
            + (
                f", {self.saturated_rows} dropped with a saturated channel"
                if self.saturated_rows
                else ""
            )
        )

    def to_dict(self) -> dict[str, object]:
        return {
            "emg_samples": self.emg_samples,
            "training_samples": self.training_rows,
            "filter_segments": self.segments,
            "filter_restart_gap_s": self.restart_gap_s,
            "dropped_warmup_samples": self.warmup_rows,
            "dropped_warmup_after_gaps_samples": self.restart_warmup_rows,
            "dropped_no_position_samples": self.no_position_rows,
            "dropped_saturated_samples": self.saturated_rows,
            "flat_emg_channels": [c + 1 for c in self.flat_channels],
            "emg_gaps": self.emg_gaps.to_dict(),
            "device_gaps": self.device_gaps.to_dict(),
        }


@dataclass(frozen=True, eq=False)
class TrainingRows:
    """The gap-aware training matrix of a recording (:func:`training_rows`).

    Attributes:
        mc: MC = [x, z, y, N_EMG] (eq. 37) of the kept rows, ``(n, 4)``.
        index: Each kept row's EMG sample index, ``(n,)``.
        segment_starts: First EMG sample of each filter run (0, then after each restart).
        warmup: Rows dropped at the start of each run.
        use: The accounting of all EMG samples.
    """

    mc: NDArray[np.float64]
    index: NDArray[np.intp]
    segment_starts: NDArray[np.intp]
    warmup: int
    use: DataUse


def filter_segments(
    emg_time_s: NDArray[np.float64], emg_rate_hz: float, restart_gap_s: float
) -> NDArray[np.intp]:
    """First sample of each filter run: 0 and every sample after a gap > ``restart_gap_s``.

    A gap's length is its missing time (the interval less one nominal interval), as in
    :class:`~rehab_gym.recording.Gaps`.
    """
    missing = np.diff(np.asarray(emg_time_s, dtype=np.float64)) - 1.0 / emg_rate_hz
    return np.concatenate([[0], np.flatnonzero(missing > restart_gap_s) + 1]).astype(np.intp)


def flat_channels(emg_raw: NDArray[np.generic]) -> tuple[int, ...]:
    """The columns of ``emg_raw`` (0-based) that hold one value in every sample."""
    x = np.asarray(emg_raw)
    if x.shape[0] == 0:
        return ()
    return tuple(int(c) for c in np.flatnonzero(np.all(x == x[0], axis=0)))


def flat_channel_warning(emg_raw: NDArray[np.generic], channels: tuple[int, ...]) -> str:
    """One line naming the flat channels (numbered 1-8) and the value each holds."""
    x = np.asarray(emg_raw)
    values = [plain(x[0, c]) for c in channels]
    zero = all(x[0, c] == 0 for c in channels)
    if len(channels) == 1:
        return (
            f"EMG channel {channels[0] + 1} is flat (every sample {values[0]}): it "
            + ("adds nothing to N_EMG" if zero else "carries no signal, only an offset in N_EMG")
            + "; check its electrode"
        )
    names = ", ".join(str(c + 1) for c in channels)
    held = (
        f"every sample {values[0]}"
        if len(set(values)) == 1
        else "every sample " + ", ".join(values) + " in turn"
    )
    return (
        f"EMG channels {names} are flat ({held}): they "
        + ("add nothing to N_EMG" if zero else "carry no signal, only an offset in N_EMG")
        + "; check their electrodes"
    )


def saturated_rows(
    emg_raw: NDArray[np.generic], emg_rate_hz: float, run_s: float = SATURATED_RUN_S
) -> NDArray[np.bool_]:
    """The rows where some channel is saturated: one value at the channel's rail (a
    magnitude at least :data:`RAIL_FRACTION` of its largest) for ``run_s`` or longer.
    A flat channel (:func:`flat_channels`) is not saturated: it is left out."""
    x = np.asarray(emg_raw, dtype=np.float64)
    n_run = max(2, math.ceil(run_s * emg_rate_hz - 1e-9))
    out = np.zeros(x.shape[0], np.bool_)
    if x.shape[0] < n_run:
        return out
    rail = RAIL_FRACTION * np.max(np.abs(x), axis=0)
    same = np.diff(x, axis=0) == 0.0  # same[i]: sample i + 1 repeats sample i
    flat = set(flat_channels(x))
    for c in range(x.shape[1]):
        if c in flat:
            continue
        # repeats[k]: sample k repeats sample k - 1 at the rail (k = 1 .. M - 1)
        repeats = np.r_[False, same[:, c] & (np.abs(x[1:, c]) >= rail[c]), False]
        edges = np.flatnonzero(np.diff(repeats.astype(np.int8)))
        for first, last in zip(edges[::2], edges[1::2], strict=True):
            # samples first .. last hold one value (sample first + 1 is the first repeat)
            if last - first + 1 >= n_run:
                out[first : last + 1] = True
    return out


def gap_aware_n_emg(
    emg_raw: NDArray[np.generic],
    segment_starts: NDArray[np.intp],
    ts: float = DEFAULT_TS_SAMPLES,
    *,
    normalize: bool = False,
) -> NDArray[np.float64]:
    """N_EMG (eq. 33) of the kernel filter (eq. 1-4) restarted at each segment start.

    Each segment is filtered by :func:`~rehab_gym.physiology.emg_filter.kernel_filter_streaming`
    from the zero state, so no sample before a restart reaches a row after it; with one
    segment this is the single pass of :func:`~rehab_gym.recording.training_matrix`.
    """
    bounds = [*np.asarray(segment_starts).tolist(), len(emg_raw)]
    out = np.empty(len(emg_raw))
    for a, b in itertools.pairwise(bounds):
        out[a:b] = emg_norm(kernel_filter_streaming(emg_raw[a:b], ts, normalize=normalize))
    return out


def training_rows(
    recording: Recording,
    ts: float = DEFAULT_TS_SAMPLES,
    *,
    warmup: int | None = None,
    restart_gap_s: float | None = None,
    normalize: bool = False,
) -> TrainingRows:
    """The training matrix MC = [x, z, y, N_EMG] (eq. 37) under the gap rule.

    The filter restarts after every EMG gap longer than ``restart_gap_s`` (default
    :data:`GAP_RESTART_TS` x ``ts`` EMG samples); the first ``warmup`` rows of every
    filter run are dropped (default ``ceil(WARMUP_TS * ts)``), and so is every row whose
    time the device stream does not cover. On a recording without gaps this is
    :func:`~rehab_gym.recording.training_matrix` less its first ``warmup`` rows.

    Args:
        recording: The session.
        ts: Kernel time constant Ts in EMG samples.
        warmup: Rows dropped at the start of every filter run.
        restart_gap_s: EMG gaps longer than this (missing time, s) restart the filter.
        normalize: Use the unit-DC-gain kernel.

    Raises:
        CharacterizationError: A negative ``warmup`` or ``restart_gap_s``, a bad ``ts``.
    """
    try:
        kernel_dc_gain(ts)  # validates ts
        ts_f = float(ts)
        rate = recording.emg_rate_hz
        gap_s = GAP_RESTART_TS * ts_f / rate if restart_gap_s is None else float(restart_gap_s)
        w = math.ceil(WARMUP_TS * ts_f) if warmup is None else int(warmup)
    except (TypeError, ValueError, OverflowError) as err:
        raise CharacterizationError(str(err)) from None
    if ts_f < MIN_TS_SAMPLES:
        raise CharacterizationError(
            f"Ts must be at least {MIN_TS_SAMPLES:g} samples, got {plain(ts_f)}: below that "
            "the kernel weighs the last sample by about exp(-1/Ts), and the filtered EMG "
            "vanishes in floating point"
        )
    if w < 0:
        raise CharacterizationError(f"warmup must be >= 0 rows, got {plain(warmup)}")
    if not gap_s >= 0:
        raise CharacterizationError(f"restart_gap_s must be >= 0 s, got {plain(restart_gap_s)}")
    _check_overlap(recording)
    # rows with a saturated channel are dropped first: the filter sees them as lost
    rows = np.flatnonzero(~saturated_rows(recording.emg_raw, rate))
    if rows.size == 0:
        raise CharacterizationError(
            f"no EMG sample is left: a channel is saturated in all {recording.emg_time_s.size}"
        )
    starts = filter_segments(recording.emg_time_s[rows], rate, gap_s)
    try:
        n_emg = gap_aware_n_emg(recording.emg_raw[rows], starts, ts, normalize=normalize)
    except ValueError as err:
        raise CharacterizationError(str(err)) from None
    m = n_emg.size
    seg_of = np.searchsorted(starts, np.arange(m), side="right") - 1
    past_warmup = np.arange(m) - starts[seg_of] >= w
    pos, covered = recording.emg_position_coverage()
    pos, covered = pos[rows], covered[rows]
    kept = np.flatnonzero(past_warmup & covered)
    warm = int(m - past_warmup.sum())
    use = DataUse(
        emg_samples=int(recording.emg_time_s.size),
        emg_rate_hz=rate,
        restart_gap_s=gap_s,
        segments=int(starts.size),
        warmup_rows=warm,
        restart_warmup_rows=warm - int(min(w, starts[1] if starts.size > 1 else m)),
        no_position_rows=int((past_warmup & ~covered).sum()),
        training_rows=int(kept.size),
        emg_gaps=recording.emg_gaps,
        device_gaps=recording.device_gaps,
        saturated_rows=int(recording.emg_time_s.size - rows.size),
        flat_channels=flat_channels(recording.emg_raw),
    )
    mc = np.column_stack([pos[kept, 0], pos[kept, 2], pos[kept, 1], n_emg[kept]])
    return TrainingRows(mc=mc, index=rows[kept], segment_starts=rows[starts], warmup=w, use=use)


@dataclass(frozen=True, eq=False)
class Characterization:
    """Result of :func:`characterize`; points are in the paper's order (:attr:`variables`).

    Attributes:
        dims: ``"xzy"`` or ``"xz"``.
        variables: fitted variables, e.g. ``("x", "z", "y")``.
        degrees: degree per dimension.
        ts: kernel time constant (EMG samples).
        warmup: rows dropped at the start (filter warm-up).
        emg_samples: EMG samples in the recording.
        emg_rate_hz: EMG sample rate (Hz).
        n_emg_unit: unit of N_EMG (the raw EMG unit; unnormalised kernel).
        training: the training matrix MC used, ``(n, 4)``: x, z, y (m), N_EMG.
        polynomial: the fitted polynomial (its ``fit_report`` holds R², RMS, condition).
        cv_r2: cross-validated R² over the held-out rows inside the other folds' range
            (NaN when cross-validation failed or scored too few rows).
        cv_tested_fraction: the fraction of rows the cross-validation scored.
        box_lower: explored box lower corner (m), variable order.
        box_upper: explored box upper corner (m).
        critical_points: every critical point in the box, sorted by value.
        search_complete: whether the search proved the list complete.
        minimum: the least-effort point (interior or box-constrained, see ``source``).
        nearest_sample_m: distance from the minimum to the nearest training position (m).
        circle_height_m: height y of the circle (the minimum's, or the mean in 2-D).
        circle: the paper's section 6 adapted circle.
        circle_improved: the improved variant (largest circle that fits).
        warnings: plain-language warnings about the result.
        data_use: where the recording's EMG samples went (gaps, warm-up, rows without a
            position); ``None`` when characterised from a matrix.
    """

    dims: str
    variables: tuple[str, ...]
    degrees: tuple[int, ...]
    ts: float
    warmup: int
    emg_samples: int
    emg_rate_hz: float
    n_emg_unit: str
    training: NDArray[np.float64]
    polynomial: NestedPolynomial
    cv_r2: float
    cv_tested_fraction: float
    box_lower: NDArray[np.float64]
    box_upper: NDArray[np.float64]
    critical_points: tuple[CriticalPoint, ...]
    search_complete: bool
    minimum: BoxMinimum
    nearest_sample_m: float
    circle_height_m: float
    circle: AdaptedCircle
    circle_improved: AdaptedCircle
    warnings: tuple[str, ...]
    data_use: DataUse | None = None

    @property
    def minimum_xyz(self) -> tuple[float, float, float]:
        """The least-effort point ``(x, y, z)`` (m, device frame; y per :attr:`circle_height_m`)."""
        m = self.minimum.named()
        return (m["x"], self.circle_height_m, m["z"])


def _cv_order(n: int, rate_hz: float) -> NDArray[np.intp]:
    """Row order whose :data:`CV_FOLDS` contiguous chunks are interleaved time blocks.

    The rows are cut into ``CV_FOLDS * m`` consecutive blocks of about
    :data:`CV_BLOCK_S`; block ``b`` goes to fold ``b mod CV_FOLDS``. Sorting by fold
    makes :func:`~rehab_gym.effort.interpolated_cv_r2`'s contiguous folds these folds, to
    within ``m`` rows at each fold boundary (its chunks are equal to one row).
    """
    m = max(1, round(n / (CV_FOLDS * CV_BLOCK_S * rate_hz)))
    blocks = np.array_split(np.arange(n), CV_FOLDS * m)
    return np.concatenate([np.concatenate(blocks[k::CV_FOLDS]) for k in range(CV_FOLDS)])


def _check_overlap(recording: Recording) -> None:
    """Refuse a recording whose EMG and device streams share no time."""
    t, te = recording.device_time_s, recording.emg_time_s
    slack = (1.0 + 1e-9) / recording.device_rate_hz
    if te[-1] < t[0] - slack or te[0] > t[-1] + slack:
        raise CharacterizationError(
            f"the EMG stream [{te[0]:.3f}, {te[-1]:.3f}] s and the device stream "
            f"[{t[0]:.3f}, {t[-1]:.3f}] s do not overlap in time: no EMG sample has a "
            "tip position; check that both streams' times are on one clock"
        )


def _check_spread(x: NDArray[np.float64], names: tuple[str, ...], duration_s: float) -> None:
    spans = {name: float(np.ptp(x[:, j])) for j, name in enumerate(names)}
    for name, span in spans.items():
        if span < MIN_SPREAD_M:
            explored = all(v >= MIN_SPREAD_M for k, v in spans.items() if k != "y")
            if duration_s < SHORT_RECORDING_S:
                hint = (
                    f"; its training rows span only {duration_s:.1f} s "
                    f"(< {SHORT_RECORDING_S:g} s): too short to explore the workspace; "
                    "record longer (the paper's vertical spiral climbs its 7 heights in 56 s)"
                )
            elif name == "y" and explored:
                hint = (
                    "; a horizontal recording (e.g. the horizontal spiral) has no height "
                    "information: fit the x-z polynomial instead (dims='xz', --dims xz)"
                )
            elif max(spans.values()) < 0.1 * MIN_SPREAD_M:
                hint = (
                    f"; no dimension spans {0.1 * MIN_SPREAD_M * 1e3:g} mm: if the device did "
                    "move, check the positions' unit (metres read as millimetres are 1000 "
                    "times too small)"
                )
            else:
                hint = f"; record a movement that covers {name}"
            raise CharacterizationError(
                f"the recording does not explore {name}: it spans {span * 1e3:.2f} mm "
                f"(< {MIN_SPREAD_M * 1e3:.0f} mm){hint}"
            )


@functools.cache
def _device_physics() -> Any:
    from rehab_gym.device.physics import DevicePhysics

    return DevicePhysics()


def outside_workspace(positions: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether each tip position (x, y, z; m; device frame) lies outside the device's
    workspace: no posture of the elbow-up arm within the model's joint ranges puts the
    tip there (beyond the links' reach, or behind a joint stop)."""
    physics = _device_physics()
    q = physics.kinematics.inverse(np.asarray(positions, dtype=float), check=False)
    reached = np.isfinite(q[:, 0]) & physics.within_limits(np.nan_to_num(q))
    return ~reached


def workspace_warning(recording: Recording) -> str | None:
    """The warning for a recording most of whose tip positions lie outside the device's
    workspace (:data:`OUTSIDE_WORKSPACE_WARN`), or ``None``."""
    p = recording.tip_position_m
    out = outside_workspace(p)
    fraction = float(np.mean(out))
    if fraction <= OUTSIDE_WORKSPACE_WARN:
        return None
    median = ", ".join(f"{1e3 * v:+.0f}" for v in np.median(p, axis=0))
    return (
        f"{fraction:.0%} of the tip positions lie outside the device's workspace (no "
        f"posture within its joint ranges reaches them; median (x, y, z) = ({median}) mm): "
        "check the positions' frame and origin (the device frame's origin is the SDK's, "
        "0.170 m in front of and 0.025 m below the device's shoulder; --frame for an XDF "
        "session)"
    )


def _boundary_faces(c: Characterization) -> list[str]:
    span = c.box_upper - c.box_lower
    p = c.minimum.point
    faces = []
    for j, name in enumerate(c.variables):
        if p[j] - c.box_lower[j] <= 1e-9 * span[j]:
            faces.append(f"{name} = min {c.box_lower[j] * 1e3:+.1f} mm")
        elif c.box_upper[j] - p[j] <= 1e-9 * span[j]:
            faces.append(f"{name} = max {c.box_upper[j] * 1e3:+.1f} mm")
    return faces


def characterize(
    recording: Recording,
    degree: int | tuple[int, ...] = 2,
    dims: str = "xzy",
    ts: float = DEFAULT_TS_SAMPLES,
    *,
    warmup: int | None = None,
    restart_gap_s: float | None = None,
) -> Characterization:
    """Run the paper's offline workflow on ``recording`` (see the module docstring).

    Args:
        recording: the session (positions + 8 raw EMG channels).
        degree: degree per dimension (an int for all, or one per fitted variable).
        dims: ``"xzy"`` (3-D, eq. 38) or ``"xz"`` (2-D, eq. 36).
        ts: kernel time constant Ts in EMG samples.
        warmup: rows to drop at the start of every filter run; default
            ``ceil(WARMUP_TS * ts)``.
        restart_gap_s: EMG gaps longer than this (s) restart the filter; default
            :data:`GAP_RESTART_TS` x ``ts`` samples.

    Returns:
        The :class:`Characterization`.

    Raises:
        CharacterizationError: bad arguments, EMG and device streams that do not overlap
            in time, fewer rows left than coefficients (the message says how many were
            left and where the others went), a fitted dimension with no spread, or
            constant N_EMG (every channel flat).
    """
    if dims not in DIMS:
        raise CharacterizationError(f"dims must be one of {sorted(DIMS)}, got {dims!r}")
    rows = training_rows(recording, ts, warmup=warmup, restart_gap_s=restart_gap_s)
    flat = rows.use.flat_channels
    if len(flat) == recording.emg_raw.shape[1]:
        values = sorted({plain(v) for v in recording.emg_raw[0]})
        raise CharacterizationError(
            f"N_EMG is constant: every EMG channel is flat (every sample "
            f"{' or '.join(values)}): the EMG channels carry no signal to fit; check the "
            "electrodes and the EMG stream"
        )
    notes = []
    if flat:
        notes.append(flat_channel_warning(recording.emg_raw, flat))
    frame = workspace_warning(recording)
    if frame is not None:
        notes.append(frame)
    result = characterize_matrix(
        rows.mc,
        degree,
        dims,
        rate_hz=recording.emg_rate_hz,
        ts=ts,
        warmup=rows.warmup,
        emg_samples=rows.use.emg_samples,
        n_emg_unit=recording.emg_unit,
        data_use=rows.use,
    )
    return replace(result, warnings=(*notes, *result.warnings))


def characterize_matrix(
    mc: NDArray[np.float64],
    degree: int | tuple[int, ...] = 2,
    dims: str = "xzy",
    *,
    rate_hz: float,
    ts: float = DEFAULT_TS_SAMPLES,
    warmup: int = 0,
    emg_samples: int | None = None,
    n_emg_unit: str = "counts",
    data_use: DataUse | None = None,
) -> Characterization:
    """The workflow from the training matrix ``MC = [x, z, y, N_EMG]`` (eq. 37) on.

    ``rate_hz`` is the rows' sample rate (it sets the cross-validation blocks). Used by
    :func:`characterize` (which passes ``data_use``, the rows' accounting) and by
    policies that collect ``MC`` rows during a session.
    """
    if dims not in DIMS:
        raise CharacterizationError(f"dims must be one of {sorted(DIMS)}, got {dims!r}")
    names = DIMS[dims]
    mc = np.asarray(mc, dtype=float)
    if mc.ndim != 2 or mc.shape[1] != 4:
        raise CharacterizationError(f"MC must have 4 columns (x, z, y, N_EMG), got {mc.shape}")
    x, n_emg = mc[:, : len(names)], mc[:, 3]
    n_coef = 0  # unknown until the degrees are checked
    try:
        n_coef = math.prod(d + 1 for d in normalize_degrees(degree, len(names)))
        if x.shape[0] >= n_coef:
            _check_spread(x, names, x.shape[0] / rate_hz)
            if np.ptp(n_emg) == 0.0:
                raise CharacterizationError(
                    f"N_EMG is constant ({n_emg[0]:g}): the EMG channels carry no signal to fit"
                )
        poly = fit_nested_polynomial(x, n_emg, degree, names)
    except CharacterizationError:
        raise
    except ValueError as err:
        if data_use is not None and x.shape[0] < n_coef:
            raise CharacterizationError(
                f"too little left to fit: {data_use.describe()}; {err}"
            ) from None
        if data_use is not None:
            origin = f" ({data_use.describe()})"
        elif emg_samples is not None:
            origin = f" ({emg_samples} EMG samples less {warmup} of filter warm-up)"
        else:
            origin = ""
        raise CharacterizationError(
            f"cannot fit the polynomial to {x.shape[0]} training rows{origin}: {err}"
        ) from None
    notes: list[str] = []
    try:
        order = _cv_order(x.shape[0], rate_hz)
        cv, tested = interpolated_cv_r2(x[order], n_emg[order], degree, CV_FOLDS)
        if tested < CV_MIN_TESTED:
            notes.append(
                f"cross-validation could score only {tested:.0%} of the rows inside the "
                f"other folds' range (< {CV_MIN_TESTED:.0%}); fit quality unknown"
            )
            cv = float("nan")
    except ValueError as err:
        cv, tested = float("nan"), 0.0
        notes.append(f"cross-validation failed ({err}); fit quality unknown")
    lo, hi = x.min(axis=0), x.max(axis=0)
    search = search_critical_points(poly, lo, hi)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "critical-point search not proved complete")
        minimum = find_minimum(poly, lo, hi)
    named = minimum.named()
    height = named["y"] if "y" in named else float(np.mean(mc[:, 2]))
    center = (named["x"], height, named["z"])
    result = Characterization(
        dims=dims,
        variables=names,
        degrees=poly.degrees,
        ts=float(ts),
        warmup=warmup,
        emg_samples=int(mc.shape[0] + warmup) if emg_samples is None else emg_samples,
        emg_rate_hz=float(rate_hz),
        n_emg_unit=n_emg_unit,
        training=mc,
        polynomial=poly,
        cv_r2=float(cv),
        cv_tested_fraction=float(tested),
        box_lower=lo,
        box_upper=hi,
        critical_points=search.points,
        search_complete=search.complete,
        minimum=minimum,
        nearest_sample_m=float(np.min(np.linalg.norm(x - minimum.point, axis=1))),
        circle_height_m=float(height),
        circle=adapt_circle(center),
        circle_improved=adapt_circle_largest_fit(center),
        warnings=(),
        data_use=data_use,
    )
    return replace(result, warnings=tuple(notes + _assess(result)))


def _assess(c: Characterization) -> list[str]:
    """The plain-language warnings of a characterisation."""
    out = []
    use = c.data_use
    if use is not None and use.gap_loss_rows > GAP_LOSS_WARN * use.emg_samples:
        out.append(
            f"gaps cost {use.gap_loss_rows / use.emg_samples:.0%} of the EMG samples: "
            f"{use.segments - 1} filter restarts after EMG gaps dropped "
            f"{use.restart_warmup_rows} warm-up rows (EMG: {use.emg_gaps.describe()}), "
            f"{use.no_position_rows} rows had no device position "
            f"(device: {use.device_gaps.describe()}), "
            f"{use.saturated_rows} rows had a saturated channel"
        )
    report = c.polynomial.fit_report
    assert report is not None
    if c.cv_r2 < POOR_FIT_CV_R2:
        out.append(
            f"poor fit: cross-validated R² = {c.cv_r2:.3f} < {POOR_FIT_CV_R2} (training R² "
            f"{report.r2:.3f}); the polynomial explains little of N_EMG, its minimum is "
            "unreliable"
        )
    if report.condition_number > ILL_CONDITIONED:
        out.append(
            f"ill-conditioned fit (condition number {report.condition_number:.3g} > "
            f"{ILL_CONDITIONED:g}): the samples barely determine some coefficients"
        )
    if not c.search_complete:
        out.append(
            "the critical-point search could not prove its list complete (degenerate or "
            "non-isolated critical points)"
        )
    if not c.minimum.interior:
        out.append(
            "no interior minimum in the explored box: the least-effort point is the "
            "box-constrained minimum"
        )
    if c.nearest_sample_m > EXTRAPOLATION_M:
        out.append(
            f"the least-effort point is {c.nearest_sample_m * 1e3:.0f} mm from the nearest "
            f"recorded position (> {EXTRAPOLATION_M * 1e3:.0f} mm): the polynomial is "
            "extrapolating there"
        )
    if c.minimum.value < 0:
        out.append(
            f"the polynomial predicts a negative N_EMG ({c.minimum.value:.4g} {c.n_emg_unit}) "
            "at the least-effort point, which no EMG can give: an artefact of the fit"
        )
    faces = _boundary_faces(c)
    if faces:
        out.append(
            f"the least-effort point lies on the explored box's boundary ({', '.join(faces)}): "
            "effort may keep falling outside the explored region"
        )
    return out
