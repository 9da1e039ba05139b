"""What one stretch of a session did, in the few numbers a decision is scored on.

:meth:`rehab_gym.session.CoupledSession.run_interval` returns an
:class:`IntervalSummary`: compiled, from sums the compiled interval accumulates
(:mod:`rehab_gym.compiled.interval`), or, in the reference form, from the session's
full log by :meth:`IntervalSummary.from_log`. The tests check that both agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rehab_gym.device.kinematics import DeviceKinematics
from rehab_gym.geometry import Box
from rehab_gym.physiology.muscles import effort_truth

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IntervalSummary:
    """One stretch of a session (1 kHz steps and 200 Hz ticks), summarised.

    Attributes:
        steps: physics steps (1 kHz).
        ticks: patient-control and EMG ticks recorded (200 Hz; none without a patient).
        tracking_rmse_m: RMS distance of the tip (MuJoCo's site) from the desired point.
        tracking_rmse_xyz_m: the same per axis ``(x, y, z)``.
        outside_fraction: fraction of steps with the desired point outside ``box``.
        saturation_fraction: fraction of steps where eq. (24) exceeds a motor limit.
        peak_force_n: largest tip force ``|J^-T tau|`` of the applied torque (eq. 26).
        n_emg_mean: mean N_EMG (eq. 33) of the filtered channels, in filtered counts.
        emg_mean: mean of each filtered channel (eq. 2-4), shape (8,).
        effort_truth: mean squared muscle activation (ground truth, evaluation only).
        last_desired: the desired point at the last step, shape (3,).
        tip_velocity: the tip's velocity ``J(q) qdot`` at the end, shape (3,).
        finite_state: whether MuJoCo's positions and velocities are finite at the end.
        emg_samples: EMG samples the means are over (``ticks`` unless packets were lost:
            :mod:`rehab_gym.faults`; with none, the EMG means are NaN).
    """

    steps: int
    ticks: int
    tracking_rmse_m: float
    tracking_rmse_xyz_m: tuple[float, float, float]
    outside_fraction: float
    saturation_fraction: float
    peak_force_n: float
    n_emg_mean: float
    emg_mean: Array
    effort_truth: float
    last_desired: Array
    tip_velocity: Array
    finite_state: bool
    emg_samples: int = -1

    def __post_init__(self) -> None:
        if self.emg_samples < 0:  # not given: every tick's sample
            object.__setattr__(self, "emg_samples", self.ticks)

    @classmethod
    def empty(cls, n_channels: int = 8) -> IntervalSummary:
        """The summary of a stretch that did not run (every figure zero)."""
        return cls(
            0, 0, 0.0, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0, np.zeros(n_channels), 0.0,
            np.zeros(3), np.zeros(3), True,
        )  # fmt: skip

    @classmethod
    def from_log(
        cls,
        arrays: dict[str, NDArray],
        box: Box,
        kinematics: DeviceKinematics,
        tip_velocity: Array,
        finite_state: bool,
    ) -> IntervalSummary:
        """The reference: from :meth:`rehab_gym.session.SessionLog.arrays` of the stretch,
        the tip's velocity at its end and whether the state is finite there."""
        if len(arrays["time"]) == 0:
            return cls.empty(arrays["emg_filtered"].shape[1])
        diff = arrays["tip"] - arrays["desired"]
        err = np.linalg.norm(diff, axis=1)
        force = kinematics.tip_force(arrays["q"], arrays["torque"])
        ticks = len(arrays["n_emg"])
        got = arrays["emg_received"]
        filtered, n_emg = arrays["emg_filtered"][got], arrays["n_emg"][got]
        samples = int(got.sum())

        def mean(a: NDArray) -> NDArray:  # over the packets that arrived (NaN if none did)
            return np.mean(a, axis=0) if samples else np.full(a.shape[1:], np.nan)

        return cls(
            steps=len(arrays["time"]),
            ticks=ticks,
            tracking_rmse_m=float(np.sqrt(np.mean(err**2))),
            tracking_rmse_xyz_m=tuple(float(v) for v in np.sqrt(np.mean(diff**2, axis=0))),  # type: ignore[arg-type]
            outside_fraction=float(np.mean(~box.contains(arrays["desired"]))),
            saturation_fraction=float(arrays["saturated"].any(axis=1).mean()),
            peak_force_n=float(np.max(np.linalg.norm(np.nan_to_num(force), axis=1))),
            n_emg_mean=float(mean(n_emg)) if ticks else 0.0,
            emg_mean=mean(filtered) if ticks else np.zeros(filtered.shape[1]),
            effort_truth=effort_truth(arrays["activation"]) if ticks else 0.0,
            last_desired=arrays["desired"][-1].copy(),
            tip_velocity=np.array(tip_velocity, dtype=float),
            finite_state=bool(finite_state),
            emg_samples=samples,
        )

    @classmethod
    def from_sums(
        cls, sums: Array, emg_sum: Array, steps: int, ticks: int, muscles: int,
        last_desired: Array, tip_velocity: Array, finite_state: bool,
    ) -> IntervalSummary:  # fmt: skip
        """From the sums of :func:`rehab_gym.compiled.interval.finish_interval`."""
        sq_x, sq_y, sq_z, outside, saturated, peak, n_emg, sq_act, samples = sums.tolist()
        per_tick = 1.0 / ticks if ticks else 0.0
        if not ticks:
            per_sample = 0.0
        elif samples == ticks:
            per_sample = per_tick
        else:  # packets lost: the means over those that arrived (NaN if none did)
            per_sample = 1.0 / samples if samples else math.nan
        return cls(
            steps=steps,
            ticks=ticks,
            tracking_rmse_m=math.sqrt((sq_x + sq_y + sq_z) / steps),
            tracking_rmse_xyz_m=(
                math.sqrt(sq_x / steps),
                math.sqrt(sq_y / steps),
                math.sqrt(sq_z / steps),
            ),
            outside_fraction=outside / steps,
            saturation_fraction=saturated / steps,
            peak_force_n=peak,
            n_emg_mean=n_emg * per_sample,
            emg_mean=emg_sum * per_sample,
            effort_truth=sq_act * per_tick / muscles if muscles else 0.0,
            last_desired=last_desired.copy(),
            tip_velocity=tip_velocity.copy(),
            finite_state=finite_state,
            emg_samples=round(samples) if ticks else 0,
        )
