"""The device's MuJoCo model and its read-outs (no control, no reward).

:class:`DevicePhysics` owns an ``MjModel``/``MjData`` pair and translates between
MuJoCo's joint coordinates (``q1``, ``q2``, ``elbow_rel``) and the device's
coordinates ``q = (q1, q2, q3)`` with ``q3 = q2 + elbow_rel`` (see
``assets/dhgt.xml``). The map is linear, ``q = T q_mj``; a device torque ``tau``
becomes the generalised force ``T^T tau``, which is exactly what motor 3 acting on
the ``q3`` tendon produces.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_gym import paper
from rehab_gym.device.kinematics import DeviceKinematics

Array = NDArray[np.float64]

JOINTS = ("q1", "q2", "elbow_rel")
MOTORS = ("m1", "m2", "m3")
#: device coordinates from MuJoCo joint coordinates: q = T @ q_mj
T_DEVICE_FROM_MJ = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
T_MJ_FROM_DEVICE = np.linalg.inv(T_DEVICE_FROM_MJ)

#: peak and continuous motor torques (N m): the paper's tip forces at a 0.135 m lever
PEAK_TORQUE_NM = paper.PEAK_FORCE_N * paper.LINK_LENGTHS_M[0]
CONTINUOUS_TORQUE_NM = paper.CONTINUOUS_FORCE_N * paper.LINK_LENGTHS_M[0]


def device_xml_path() -> Path:
    """Path of the device's MJCF file inside the installed package."""
    return Path(str(resources.files("rehab_gym").joinpath("device/assets/dhgt.xml")))


def gravity_at(params: tuple[float, ...], q2: Any, q3: Any) -> tuple[Any, Any]:
    """``(G2, G3)`` of :class:`GravityModel` at ``q2``, ``q3`` (floats or arrays).

    ``params`` is :attr:`GravityModel.params`. The one form of the formula: the model's
    array form and the compiled session loop (which compiles this function) both use it.
    """
    g, m_u, c_u, b_u, m_f, l1, c_f, b_f = params
    g2 = g * (m_u * (c_u * np.cos(q2) - b_u * np.sin(q2)) + m_f * l1 * np.cos(q2))
    g3 = g * m_f * (c_f * np.cos(q3) - b_f * np.sin(q3))
    return g2, g3


@dataclass(frozen=True)
class GravityModel:
    """The device's gravity vector ``G(q)`` in device coordinates (N m).

    Built from the MuJoCo model's own masses and centres of mass, so it is the model's
    gravity vector, not a separate guess. ``m_u`` and ``m_f`` are the masses carried by
    the upper arm and by the forearm (with gimbal and stylus); ``(b, c)`` are the centre
    of mass offsets along the link frame's y and z axes at ``q = 0``.
    """

    m_u: float
    b_u: float
    c_u: float
    m_f: float
    b_f: float
    c_f: float
    l1: float
    g: float

    def __call__(self, q: ArrayLike) -> Array:
        q = np.asarray(q, dtype=float)
        g2, g3 = gravity_at(self.params, q[..., 1], q[..., 2])
        return np.stack([np.zeros_like(g2), g2, g3], axis=-1)

    @property
    def params(self) -> tuple[float, ...]:
        """``(g, m_u, c_u, b_u, m_f, l1, c_f, b_f)``, as :func:`gravity_at` takes them."""
        return (self.g, self.m_u, self.c_u, self.b_u, self.m_f, self.l1, self.c_f, self.b_f)

    def at(self, q2: float, q3: float) -> tuple[float, float]:
        """``(G2, G3)`` at one configuration, in plain floats (``G1`` is zero)."""
        g2, g3 = gravity_at(self.params, q2, q3)
        return float(g2), float(g3)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> GravityModel:
        """Read masses and centres of mass from ``model`` at ``q = 0`` (links along the axes)."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        upper = model.body("upper_arm").id
        fore = model.body("forearm").id

        def subtree(root: int) -> tuple[float, Array]:
            mass = float(model.body_subtreemass[root])
            return mass, data.subtree_com[root].copy()

        m_all_u, com_all_u = subtree(upper)
        m_f, com_f = subtree(fore)
        # the upper arm's own mass is its subtree less the forearm's subtree
        m_u = m_all_u - m_f
        com_u = (m_all_u * com_all_u - m_f * com_f) / m_u
        off_u = com_u - data.xpos[upper]
        off_f = com_f - data.xpos[fore]
        gravity = -float(model.opt.gravity[1])
        l1 = float(np.linalg.norm(data.xpos[fore] - data.xpos[upper]))
        return cls(
            m_u,
            float(off_u[1]),
            float(off_u[2]),
            m_f,
            float(off_f[1]),
            float(off_f[2]),
            l1,
            gravity,
        )


class DevicePhysics:
    """The device's MuJoCo model, state read-outs and torque input (device coordinates)."""

    def __init__(
        self, model: mujoco.MjModel | None = None, data: mujoco.MjData | None = None
    ) -> None:
        self.model = (
            model if model is not None else mujoco.MjModel.from_xml_path(str(device_xml_path()))
        )
        self.data = data if data is not None else mujoco.MjData(self.model)
        self.kinematics = DeviceKinematics()
        self.gravity = GravityModel.from_model(self.model)
        self._qadr = np.array([self.model.joint(j).qposadr[0] for j in JOINTS])
        self._dadr = np.array([self.model.joint(j).dofadr[0] for j in JOINTS])
        self._act = np.array([self.model.actuator(a).id for a in MOTORS])
        self._tip = self.model.site("tip").id
        # the motors' peak torque; ctrlrange keeps it also where the motors are PD+G servos
        self.torque_limit = self.model.actuator_ctrlrange[self._act, 1].copy()
        #: MuJoCo joint ranges (rad) of q1, q2 and elbow_rel = q3 - q2, shape (3, 2)
        self.joint_range = self.model.jnt_range[[self.model.joint(j).id for j in JOINTS]].copy()
        self.dt = float(self.model.opt.timestep)

    # -- state ------------------------------------------------------------------
    def reset(self, q: ArrayLike | None = None) -> None:
        """Put the device at rest at joint coordinates ``q`` (default: home, the origin)."""
        mujoco.mj_resetData(self.model, self.data)
        q = self.kinematics.home if q is None else np.asarray(q, dtype=float)
        self.data.qpos[self._qadr] = T_MJ_FROM_DEVICE @ q
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def q(self) -> Array:
        """Device joint coordinates ``(q1, q2, q3)`` (rad)."""
        return T_DEVICE_FROM_MJ @ self.data.qpos[self._qadr]

    @property
    def qdot(self) -> Array:
        """Device joint velocities (rad/s)."""
        return T_DEVICE_FROM_MJ @ self.data.qvel[self._dadr]

    @property
    def tip_velocity(self) -> Array:
        """Tip velocity ``J(q) qdot`` (m/s) from the device's joint state."""
        return self.kinematics.jacobian(self.q) @ self.qdot

    @property
    def tip_position(self) -> Array:
        """Tip site position ``(x, y, z)`` from MuJoCo (m)."""
        return self.data.site_xpos[self._tip].copy()

    def within_limits(self, q: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Whether device coordinates ``q`` (shape ``(..., 3)``) respect the joint ranges."""
        q_mj = np.asarray(q, dtype=float) @ T_MJ_FROM_DEVICE.T
        lo, hi = self.joint_range[:, 0] + margin, self.joint_range[:, 1] - margin
        return np.all((q_mj >= lo) & (q_mj <= hi), axis=-1)

    def bias_torque(self) -> Array:
        """MuJoCo's bias force (Coriolis, centrifugal, gravity) in device coordinates."""
        # tau_mj = T^T tau_dev  =>  tau_dev = T^{-T} tau_mj
        return np.linalg.solve(T_DEVICE_FROM_MJ.T, self.data.qfrc_bias[self._dadr])

    # -- input ------------------------------------------------------------------
    def set_torque(self, tau: ArrayLike) -> None:
        """Command motor torques ``tau`` (N m, device coordinates); MuJoCo clamps to limits.

        Only for the plain motors; a scene whose motors are PD+G servos
        (:func:`rehab_gym.scene.make_pdg_servos`) takes servo references instead.
        """
        if np.any(self.model.actuator_biastype[self._act] != mujoco.mjtBias.mjBIAS_NONE):
            raise RuntimeError("the motors are PD+G servos here: set their references, not torques")
        self.data.ctrl[self._act] = tau

    def step(self, nstep: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep)
