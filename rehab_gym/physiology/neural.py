"""The cooperative patient's motor control: delayed feedback, inverse dynamics, muscles.

Every 5 ms (200 Hz) the patient chooses muscle excitations to follow the guided target
(the device's desired tip position, which the patient feels and sees):

1. Target joint motion: the arm's inverse kinematics of the target at ``t`` and at
   ``t - delay`` (positions, and velocities/accelerations by central differences).
2. Desired joint acceleration: feedforward of the target plus a PD correction of the
   error the patient perceives, which is ``delay`` old::

       qdd = qdd_target(t) + w^2 (q_target(t-d) - q(t-d)) + 2 z w (qd_target(t-d) - qd(t-d))

   with ``w = 2 pi * stiffness_hz`` and ``z = damping_ratio`` (human-like, limited gains).
3. Joint torques by MuJoCo's inverse dynamics (``mj_inverse``) of the arm alone.
4. Muscle activations by static optimisation (minimum squared activation, see
   :mod:`rehab_gym.physiology.static_optimization`) with the muscles'
   force-length-velocity gains and passive forces at the planned state, from MuJoCo's
   own muscle model.
5. Co-contraction is added, signal-dependent motor noise multiplies each activation,
   and the excitation that brings MuJoCo's activation dynamics to it in one period is sent.

The patient does not know the robot's force; it acts as a disturbance the feedback
corrects.
"""

from __future__ import annotations

from collections import deque

import mujoco
import numpy as np
from numpy.typing import NDArray

from rehab_gym.physiology.arm import ArmKinematics
from rehab_gym.physiology.muscles import ACTIVATION_TIME_CONSTANTS, MUSCLES
from rehab_gym.physiology.patient import Patient
from rehab_gym.physiology.static_optimization import min_activation
from rehab_gym.scene import SceneIndex, build_arm_model
from rehab_gym.trajectories import Trajectory

Array = NDArray[np.float64]

#: finite-difference step (s) for target velocities and accelerations
FD_STEP = 0.002
#: how far ahead (s) the feedforward plans: one control period plus the activation rise time
FEEDFORWARD_LEAD_S = 0.01


class PatientController:
    """Chooses the muscles' excitations every control period (see module docstring)."""

    def __init__(
        self,
        patient: Patient,
        model: mujoco.MjModel,
        index: SceneIndex,
        rng: np.random.Generator,
        period: float = 0.005,
    ) -> None:
        self.patient = patient
        self.model = model
        self.index = index
        self.rng = rng
        self.period = period
        self.kin = ArmKinematics.for_patient(patient)
        self.arm_model = build_arm_model(patient)
        self.arm_data = mujoco.MjData(self.arm_model)
        # tendon coefficients: qfrc_arm = C^T f  (C: muscles x joints)
        self.coef = -np.array([m.moment_arms for m in MUSCLES])
        self.delay_ticks = round(patient.feedback_delay_s / period)
        self.omega = 2 * np.pi * patient.stiffness_hz
        #: the feedforward plans for the end of the coming period plus the activation lag
        self.lead = FEEDFORWARD_LEAD_S
        self._act_ids = index.muscles
        self._history: deque[tuple[Array, Array]] = deque(maxlen=self.delay_ticks + 1)
        self.last_torque = np.zeros(3)
        self.last_activation_target = np.zeros(len(MUSCLES))
        self._multipliers = np.zeros(3)  # static optimisation's warm start

    def reset(self, data: mujoco.MjData) -> None:
        self._history.clear()
        self.last_torque[:] = 0.0
        self.last_activation_target[:] = 0.0
        self._multipliers[:] = 0.0
        self._remember(data)

    def _remember(self, data: mujoco.MjData) -> None:
        q = data.qpos[self.index.arm_qpos].copy()
        qd = data.qvel[self.index.arm_dof].copy()
        self._history.append((q, qd))

    def _target_joints(
        self, trajectory: Trajectory, t: float, t_past: float
    ) -> tuple[Array, Array, Array, Array, Array]:
        """Target joint position/velocity/acceleration at ``t``, position/velocity at ``t_past``.

        One trajectory evaluation and one inverse kinematics for the six times needed;
        derivatives by central differences of step :data:`FD_STEP`.
        """
        h = FD_STEP
        times = np.array([t - h, t, t + h, t_past - h, t_past, t_past + h])
        q = self.kin.inverse(trajectory(times).position)
        qd = (q[2] - q[0]) / (2 * h)
        qdd = (q[2] - 2 * q[1] + q[0]) / h**2
        return q[1], qd, qdd, q[4], (q[5] - q[3]) / (2 * h)

    def muscle_gains(self, q: Array, qd: Array) -> tuple[Array, Array]:
        """Active gain and passive bias (N) of each muscle at arm posture ``q``, ``qd``.

        The tendons are fixed (``L = C q``), so the muscles' lengths and velocities at the
        planned state follow exactly; MuJoCo's own muscle functions give the forces.
        """
        m = self.model
        lengths, vels = self.coef @ q, self.coef @ qd
        gains = np.empty(len(self._act_ids))
        bias = np.empty(len(self._act_ids))
        for k, a in enumerate(self._act_ids):
            length, vel = lengths[k], vels[k]
            lr, acc0, prm = m.actuator_lengthrange[a], m.actuator_acc0[a], m.actuator_gainprm[a, :9]
            gains[k] = mujoco.mju_muscleGain(length, vel, lr, acc0, prm)
            bias[k] = mujoco.mju_muscleBias(length, lr, acc0, m.actuator_biasprm[a, :9])
        return gains, bias

    def excitation(self, data: mujoco.MjData, trajectory: Trajectory, t: float) -> Array:
        """Excitations (0-1) of the muscles for the period starting at time ``t``."""
        p = self.patient
        self._remember(data)
        q_del, qd_del = self._history[0]
        delay = self.delay_ticks * self.period
        q_t, qd_t, qdd_t, q_tp, qd_tp = self._target_joints(trajectory, t + self.lead, t - delay)
        qdd = (
            qdd_t
            + self.omega**2 * (q_tp - q_del)
            + 2 * p.damping_ratio * self.omega * (qd_tp - qd_del)
        )
        ad = self.arm_data
        ad.qpos[:] = q_t
        ad.qvel[:] = qd_t
        ad.qacc[:] = qdd
        mujoco.mj_inverse(self.arm_model, ad)
        torque = ad.qfrc_inverse.copy()
        self.last_torque[:] = torque

        gains, bias = self.muscle_gains(q_t, qd_t)  # the state the plan is for
        a_mat = self.coef.T * gains[None, :]
        residual = torque - self.coef.T @ bias
        a_star = min_activation(
            a_mat, residual, lower=p.co_contraction, warm_start=self._multipliers
        )
        a_star = a_star * (1.0 + p.motor_noise * self.rng.standard_normal(a_star.shape))
        a_star = np.clip(a_star, 0.0, 1.0)
        self.last_activation_target[:] = a_star
        return self._excitation_for(data.act[self.index.muscle_act], a_star)

    def _excitation_for(self, act: Array, target: Array) -> Array:
        """Excitation that brings MuJoCo's first-order activation to ``target`` in a period."""
        t_act, t_deact = ACTIVATION_TIME_CONSTANTS
        scale = 0.5 + 1.5 * act
        tau = np.where(target > act, t_act * scale, t_deact / scale)
        decay = np.exp(-self.period / tau)
        u = (target - act * decay) / (1.0 - decay)
        return np.clip(u, 0.0, 1.0)
