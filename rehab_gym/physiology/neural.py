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
   own muscle model, and the muscles' lengths and moment arms at the planned posture from
   MuJoCo's tendon geometry (``mj_fwdPosition`` on the arm model, whose spatial tendons
   are the scene's: the moment arms the patient plans with are those MuJoCo applies the
   muscles' forces with).
5. Co-contraction is added, signal-dependent motor noise multiplies each activation,
   and the excitation that brings the activation to it in one period is sent.

The controller prepares the target's joint motion and the muscles' gains for a whole
stretch at once (:meth:`PatientController.begin`) and then plans blocks of ticks
(:meth:`PatientController.plan`): the feedback term only uses states ``delay`` old, so
up to ``delay_ticks + 1`` ticks can be planned from the states already measured; steps
2 and 4 are evaluated on arrays, step 3 by one ``mj_inverse`` call per tick.
The excitation of step 5 needs the activation at each tick; within a block the patient
uses its own prediction of it (an efference copy: the same first-order activation model
that chose the excitation), and the activation MuJoCo measured at the block's start.
:meth:`PatientController.plan` is the readable form of a block; the session's compiled
loop (:mod:`rehab_gym.compiled.session_loop`) runs the same steps from
:meth:`PatientController.compiled_args`, and the tests compare the two.

The patient does not know the robot's force; it acts as a disturbance the feedback
corrects.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from rehab_gym.compiled.interval import interval_times
from rehab_gym.physiology.arm import ArmKinematics
from rehab_gym.physiology.muscles import ACTIVATION_TIME_CONSTANTS, MUSCLES, MuscleCurves
from rehab_gym.physiology.patient import Patient
from rehab_gym.physiology.static_optimization import DEFAULT_MU, min_activation_batch
from rehab_gym.scene import SceneIndex, build_arm_model
from rehab_gym.trajectories import Trajectory

Array = NDArray[np.float64]

#: finite-difference step (s) for target velocities and accelerations
FD_STEP = 0.002
#: static optimisation's tolerance and iteration limit (see
#: :func:`rehab_gym.physiology.static_optimization.min_activation`)
SOLVER_TOL, SOLVER_MAX_ITER = 1e-10, 60
#: how far ahead (s) the feedforward plans: one control period plus the activation rise time
FEEDFORWARD_LEAD_S = 0.01


class PatientController:
    """Chooses the muscles' excitations every control period (see module docstring)."""

    def __init__(
        self,
        patient: Patient,
        model: mujoco.MjModel,
        index: SceneIndex,
        rng: np.random.Generator | None = None,
        period: float = 0.005,
    ) -> None:
        self.patient = patient
        self.model = model
        self.index = index
        #: the motor noise's generator (set by the session at every reset)
        self.rng = rng
        self.period = period
        self.kin = ArmKinematics.for_patient(patient)
        self.arm_model = build_arm_model(patient)
        self.arm_data = mujoco.MjData(self.arm_model)
        # the arm model's tendons (the muscles', in MUSCLES' order) and the sparse layout
        # of their Jacobian dL/dq in MuJoCo's ten_J
        am = self.arm_model
        if [am.tendon(i).name for i in range(am.ntendon)] != [f"{m.name}_tendon" for m in MUSCLES]:
            raise RuntimeError("the arm model's tendons are not the muscles' in order")
        self._ten_layout = tuple(
            np.ascontiguousarray(a, dtype=np.int64)
            for a in (am.ten_J_rownnz, am.ten_J_rowadr, am.ten_J_colind)
        )
        self._lower = np.full(len(MUSCLES), float(patient.co_contraction))
        self.curves = MuscleCurves(model, index.muscles)
        # what MuJoCo's own muscle functions take, for the session's compiled interval
        ids = np.asarray(index.muscles)
        self._muscle_prm = tuple(
            np.ascontiguousarray(a[ids])
            for a in (model.actuator_lengthrange, model.actuator_acc0, model.actuator_gainprm,
                      model.actuator_biasprm)
        )  # fmt: skip
        self.delay_ticks = round(patient.feedback_delay_s / period)
        #: the feedback's delay (s), a whole number of periods
        self.delay = self.delay_ticks * period
        #: ticks :meth:`plan` can plan from measured states (the feedback is this old)
        self.block_ticks = self.delay_ticks + 1
        self.omega = 2 * np.pi * patient.stiffness_hz
        #: the feedforward plans for the end of the coming period plus the activation lag
        self.lead = FEEDFORWARD_LEAD_S
        # the delay line: the arm's measured states, oldest first (at most delay + 1)
        self._hist_q = np.zeros((self.delay_ticks + 1, 3))
        self._hist_qd = np.zeros((self.delay_ticks + 1, 3))
        self._hist_count = np.zeros(1, np.int64)
        self.last_torque = np.zeros(3)
        self.last_activation_target = np.zeros(len(MUSCLES))
        self._multipliers = np.zeros(3)  # static optimisation's warm start

    def reset(self, data: mujoco.MjData) -> None:
        self._hist_count[0] = 0
        self.last_torque[:] = 0.0
        self.last_activation_target[:] = 0.0
        self._multipliers[:] = 0.0
        self._remember(data)

    def _remember(self, data: mujoco.MjData) -> None:
        self.observe(data.qpos[self.index.arm_qpos][None], data.qvel[self.index.arm_dof][None])

    def observe(self, q: Array, qd: Array) -> None:
        """Remember the arm's measured states (rows) at the starts of the ticks just run."""
        size = len(self._hist_q)
        for row_q, row_qd in zip(q, qd, strict=True):
            n = int(self._hist_count[0])
            if n == size:  # the oldest state leaves the delay line
                self._hist_q[:-1] = self._hist_q[1:]
                self._hist_qd[:-1] = self._hist_qd[1:]
                n -= 1
            self._hist_q[n], self._hist_qd[n] = row_q, row_qd
            self._hist_count[0] = n + 1

    def target_times(self, t: float, n_ticks: int) -> Array:
        """The six times (ticks, 6) at which each of ``n_ticks`` ticks from ``t`` samples
        the target: the planned time ``t_j + lead`` and the delayed time ``t_j - delay``,
        each with its neighbours ``-+`` :data:`FD_STEP` (for central differences)."""
        out = np.empty(6 * n_ticks)
        interval_times(t, 0.0, 0, self.period, self.lead, self.delay, FD_STEP, out)
        return out.reshape(n_ticks, 6)

    def _target_joints(self, hand: Array) -> tuple[Array, Array, Array, Array, Array]:
        """Target joint position/velocity/acceleration at the planned times, position and
        velocity at the delayed times, from the target's positions ``hand`` (ticks, 6, 3)
        at :meth:`target_times`: one inverse kinematics, then central differences of
        step :data:`FD_STEP`. Rows: ticks.
        """
        h = FD_STEP
        q = self.kin.inverse(hand.reshape(-1, 3)).reshape(hand.shape)
        qd = (q[:, 2] - q[:, 0]) / (2 * h)
        qdd = (q[:, 2] - 2 * q[:, 1] + q[:, 0]) / h**2
        return q[:, 1], qd, qdd, q[:, 4], (q[:, 5] - q[:, 3]) / (2 * h)

    def tendon_geometry(self, q: Array) -> tuple[Array, Array]:
        """The muscles' lengths (ticks, 8) and moment matrices ``dL/dq`` (ticks, 8, 3) at
        arm postures ``q`` (ticks, 3), from MuJoCo (``mj_fwdPosition`` on the arm model)."""
        am, ad = self.arm_model, self.arm_data
        rownnz, rowadr, colind = self._ten_layout
        q = np.atleast_2d(np.asarray(q, dtype=float))
        lengths = np.empty((len(q), len(MUSCLES)))
        moments = np.zeros((len(q), len(MUSCLES), 3))
        for j, row in enumerate(q):
            ad.qpos[:] = row
            mujoco.mj_fwdPosition(am, ad)
            lengths[j] = ad.ten_length
            for m in range(len(MUSCLES)):
                for k in range(rowadr[m], rowadr[m] + rownnz[m]):
                    moments[j, m, colind[k]] = ad.ten_J[k]
        return lengths, moments

    def muscle_gains(self, q: Array, qd: Array) -> tuple[Array, Array, Array]:
        """Active gain and passive bias (N) of each muscle at arm postures ``q``, ``qd``
        (ticks, 3), and the moment matrices ``dL/dq`` (ticks, 8, 3) there.

        MuJoCo's tendon geometry gives the muscles' lengths and moment arms at the planned
        posture, the velocities are ``dL/dq qd``, and MuJoCo's muscle curves the forces.
        """
        lengths, moments = self.tendon_geometry(q)
        vels = np.einsum("jmi,ji->jm", moments, np.atleast_2d(qd))
        return self.curves.gain(lengths, vels), self.curves.bias(lengths), moments

    def begin(self, trajectory: Trajectory, t: float, n_ticks: int) -> None:
        """Prepare the coming ``n_ticks`` ticks from time ``t``: the target's joint motion,
        and the muscles' gains at the planned states (they do not depend on the state)."""
        times = self.target_times(t, n_ticks)
        hand = trajectory(times.ravel()).position.reshape(n_ticks, 6, 3)
        q_t, qd_t, qdd_t, q_tp, qd_tp = self._target_joints(hand)
        gains, bias, moments = self.muscle_gains(q_t, qd_t)  # the states the plan is for
        bias_torque = np.einsum("jm,jmi->ji", bias, moments)
        self._targets = (q_t, qd_t, qdd_t, q_tp, qd_tp, gains, bias_torque, moments)
        self._next = 0

    def compiled_args(self, n_ticks: int) -> tuple[tuple, tuple]:  # type: ignore[type-arg]
        """The patient's parts of :func:`rehab_gym.compiled.session_loop.run_ticks` for the
        next ``n_ticks`` prepared ticks, which it then counts as planned: what a block's
        plan needs and updates, and the delay line of measured arm states.

        Draws the ticks' motor noise at once (the same numbers, in the same order, as
        :meth:`plan` draws block by block over a run that completes).
        """
        j0, j1 = self._next, self._next + n_ticks
        if j1 > len(self._targets[0]):
            raise ValueError(f"only {len(self._targets[0]) - j0} prepared ticks are left")
        if self.rng is None:
            raise RuntimeError("the patient controller has no generator: set .rng first")
        self._next = j1
        q_t, qd_t, qdd_t, q_tp, qd_tp, gains, bias_torque, moments = (
            x[j0:j1] for x in self._targets
        )
        targets = np.stack([q_t, qd_t, qdd_t, q_tp, qd_tp], axis=1)
        noise = self.rng.standard_normal((n_ticks, len(MUSCLES)))
        plan = self._plan_args(targets, gains, bias_torque, np.ascontiguousarray(moments), noise)
        return plan, self.delay_line

    def interval_args(self, n_ticks: int) -> tuple[tuple, tuple, tuple, tuple, Array]:  # type: ignore[type-arg]
        """For the session's compiled interval (:mod:`rehab_gym.compiled.interval`): the
        ``plan`` and the delay line of ``run_ticks``, what ``prepare_interval`` needs to
        fill the plan's targets for ``n_ticks`` ticks (the arm's geometry, the FD step and
        the array), the ``geometry`` with which ``run_ticks`` computes each tick's muscle
        gains, passive torque and moment matrices at the planned posture as it plans the
        tick (the arm model's tendons and MuJoCo's muscle parameters), and the
        motor-noise array, to be drawn once the ticks are prepared. The session keeps
        them for the next intervals of as many ticks."""
        n_m = len(MUSCLES)
        targets, gains = np.empty((n_ticks, 5, 3)), np.empty((n_ticks, n_m))
        bias_torque, noise = np.empty((n_ticks, 3)), np.empty((n_ticks, n_m))
        moments = np.zeros((n_ticks, n_m, 3))
        arm = (*(float(v) for v in self.kin.shoulder), float(self.kin.upper), float(self.kin.lower))
        ad = self.arm_data
        geometry = (True, ad.ten_length, ad.ten_J, *self._ten_layout, *self._muscle_prm)
        plan = self._plan_args(targets, gains, bias_torque, moments, noise)
        return plan, self.delay_line, (arm, FD_STEP, targets), geometry, noise

    @property
    def delay_line(self) -> tuple[Array, Array, NDArray[np.int64]]:
        """The measured arm states, oldest first: ``(q rows, qd rows, [count])``."""
        return self._hist_q, self._hist_qd, self._hist_count

    def _plan_args(  # type: ignore[type-arg]
        self, targets: Array, gains: Array, bias_torque: Array, moments: Array, noise: Array
    ) -> tuple:
        """The ``plan`` tuple of :func:`rehab_gym.compiled.session_loop.run_ticks` for the
        prepared ``targets`` (ticks, 5, 3), ``gains`` (ticks, 8), ``bias_torque``
        (ticks, 3), moment matrices ``moments`` (ticks, 8, 3) and the motor ``noise``
        (ticks, 8)."""
        p, ad = self.patient, self.arm_data
        params = (
            float(self.omega), float(p.damping_ratio), float(p.motor_noise), float(self.period),
            float(DEFAULT_MU), float(SOLVER_TOL), float(SOLVER_MAX_ITER),
        )  # fmt: skip
        return (
            np.uint64(self.arm_model._address), np.uint64(ad._address), ad.qpos, ad.qvel,
            ad.qacc, ad.qfrc_inverse, targets, gains, bias_torque, moments, self._lower,
            params, noise, self._multipliers, self.last_torque, self.last_activation_target,
        )  # fmt: skip

    def plan(self, data: mujoco.MjData, n_ticks: int) -> Array:
        """Excitations (``n_ticks`` x 8, 0-1) for the next ``n_ticks`` prepared ticks.

        :meth:`begin` prepares the ticks; ``data`` holds the state at the first one;
        ``n_ticks`` must not exceed :attr:`block_ticks`. Call :meth:`observe` with the
        states at the starts of the following ticks once they have been simulated.
        """
        if not 1 <= n_ticks <= self.block_ticks:
            raise ValueError(f"n_ticks must be 1..{self.block_ticks}, got {n_ticks}")
        j0, j1 = self._next, self._next + n_ticks
        if j1 > len(self._targets[0]):
            raise ValueError(f"only {len(self._targets[0]) - j0} prepared ticks are left")
        self._next = j1
        q_t, qd_t, qdd_t, q_tp, qd_tp, gains, bias_torque, moments = (
            x[j0:j1] for x in self._targets
        )
        p = self.patient
        self._remember(data)
        newest = int(self._hist_count[0]) - 1
        rows = np.maximum(0, newest - self.delay_ticks + np.arange(n_ticks))
        q_del, qd_del = self._hist_q[rows], self._hist_qd[rows]
        qdd = (
            qdd_t
            + self.omega**2 * (q_tp - q_del)
            + 2 * p.damping_ratio * self.omega * (qd_tp - qd_del)
        )
        ad, am = self.arm_data, self.arm_model
        torque = np.empty((n_ticks, 3))
        qpos, qvel, qacc, qfrc = ad.qpos, ad.qvel, ad.qacc, ad.qfrc_inverse
        for j in range(n_ticks):
            qpos[:] = q_t[j]
            qvel[:] = qd_t[j]
            qacc[:] = qdd[j]
            mujoco.mj_inverse(am, ad)
            torque[j] = qfrc
        self.last_torque[:] = torque[-1]

        a_mat = moments.transpose(0, 2, 1) * gains[:, None, :]
        residual = torque - bias_torque
        a_star = min_activation_batch(
            a_mat, residual, lower=p.co_contraction, tol=SOLVER_TOL, max_iter=SOLVER_MAX_ITER,
            warm_start=self._multipliers,
        )  # fmt: skip
        if self.rng is None:
            raise RuntimeError("the patient controller has no generator: set .rng first")
        a_star = a_star * (1.0 + p.motor_noise * self.rng.standard_normal(a_star.shape))
        a_star = np.clip(a_star, 0.0, 1.0)
        self.last_activation_target[:] = a_star[-1]
        return self._excitations(data.act[self.index.muscle_act], a_star)

    def _excitations(self, act: Array, targets: Array) -> Array:
        """Excitations that bring the first-order activation to each row of ``targets`` in
        one period, starting from ``act``; within the block the activation is the
        patient's own prediction (the efference copy). Plain floats: eight muscles."""
        a = act.tolist()
        out = []
        for row in targets.tolist():
            u_row = []
            for i, target in enumerate(row):
                u, a[i] = excitation_step(a[i], target, self.period)
                u_row.append(u)
            out.append(u_row)
        return np.array(out)


def excitation_step(now: float, target: float, period: float) -> tuple[float, float]:
    """The excitation (0-1) that brings MuJoCo's first-order activation from ``now`` to
    ``target`` in ``period`` seconds, and the activation it reaches.

    Plain Python on purpose: the compiled session loop compiles this same function.
    """
    t_act, t_deact = ACTIVATION_TIME_CONSTANTS
    scale = 0.5 + 1.5 * now
    if target > now:
        decay = math.exp(-period / (t_act * scale))
    else:
        decay = math.exp(-period * scale / t_deact)
    u = (target - now * decay) / (1.0 - decay)
    u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
    return u, now * decay + u * (1.0 - decay)
