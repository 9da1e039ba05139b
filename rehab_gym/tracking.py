"""Simulate the free device tracking a desired trajectory under PD+G, and score it.

The control law is recomputed at every 1 ms physics step from the measured state and
the desired joint state obtained by inverse kinematics of the desired Cartesian
trajectory (``q_d = IK(x_d)``, ``qdot_d = J(q_d)^{-1} xdot_d``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.device.controller import PDGController
from rehab_gym.device.physics import CONTINUOUS_TORQUE_NM, DevicePhysics
from rehab_gym.trajectories import Trajectory

Array = NDArray[np.float64]

#: the paper's Table 1 gains for each of our trajectory names
GAINS_FOR_TRAJECTORY = {name: name for name in paper.TRAJECTORY_NAMES}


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
        }


def track(
    trajectory: Trajectory,
    duration: float | None = None,
    gains: paper.PDGains | None = None,
    physics: DevicePhysics | None = None,
) -> TrackingResult:
    """Run PD+G tracking of ``trajectory`` from the home position at rest.

    Args:
        trajectory: the desired trajectory.
        duration: simulated time (s); defaults to the trajectory's own duration.
        gains: PD gains; default Table 1's for the trajectory (circle gains otherwise).
        physics: the device model; a fresh default one if omitted.

    Raises:
        ValueError: for a non-positive duration.
        rehab_gym.device.kinematics.UnreachableError: if the trajectory leaves the reach.
    """
    physics = physics or DevicePhysics()
    duration = trajectory.duration if duration is None else float(duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    if gains is None:
        gains = paper.pdg_gains(GAINS_FOR_TRAJECTORY.get(trajectory.name, "circle"))
    ctrl = PDGController(gains, physics.gravity, tuple(physics.torque_limit))
    kin = physics.kinematics
    dt = physics.dt
    n = round(duration / dt)
    t = np.arange(n) * dt
    des = trajectory(t)
    q_des = kin.inverse(des.position)
    qdot_des = kin.joint_velocity(q_des, des.velocity)

    physics.reset()
    q_log = np.empty((n, 3))
    p_log = np.empty((n, 3))
    cmd_log = np.empty((n, 3))
    for k in range(n):
        q, qdot = physics.q, physics.qdot
        cmd = ctrl.command(q, qdot, q_des[k], qdot_des[k])
        physics.set_torque(cmd)
        q_log[k], p_log[k], cmd_log[k] = q, physics.tip_position, cmd
        physics.step()
    tau, sat = ctrl.saturate(cmd_log)
    force = kin.tip_force(q_log, tau)
    return TrackingResult(
        trajectory=trajectory.name,
        time=t,
        desired=des.position,
        position=p_log,
        q=q_log,
        q_desired=q_des,
        torque_command=cmd_log,
        torque=tau,
        force=force,
        saturated=sat,
        desired_outside_limits=~physics.within_limits(q_des),
    )
