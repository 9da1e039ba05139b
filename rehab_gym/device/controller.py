"""The paper's joint-space PD+G controller (eq. 24) with actuator saturation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_gym.device.physics import GravityModel
from rehab_gym.paper import PDGains

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PDGController:
    """``tau = -Kp (q - q_d) - Kd (qdot - qdot_d) + G(q)``, clipped to the torque limits.

    Args:
        gains: Table 1 gains (``Kp`` N m/rad, ``Kd`` N m s/rad) per device joint.
        gravity: the device model's own gravity vector ``G(q)``.
        torque_limit: peak motor torque per joint (N m); commands beyond it saturate.
    """

    gains: PDGains
    gravity: GravityModel
    torque_limit: tuple[float, float, float]

    def command(
        self,
        q: ArrayLike,
        qdot: ArrayLike,
        q_des: ArrayLike,
        qdot_des: ArrayLike,
        gravity: Array | None = None,
    ) -> Array:
        """The unsaturated eq. (24) torque (N m); ``gravity``: ``G(q)`` if already known."""
        q = np.asarray(q, dtype=float)
        err = q - np.asarray(q_des, dtype=float)
        derr = np.asarray(qdot, dtype=float) - np.asarray(qdot_des, dtype=float)
        g = self.gravity(q) if gravity is None else gravity
        return -self.gains.kp_array * err - self.gains.kd_array * derr + g

    def saturate(self, tau: ArrayLike) -> tuple[Array, NDArray[np.bool_]]:
        """Clip ``tau`` to the limits; also return which joints saturated."""
        tau = np.asarray(tau, dtype=float)
        lim = np.asarray(self.torque_limit, dtype=float)
        return np.clip(tau, -lim, lim), np.abs(tau) > lim
