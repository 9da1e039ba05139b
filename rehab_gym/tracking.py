"""Simulate the device (alone or held by a patient) tracking a trajectory under PD+G.

The control law is recomputed at every 1 ms physics step from the measured state and
the desired joint state obtained by inverse kinematics of the desired Cartesian
trajectory (``q_d = IK(x_d)``, ``qdot_d = J(q_d)^{-1} xdot_d``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.device.physics import CONTINUOUS_TORQUE_NM
from rehab_gym.physiology.muscles import effort_truth
from rehab_gym.physiology.patient import Patient
from rehab_gym.session import CoupledSession, SessionLog
from rehab_gym.trajectories import Trajectory

Array = NDArray[np.float64]


@dataclass
class TrackingResult:
    """Time series of one tracking run (device frame, SI units)."""

    trajectory: str
    time: Array  # (n,) s
    desired: Array  # (n, 3) m
    position: Array  # (n, 3) m, MuJoCo's tip site
    q: Array  # (n, 3) rad
    q_desired: Array  # (n, 3) rad
    torque_command: Array  # (n, 3) N m, eq. (24) before saturation
    torque: Array  # (n, 3) N m, applied
    force: Array  # (n, 3) N, F = J^{-T} tau (eq. 26) of the applied torque
    saturated: NDArray[np.bool_]  # (n, 3)
    desired_outside_limits: NDArray[np.bool_]  # (n,)
    patient_id: str | None = None
    #: with a patient: ``activation`` (m, 8), ``n_emg`` (m,), ``tick_time`` (m,) at 200 Hz
    patient_series: dict[str, Array] = field(default_factory=dict)

    @property
    def error(self) -> Array:
        return self.position - self.desired

    def metrics(self, settle_time: float = 1.0) -> dict[str, float | dict[str, float]]:
        """Scores after ``settle_time`` (s): the initial transient from home is excluded."""
        keep = self.time >= settle_time
        if not np.any(keep):
            raise ValueError(f"settle time {settle_time} s is longer than the run")
        err = self.error[keep] * 1e3
        fmag = np.linalg.norm(self.force[keep], axis=1)
        rmse_axes = np.sqrt(np.mean(err**2, axis=0))
        return {
            "trajectory": self.trajectory,
            "duration_s": float(self.time[-1] - self.time[0] + (self.time[1] - self.time[0])),
            "settle_time_s": float(settle_time),
            "rmse_mm": {
                "x": float(rmse_axes[0]),
                "y": float(rmse_axes[1]),
                "z": float(rmse_axes[2]),
                "total": float(np.sqrt(np.mean(np.sum(err**2, axis=1)))),
            },
            "max_error_mm": float(np.max(np.linalg.norm(err, axis=1))),
            "peak_force_n": float(np.max(fmag)),
            "rms_force_n": float(np.sqrt(np.mean(fmag**2))),
            "peak_torque_nm": float(np.max(np.abs(self.torque[keep]))),
            "saturation_fraction": float(np.mean(np.any(self.saturated[keep], axis=1))),
            "saturation_fraction_all": float(np.mean(np.any(self.saturated, axis=1))),
            "above_continuous_fraction": float(
                np.mean(np.any(np.abs(self.torque[keep]) > CONTINUOUS_TORQUE_NM, axis=1))
            ),
            "desired_outside_joint_limits_fraction": float(np.mean(self.desired_outside_limits)),
            **self._patient_metrics(settle_time),
        }

    def _patient_metrics(self, settle_time: float) -> dict[str, float | str]:
        if self.patient_id is None:
            return {}
        ps = self.patient_series
        keep = ps["tick_time"] >= settle_time
        act = ps["activation"][keep]
        return {
            "patient": self.patient_id,
            "effort_truth": effort_truth(act),
            "mean_activation": float(np.mean(act)),
            "n_emg_mean": float(np.mean(ps["n_emg"][keep])),
        }


def track(
    trajectory: Trajectory,
    duration: float | None = None,
    gains: paper.PDGains | None = None,
    patient: Patient | None = None,
    seed: int = 0,
) -> TrackingResult:
    """Run PD+G tracking of ``trajectory`` from the home position at rest.

    Args:
        trajectory: the desired trajectory.
        duration: simulated time (s), rounded to 5 ms ticks; default: the trajectory's.
        gains: PD gains; default Table 1's for the trajectory (circle gains otherwise).
        patient: a patient holding the stylus, or ``None`` for the free device.
        seed: seeds the episode's generator (the patient's motor noise and EMG).

    Raises:
        ValueError: for a non-positive duration.
        rehab_gym.device.kinematics.UnreachableError: if the trajectory leaves the reach.
    """
    duration = trajectory.duration if duration is None else float(duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    if gains is None:
        gains = paper.gains_for(trajectory.name)
    session = CoupledSession(patient, np.random.default_rng(seed), gains=gains)
    n_ticks = max(1, round(duration / session.tick))
    log = SessionLog()
    session.run(trajectory, n_ticks, log)
    a = log.arrays()
    kin = session.device.kinematics
    extra = {}
    if patient is not None:
        extra = {"activation": a["activation"], "n_emg": a["n_emg"], "tick_time": a["tick_time"]}
    return TrackingResult(
        trajectory=trajectory.name,
        time=a["time"],
        desired=a["desired"],
        position=a["tip"],
        q=a["q"],
        q_desired=a["q_desired"],
        torque_command=a["torque_command"],
        torque=a["torque"],
        force=kin.tip_force(a["q"], a["torque"]),
        saturated=a["saturated"],
        desired_outside_limits=~session.device.within_limits(a["q_desired"]),
        patient_id=None if patient is None else patient.patient_id,
        patient_series=extra,
    )
