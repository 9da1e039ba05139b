"""One simulated therapy session: device under PD+G, patient's muscles, armband.

Physics runs at 1 kHz (MuJoCo's timestep), the patient's control and the armband at
200 Hz. The device's PD+G law (eq. 24) is expressed with MuJoCo's own actuators and
gravity compensation (:func:`rehab_gym.scene.make_pdg_servos`), so MuJoCo evaluates it
at every physics step, and every step the loop corrects the servos' controls for what
the controller reads (:mod:`rehab_gym.device.readout`: the encoders' quantised angles and
the velocity estimated from them). The session advances in blocks of
ticks: the patient controller plans a block's excitations from the states already
measured (its feedback is ``delay`` old, so a block is up to ``delay + 1`` ticks, see
:mod:`rehab_gym.physiology.neural`), the device's desired motion is known in advance,
and the block is simulated open loop, shifting the servos' torque limits every
:data:`LIMIT_UPDATE_TICKS` ticks. By default the blocks of a :meth:`CoupledSession.run`
go to one compiled call (:func:`rehab_gym.compiled.session_loop.run_ticks`, MuJoCo's
``mj_step`` called from numba); ``compiled=False`` runs the same blocks in Python,
``mj_step`` by ``mj_step`` (the reference; the tests compare the two). Either way every
physics step's state and sensors come back, and the logs and the armband's EMG follow
from them. The same loop serves the tracking demo, the assessment spiral and the effort
map. The environment calls :meth:`CoupledSession.run_interval`, which keeps no log and
returns the stretch's :class:`~rehab_gym.interval.IntervalSummary`: compiled, its random
draws made first and then the path, the same loop and the summary's sums in one call
(:func:`rehab_gym.compiled.session_loop.run_interval`, which holds no GIL), or, in the
reference form, from the log.

Every random draw comes from the one generator handed in: the motor noise and the
armband draw from streams spawned from it at each reset.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.compiled import interval, session_loop
from rehab_gym.device.controller import PDGController
from rehab_gym.device.physics import MOTORS, T_DEVICE_FROM_MJ, DevicePhysics
from rehab_gym.device.readout import quantise, readout_args, rest_state, servo_correction
from rehab_gym.geometry import Box
from rehab_gym.interval import IntervalSummary
from rehab_gym.physiology.emg import Armband
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES, StreamingKernelFilter
from rehab_gym.physiology.muscles import effort_truth
from rehab_gym.physiology.neural import FD_STEP, PatientController
from rehab_gym.physiology.patient import Patient
from rehab_gym.scene import SceneIndex, build_scene, place_arm_at_tip
from rehab_gym.trajectories import Trajectory

if TYPE_CHECKING:
    from rehab_gym.faults import IntervalFaults

Array = NDArray[np.float64]

#: physics steps per patient-control / EMG tick (1 kHz / 200 Hz)
STEPS_PER_TICK = 5
#: interval lengths whose arrays :meth:`CoupledSession.run_interval` keeps for reuse
KEPT_INTERVAL_LENGTHS = 4
#: ticks between shifts of the servos' torque limits by the gravity torque of the state
#: predicted half-way to the next shift (see :func:`rehab_gym.scene.make_pdg_servos`).
LIMIT_UPDATE_TICKS = 5
#: the state recorded after every step (what mujoco.rollout would return)
STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)


#: fields a session records: (name, per-row shape, dtype); device rate first, then ticks
DEVICE_FIELDS = (
    ("time", (), np.float64),  # s
    ("tip", (3,), np.float64),  # (x, y, z) m, MuJoCo's tip site
    ("desired", (3,), np.float64),
    ("q", (3,), np.float64),  # device joints (rad), exact
    ("q_readout", (3,), np.float64),  # the encoders' read-out of q (rad)
    ("tip_readout", (3,), np.float64),  # forward kinematics of the read-out (m)
    ("q_desired", (3,), np.float64),
    ("torque_command", (3,), np.float64),  # eq. (24) of the read-outs, before saturation
    ("torque", (3,), np.float64),  # applied (N m)
    ("saturated", (3,), np.bool_),  # per joint
)
TICK_FIELDS = (
    ("tick_time", (), np.float64),  # 200 Hz (s)
    ("activation", (8,), np.float64),  # 8 muscles
    ("emg_raw", (8,), np.int8),  # 8 channels (counts)
    ("n_emg", (), np.float64),  # eq. (33) of the filtered channels
    ("emg_filtered", (8,), np.float64),  # 8 channels, eq. (2-4)
    ("emg_received", (), np.bool_),  # the packet arrived (False: lost, rehab_gym.faults)
)


#: MuJoCo's warnings after which it resets the data (a diverging simulation)
UNSTABLE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)

#: the compiled loop's ``geometry`` when the ticks' muscle gains are prepared already
#: (:meth:`CoupledSession.run`, and a session without a patient)
_NO_GEOMETRY = (
    False, np.zeros(0), np.zeros(0), *(np.zeros(0, np.int64) for _ in range(3)),
    np.zeros((0, 2)), np.zeros(0), np.zeros((0, 10)), np.zeros((0, 10)),
)  # fmt: skip
#: the patient's arguments of the compiled loop for a session without a patient
_NO_PATIENT = (
    (
        np.uint64(0), np.uint64(0), *(np.zeros(3) for _ in range(4)), np.zeros((0, 5, 3)),
        np.zeros((0, 8)), np.zeros((0, 3)), np.zeros((0, 8, 3)), np.zeros(8), (0.0,) * 7,
        np.zeros((0, 8)), np.zeros(3), np.zeros(3), np.zeros(8),
    ),
    (np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, np.int64)),
    _NO_GEOMETRY,
)  # fmt: skip
#: what :func:`rehab_gym.compiled.interval.prepare_interval` takes for the patient of a
#: session without a patient
_NO_PREPARE = ((0.0,) * 5, 0.0, np.zeros((0, 5, 3)))
#: no sensor faults: the compiled interval's empty stuck counts and packets received
_NO_STUCK, _NO_RECEIVED = np.zeros((0, 8)), np.zeros(0, np.bool_)
#: :func:`rehab_gym.compiled.interval.interval_times`' tick timing without a patient
_NO_TIMING = (0.0, 0.0, 0.0, 0.0)
#: the circle's parameters of the compiled interval for a path it does not sample
_NO_CIRCLE = (0.0,) * 10
_NO_MUSCLES = np.zeros(0, np.int64)
_NO_EMG = (
    False, STEPS_PER_TICK, np.zeros(0, np.int64), np.zeros((0, 8)), np.zeros((0, 8)),
    np.zeros(8), np.zeros((8, 8)), np.zeros(8), (0.0, 0.0, 0.0), np.zeros((2, 8)),
    _NO_STUCK, _NO_RECEIVED,
)  # fmt: skip


_UNSTABLE = tuple(int(w) for w in UNSTABLE_WARNINGS)
_UNSTABLE_ARRAY = np.array(_UNSTABLE, np.int64)


def unstable_warnings(data: mujoco.MjData) -> int:
    """How often MuJoCo has warned of a diverging state (:data:`UNSTABLE_WARNINGS`)."""
    number = data.warning.number.tolist()
    return sum(number[w] for w in _UNSTABLE)


class UnstableSimulation(RuntimeError):
    """MuJoCo found a diverging state or control (a non-finite or huge position,
    velocity, acceleration or control), warned, and reset its data or zeroed the
    controls: the session cannot go on."""

    @classmethod
    def near(cls, t: float) -> UnstableSimulation:
        return cls(
            f"the simulation became unstable near t = {t:.3f} s: MuJoCo found a non-finite"
            " or huge state or control"
        )


class IntervalJob(NamedTuple):
    """A decision interval ready for its compiled call (:meth:`CoupledSession.interval_job`)."""

    #: the arguments of :func:`rehab_gym.compiled.session_loop.run_interval`
    args: tuple  # type: ignore[type-arg]
    #: the session's time at the interval's start (s)
    t_start: float
    n_ticks: int
    #: the session's arrays the call fills (:meth:`CoupledSession._buffers`)
    buffers: SimpleNamespace


class SessionLog:
    """What a session records, in blocks. Device rate: 1 kHz; tick rate: 200 Hz.

    :meth:`arrays` joins the blocks into one array per field (see :data:`DEVICE_FIELDS`
    and :data:`TICK_FIELDS` for names, shapes and units).
    """

    def __init__(self) -> None:
        self._blocks: dict[str, list[NDArray]] = {
            name: [] for name, _, _ in DEVICE_FIELDS + TICK_FIELDS
        }

    def add(self, name: str, block: NDArray) -> None:
        self._blocks[name].append(block)

    def arrays(self) -> dict[str, NDArray]:
        out = {}
        for name, shape, dtype in DEVICE_FIELDS + TICK_FIELDS:
            blocks = self._blocks[name]
            out[name] = np.concatenate(blocks) if blocks else np.zeros((0, *shape), dtype)
        return out


class CoupledSession:
    """The device, optionally a patient holding it, and the session loop.

    Args:
        patient: the patient holding the stylus, or ``None`` for the free device.
        rng: the episode's generator; :meth:`reset` spawns one stream from it for the
            motor noise and one for the armband, so neither depends on the other or on
            how the session is cut into :meth:`run` calls.
        gains: PD gains of the device (default Table 1's circle gains).
        ts_samples: time constant of the paper's EMG kernel filter (samples).
        compiled: run the blocks in one compiled call
            (:func:`rehab_gym.compiled.session_loop.run_ticks`); ``False`` runs the
            readable reference form (Python blocks, `mj_step` by `mj_step`), which
            gives the same session, slower (the tests compare the two).
    """

    def __init__(
        self,
        patient: Patient | None,
        rng: np.random.Generator,
        gains: paper.PDGains | None = None,
        ts_samples: float = DEFAULT_TS_SAMPLES,
        compiled: bool = True,
    ) -> None:
        self.patient = patient
        self.compiled = compiled
        self.rng = rng
        gains = gains or paper.pdg_gains("circle")
        self.model = build_scene(patient, pd_gains=gains)
        self.data = mujoco.MjData(self.model)
        self.index = SceneIndex.of(self.model)
        self.device = DevicePhysics(self.model, self.data)
        self.pdg = PDGController(gains, self.device.gravity, tuple(self.device.torque_limit))
        self._init_columns()
        self._bind()
        self.dt = float(self.model.opt.timestep)
        self.tick = STEPS_PER_TICK * self.dt
        #: the encoders' and the velocity estimate's memory (see :mod:`rehab_gym.device.readout`)
        self.readout_state = rest_state(np.zeros(3))
        idx = self.index
        self._servo = (
            idx.device_qpos.astype(np.int64), idx.device_dof.astype(np.int64),
            self.readout_state, *readout_args(gains.kp, gains.kd, self.dt),
        )  # fmt: skip
        if patient is not None:
            self.controller: PatientController | None = PatientController(
                patient, self.model, self.index, period=self.tick
            )
            self.armband: Armband | None = Armband(patient)
        else:
            self.controller = None
            self.armband = None
        self.emg_filter = StreamingKernelFilter(8, ts_samples)
        self.reset(rng=rng)

    def _init_columns(self) -> None:
        """Where each quantity sits in MuJoCo's state vector and sensor data."""
        m, idx = self.model, self.index
        offset, where = 0, {}
        bits = sorted(v.value for v in mujoco.mjtState.__members__.values())
        for bit in bits:  # the state vector holds its components in the order of their bits
            if bit & STATE_SPEC and bin(bit).count("1") == 1:
                where[bit] = offset
                offset += mujoco.mj_stateSize(m, bit)
        self._nstate = mujoco.mj_stateSize(m, STATE_SPEC)
        qpos = where[int(mujoco.mjtState.mjSTATE_QPOS)]
        qvel = where[int(mujoco.mjtState.mjSTATE_QVEL)]
        act = where[int(mujoco.mjtState.mjSTATE_ACT)]
        self._device_qpos_cols = qpos + idx.device_qpos
        self._device_qvel_cols = qvel + idx.device_dof
        self._arm_qpos_cols = qpos + idx.arm_qpos
        self._arm_qvel_cols = qvel + idx.arm_dof
        self._muscle_act_cols = act + idx.muscle_act

        def sensor_cols(name: str) -> NDArray[np.int64]:
            sensor = m.sensor(name)
            return np.arange(sensor.adr[0], sensor.adr[0] + sensor.dim[0])

        self._tip_cols = sensor_cols("tip_pos")
        self._q2_adr, self._elbow_adr = int(idx.device_qpos[1]), int(idx.device_qpos[2])
        self._q2_dof, self._elbow_dof = int(idx.device_dof[1]), int(idx.device_dof[2])
        self._motor_ids = [int(a) for a in idx.motors]
        self._limits = [float(v) for v in self.device.torque_limit]
        self._motor_force_cols = np.concatenate([sensor_cols(f"{a}_force") for a in MOTORS])
        # what the compiled loop needs, in its types
        self._kernel_args = (
            np.asarray(self._motor_ids, np.int64), np.asarray(self._limits, np.float64),
            self.device.gravity.params,
            (self._q2_adr, self._elbow_adr, self._q2_dof, self._elbow_dof),
        )  # fmt: skip
        self._arm_cols = np.array(
            [idx.arm_qpos, self._arm_qpos_cols, idx.arm_dof, self._arm_qvel_cols], np.int64
        )
        self._act_cols = np.asarray(self._muscle_act_cols, np.int64)
        self._box: tuple = (None, None)  # type: ignore[type-arg]  # the last box, its corners

    #: what :meth:`_bind` derives from ``model`` and ``data``: raw addresses, views of
    #: MuJoCo's arrays and the arrays kept for intervals (which hold views of the patient's
    #: arm data). A copy or an unpickled session rebuilds them for its own ``model`` and
    #: ``data`` instead of keeping detached copies.
    _BOUND = ("_warning_number", "_scene_args", "_interval_args", "_interval_buffers")

    def _bind(self) -> None:
        """The raw addresses and views of this session's own MuJoCo ``model`` and ``data``
        that the compiled calls take (see :data:`_BOUND`)."""
        m, d = self.model, self.data
        kin, gains = self.device.kinematics, self.pdg.gains
        idx = self.index
        self._interval_buffers: dict[int, SimpleNamespace] = {}
        self._warning_number = d.warning.number  # a view of MuJoCo's live warning counts
        self._scene_args = (
            np.uint64(m._address), np.uint64(d._address), d.ctrl, d.qpos, d.qvel, d.act,
            d.sensordata, m.actuator_forcerange,
        )  # fmt: skip
        self._interval_args = (
            (float(kin.l1), float(kin.l2), *(float(v) for v in kin.shoulder)),
            (
                self._device_qpos_cols.astype(np.int64), self._device_qvel_cols.astype(np.int64),
                self._tip_cols.astype(np.int64), self._motor_force_cols.astype(np.int64),
                (float(kin.l1), float(kin.l2)), self.device.gravity.params, self.data.qpos,
                self.data.qvel, idx.device_qpos.astype(np.int64), idx.device_dof.astype(np.int64),
            ),
            # the motors' limits and ids
            (gains.kp_array, gains.kd_array, self._kernel_args[1], self._kernel_args[0]),
        )  # fmt: skip

    def __getstate__(self) -> dict[str, object]:
        """For ``copy.deepcopy`` and pickling: everything but what :meth:`_bind` derives
        (MuJoCo's model and data pickle themselves; the derived addresses and views would
        point at the original's, or be detached copies)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._BOUND}

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._bind()

    def reset(
        self, start_position: Array | None = None, rng: np.random.Generator | None = None
    ) -> None:
        """Device at rest at home (or at ``start_position``); the arm holding the stylus.

        ``rng``, if given, becomes the generator of this episode: the motor noise and the
        armband draw from streams spawned from it. Without it the streams continue.
        """
        emg_rng = None
        if rng is not None:
            self.rng = rng
            if self.controller is not None:
                self.controller.rng, emg_rng = rng.spawn(2)
        if start_position is None:
            self.device.reset()
        else:
            self.device.reset(self.device.kinematics.inverse(start_position))
        self.readout_state[:] = rest_state(self.device.q)
        if self.patient is not None:
            place_arm_at_tip(self.model, self.data, self.patient, self.index)
            assert self.controller is not None and self.armband is not None
            self.controller.reset(self.data)
            self.armband.reset(emg_rng)
        self.emg_filter.reset()

    @property
    def time(self) -> float:
        return float(self.data.time)

    def effort(self) -> float:
        """Ground-truth effort now: mean squared activation of the muscles."""
        if self.patient is None:
            return 0.0
        return effort_truth(self.data.act[self.index.muscle_act])

    def run(
        self,
        trajectory: Trajectory,
        n_ticks: int,
        log: SessionLog | None = None,
        faults: IntervalFaults | None = None,
    ) -> None:
        """Advance ``n_ticks`` ticks following ``trajectory`` (absolute session time).

        The desired joint motion of the whole stretch is computed at once (it does not
        depend on the state) and becomes the servos' controls
        ``Kp q_d + Kd qdot_d`` at every physics step; the patient's excitations are
        planned block by block (see the module docstring).

        ``faults`` (:class:`~rehab_gym.faults.IntervalFaults` of these ticks) are the
        armband's: a lifted or saturated channel changes the raw counts, and a lost
        packet is logged with ``emg_received`` False; the kernel filter skips it (its
        state held, so its logged output is the one the next packet that arrives sees).
        """
        if n_ticks <= 0:
            return
        if faults is not None and (self.armband is None or len(faults.received) != n_ticks):
            raise ValueError(f"sensor faults need a patient and {n_ticks} ticks of them")
        kin = self.device.kinematics
        d, m = self.data, self.model
        n = n_ticks * STEPS_PER_TICK
        t_start = float(d.time)
        times = t_start + self.dt * np.arange(n)
        des = trajectory(times)
        q_des = kin.inverse(des.position)
        qd_des = kin.joint_velocity(q_des, des.velocity)
        controls = np.zeros((n, m.nu))
        controls[:, self.index.motors] = (
            self.pdg.gains.kp_array * q_des + self.pdg.gains.kd_array * qd_des
        )
        states = np.empty((n, self._nstate))
        sensors = np.empty((n, m.nsensordata))
        initial = self._get_state()
        if self.controller is not None:
            self.controller.begin(trajectory, t_start, n_ticks)
        if self.compiled:
            patient_args = (
                (*self.controller.compiled_args(n_ticks), _NO_GEOMETRY) if self.controller else None
            )
            self._run_compiled(controls, states, sensors, n_ticks, t_start, patient_args)
        else:
            self._run_reference(controls, states, sensors, n_ticks, t_start)
        ticks_end = states[STEPS_PER_TICK - 1 :: STEPS_PER_TICK]
        if self.armband is not None:
            act_log = ticks_end[:, self._muscle_act_cols]
            tick_t = ticks_end[:, 0]
            if faults is None:
                raw_log = self.armband.samples(act_log)
                filt_log = self.emg_filter.process(raw_log.astype(float))
                got_log = np.ones(n_ticks, np.bool_)
            else:
                raw_log = self.armband.samples(
                    act_log, gain_scale=faults.gain_scale, noise_scale=faults.noise_scale,
                    stuck=faults.stuck,
                )  # fmt: skip
                got_log = np.asarray(faults.received, np.bool_).copy()
                got = np.flatnonzero(got_log)
                seen = self.emg_filter.process(raw_log[got].astype(float))
                # a lost packet's output: the held state, which the next arrival outputs
                held = np.vstack([seen, self.emg_filter.state[0][None]])
                filt_log = held[np.searchsorted(got, np.arange(n_ticks))]
        else:
            act_log, filt_log, tick_t = np.empty((0, 8)), np.empty((0, 8)), np.empty(0)
            raw_log, got_log = np.empty((0, 8), np.int8), np.empty(0, np.bool_)
        if log is None:
            return
        # the state at the start of every physics step (the times of ``desired``)
        pre = np.vstack([initial[None], states[:-1]])
        q_log = pre[:, self._device_qpos_cols] @ T_DEVICE_FROM_MJ.T
        qd_log = pre[:, self._device_qvel_cols] @ T_DEVICE_FROM_MJ.T
        g_log = self.device.gravity(q_log)
        # eq. (24) of the read-outs: the servos' controls, which the loop corrected for the
        # read-outs, less the servos' bias at the exact state (see make_pdg_servos)
        gains = self.pdg.gains
        servo = controls[:, self.index.motors]
        cmd_log = servo - gains.kp_array * q_log - gains.kd_array * qd_log + g_log
        _, sat = self.pdg.saturate(cmd_log)
        tau = sensors[:, self._motor_force_cols] + g_log
        q_read = quantise(q_log)
        for name, block_ in (
            ("time", times), ("tip", sensors[:, self._tip_cols]), ("desired", des.position),
            ("q", q_log), ("q_readout", q_read), ("tip_readout", kin.forward(q_read)),
            ("q_desired", q_des), ("torque_command", cmd_log), ("torque", tau),
            ("saturated", sat), ("tick_time", tick_t), ("activation", act_log),
            ("emg_raw", raw_log), ("n_emg", np.sqrt(np.sum(filt_log**2, axis=1))),
            ("emg_filtered", filt_log), ("emg_received", got_log),
        ):  # fmt: skip
            log.add(name, block_)  # type: ignore[arg-type]

    def run_interval(
        self, trajectory: Trajectory, n_ticks: int, box: Box, faults: IntervalFaults | None = None
    ) -> IntervalSummary:
        """Advance ``n_ticks`` ticks as :meth:`run` does and return their summary
        (:class:`~rehab_gym.interval.IntervalSummary`; ``box``: where the desired point
        counts as inside). This is what the environment calls for every decision.

        Compiled, no log is kept: :meth:`interval_job` makes the interval's random draws
        and the arguments of one compiled call
        (:func:`rehab_gym.compiled.session_loop.run_interval`), which samples the path,
        prepares it and the patient's ticks, runs the loop and sums what the summary needs
        (with ``faults``, :class:`~rehab_gym.faults.IntervalFaults` of the interval's
        ticks, the armband's faults are applied: compiled only), and
        :meth:`interval_summary` makes the summary of its sums. The call samples a
        trajectory with ``compiled_params()`` (the environment's
        :class:`~rehab_gym.task.circle_command.MovingCircle`) itself; any other is sampled
        (``sample_into(t, position, velocity)``, or called) and prepared before it. The
        reference form runs :meth:`run` with a log and
        :meth:`~rehab_gym.interval.IntervalSummary.from_log`. A target out of reach
        raises before MuJoCo's state is touched, in both forms (compiled, a
        ``MovingCircle``'s after the interval's draws).
        """
        if faults is not None and self.armband is None:
            raise ValueError("sensor faults need a session with a patient")
        if not self.compiled or n_ticks <= 0:
            log = SessionLog()
            self.run(trajectory, n_ticks, log, faults if n_ticks > 0 else None)
            finite = bool(
                np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))
            )
            return IntervalSummary.from_log(
                log.arrays(), box, self.device.kinematics, self.device.tip_velocity, finite
            )
        job = self.interval_job(trajectory, n_ticks, box, faults)
        return self.interval_summary(job, *session_loop.run_interval(*job.args))

    def interval_job(
        self, trajectory: Trajectory, n_ticks: int, box: Box, faults: IntervalFaults | None = None
    ) -> IntervalJob:
        """The compiled :meth:`run_interval` up to its one compiled call: a path of
        Python's sampled and prepared (a target out of reach raises here), the
        interval's random draws made, and the call's arguments
        (:func:`rehab_gym.compiled.session_loop.run_interval`). The call touches only this
        session's own data, so the intervals of several sessions may run at the same time
        (:mod:`rehab_gym.envs.vector`); :meth:`interval_summary` takes what it returns.
        The draws are made even when the call then stops early (a ``MovingCircle`` out of
        reach, a diverging simulation): the streams are the session's own, spawned again
        at every reset."""
        if faults is not None and self.armband is None:
            raise ValueError("sensor faults need a session with a patient")
        if not self.compiled or n_ticks <= 0:
            raise ValueError(
                f"interval_job needs a compiled session and at least one tick, got "
                f"compiled={self.compiled}, n_ticks={n_ticks} (run_interval runs those)"
            )
        d, c, b = self.data, self.controller, self._buffers(n_ticks)
        n, t_start = b.steps, float(d.time)
        timing = (c.period, c.lead, c.delay, FD_STEP) if c is not None else _NO_TIMING
        kin, device, pdg = self._interval_args
        circle = getattr(trajectory, "compiled_params", None)
        if circle is None:  # a path of Python's: sampled and prepared here
            interval.interval_times(t_start, self.dt, n, *timing, b.times)
            if hasattr(trajectory, "sample_into"):
                trajectory.sample_into(b.times, b.pos, b.vel)
            else:
                sample = trajectory(b.times)
                b.pos[:], b.vel[:] = sample.position, sample.velocity
            which, row = interval.prepare_interval(
                b.pos, b.vel, n, kin, pdg[0], pdg[1], self._kernel_args[0], b.controls,
                b.q_des, b.qd_des, c is not None, b.prepare,
            )  # fmt: skip
            self._check_reach(which, row, b)
        plan = (
            circle is None, t_start, self.dt, n, timing,
            _NO_CIRCLE if circle is None else circle(), b.times, b.pos, b.vel, kin, pdg[0],
            pdg[1], self._kernel_args[0], b.controls, b.q_des, b.qd_des, c is not None,
            b.prepare,
        )  # fmt: skip
        # every random draw of the interval first, in the reference form's order (the
        # motor noise, then the armband's), so that the rest runs in one compiled call
        if c is not None:
            c.rng.standard_normal(out=b.noise)  # type: ignore[union-attr]
        if self.armband is not None:
            carrier, emg_noise = self.armband.draw(n_ticks)
            band = self.armband
            kernel, z = self.emg_filter.compiled_args()
            if faults is None:
                gain, stuck, received = band.gain, _NO_STUCK, _NO_RECEIVED
            else:
                gain, stuck, received = band.gain * faults.gain_scale, faults.stuck, faults.received
                emg_noise *= faults.noise_scale
            emg = (True, STEPS_PER_TICK, self._act_cols, carrier, emg_noise, gain,
                   band.mixing_t, band.offset, kernel, z, stuck, received)  # fmt: skip
        else:
            emg = _NO_EMG
        if self._box[0] is not box:
            self._box = (box, (box.lo, box.hi))
        args = (
            plan,
            b.initial,
            self._ticks_args(b.controls, b.states, b.sensors, n_ticks, t_start, b.patient),
            (
                b.states, b.sensors, b.initial, b.pos, b.controls, device, pdg,
                self._box[1], emg, b.sums, b.emg_sum, b.tip_velocity,
            ),
        )  # fmt: skip
        return IntervalJob(args, t_start, n_ticks, b)

    def _check_reach(self, which: int, row: int, b: SimpleNamespace) -> None:
        """Raise the reference's own error, with its message, for the target
        :func:`rehab_gym.compiled.interval.prepare_interval` found out of reach."""
        if which == interval.REACHABLE:
            return
        bad = b.pos[row] if which == interval.DEVICE_OUT_OF_REACH else b.pos[b.steps + row]
        if which == interval.DEVICE_OUT_OF_REACH:
            self.device.kinematics.inverse(bad)
        elif self.controller is not None:
            self.controller.kin.inverse(bad)
        raise RuntimeError(f"target {bad.tolist()} was found out of reach")

    def interval_summary(
        self, job: IntervalJob, status: int, finite: bool, which: int, row: int
    ) -> IntervalSummary:
        """The summary of the interval of ``job`` (:meth:`interval_job`), from what its
        compiled call returned; raises the reference's error for a target out of reach
        (``which``, ``row``: :func:`rehab_gym.compiled.interval.prepare_interval`'s), and
        :class:`UnstableSimulation` if the loop stopped early."""
        self._check_reach(which, row, job.buffers)
        if status != session_loop.COMPLETED:
            raise UnstableSimulation.near(job.t_start + status * self.dt)
        b, n = job.buffers, job.buffers.steps
        return IntervalSummary.from_sums(
            b.sums, b.emg_sum, n, job.n_ticks if self.armband is not None else 0,
            len(self._act_cols), b.pos[n - 1], b.tip_velocity, finite,
        )  # fmt: skip

    def _buffers(self, n_ticks: int) -> SimpleNamespace:
        """The arrays :meth:`run_interval` fills, kept for intervals of ``n_ticks`` ticks."""
        if n_ticks in self._interval_buffers:
            return self._interval_buffers[n_ticks]
        n, m, c = n_ticks * STEPS_PER_TICK, self.model, self.controller
        rows = n + (6 * n_ticks if c is not None else 0)
        b = SimpleNamespace(
            steps=n, times=np.empty(rows),
            pos=np.empty((rows, 3)), vel=np.empty((rows, 3)), controls=np.zeros((n, m.nu)),
            q_des=np.empty((n, 3)), qd_des=np.empty((n, 3)), initial=np.empty(self._nstate),
            states=np.empty((n, self._nstate)), sensors=np.empty((n, m.nsensordata)),
            sums=np.empty(len(interval.SUMS)), emg_sum=np.empty(self.emg_filter.n_channels),
            tip_velocity=np.empty(3), patient=None, prepare=_NO_PREPARE, noise=None,
        )  # fmt: skip
        if c is not None:
            plan, delay_line, b.prepare, geometry, b.noise = c.interval_args(n_ticks)
            b.patient = (plan, delay_line, geometry)
        if len(self._interval_buffers) >= KEPT_INTERVAL_LENGTHS:
            self._interval_buffers.clear()
        self._interval_buffers[n_ticks] = b
        return b

    def _ticks_args(
        self,
        controls: Array,
        states: Array,
        sensors: Array,
        n_ticks: int,
        t_start: float,
        patient_args: tuple | None,  # type: ignore[type-arg]
    ) -> tuple:  # type: ignore[type-arg]
        """The arguments of :func:`rehab_gym.compiled.session_loop.run_ticks` for the blocks
        of ``n_ticks`` ticks from ``t_start``; ``patient_args``: the plan, the delay line
        and the geometry, ``None`` without a patient."""
        c = self.controller
        if c is not None:
            block, muscles, muscle_act = c.block_ticks, self.index.muscles, self.index.muscle_act
        else:
            patient_args, block = _NO_PATIENT, n_ticks
            muscles = muscle_act = _NO_MUSCLES
        motors, limits, gravity, device_cols = self._kernel_args
        return (
            *self._scene_args, controls, states, sensors, STATE_SPEC,
            n_ticks, STEPS_PER_TICK, block, LIMIT_UPDATE_TICKS, self.dt, t_start, motors,
            limits, gravity, device_cols, self._servo, c is not None, *patient_args,
            self._arm_cols, muscles, muscle_act, self._warning_number, _UNSTABLE_ARRAY,
        )  # fmt: skip

    def _run_compiled(
        self, controls: Array, states: Array, sensors: Array, n_ticks: int, t_start: float,
        patient_args: tuple | None,  # type: ignore[type-arg]
    ) -> None:  # fmt: skip
        """The blocks of :meth:`run` in one compiled call (same arithmetic as the reference);
        ``patient_args`` as for :meth:`_ticks_args`."""
        args = self._ticks_args(controls, states, sensors, n_ticks, t_start, patient_args)
        status = session_loop.run_ticks(*args)
        if status != session_loop.COMPLETED:
            raise UnstableSimulation.near(t_start + status * self.dt)

    def _run_reference(
        self, controls: Array, states: Array, sensors: Array, n_ticks: int, t_start: float
    ) -> None:
        """The blocks of :meth:`run`, readable: Python blocks and ``mj_step`` in Python.

        Every physics step the servos' controls are corrected for the encoders' read-outs
        (:func:`rehab_gym.device.readout.servo_correction`, at the state the step starts
        from) and MuJoCo steps once."""
        d, m = self.data, self.model
        block = self.controller.block_ticks if self.controller is not None else n_ticks
        qadr, dadr, state, kp, kd, quantum, dt, filt = self._servo
        motors = self._motor_ids
        corr = np.empty(3)
        warned = unstable_warnings(d)
        tick = 0
        while tick < n_ticks:
            k = min(block, n_ticks - tick)
            s0, s1 = tick * STEPS_PER_TICK, (tick + k) * STEPS_PER_TICK
            if self.controller is not None:
                exc = self.controller.plan(d, k)
                controls[s0:s1, self.index.muscles] = np.repeat(exc, STEPS_PER_TICK, axis=0)
            for r0 in range(s0, s1, LIMIT_UPDATE_TICKS * STEPS_PER_TICK):
                r1 = min(s1, r0 + LIMIT_UPDATE_TICKS * STEPS_PER_TICK)
                self._shift_torque_limits((r1 - r0) * self.dt)
                for s in range(r0, r1):
                    qpos, qvel = d.qpos, d.qvel
                    q2, qd2 = float(qpos[qadr[1]]), float(qvel[dadr[1]])
                    q = (float(qpos[qadr[0]]), q2, q2 + float(qpos[qadr[2]]))
                    qd = (float(qvel[dadr[0]]), qd2, qd2 + float(qvel[dadr[2]]))
                    servo_correction(state, q, qd, kp, kd, quantum, dt, filt, corr)
                    controls[s, motors] += corr
                    d.ctrl[:] = controls[s]
                    mujoco.mj_step(m, d)
                    mujoco.mj_getState(m, d, states[s], STATE_SPEC)
                    sensors[s] = d.sensordata
                    expected = t_start + (s + 1) * self.dt
                    if unstable_warnings(d) != warned or not abs(d.time - expected) < 0.5 * dt:
                        raise UnstableSimulation.near(t_start + r0 * self.dt)
            if self.controller is not None and k > 1:
                rows = states[s0 + STEPS_PER_TICK - 1 : s1 - 1 : STEPS_PER_TICK]
                self.controller.observe(rows[:, self._arm_qpos_cols], rows[:, self._arm_qvel_cols])
            tick += k

    def _get_state(self) -> Array:
        state = np.empty(self._nstate)
        mujoco.mj_getState(self.model, self.data, state, STATE_SPEC)
        return state

    def _shift_torque_limits(self, horizon: float) -> None:
        """Clamp the servos' PD part so that PD + G(q) stays within the motor limit.

        ``G`` is taken at the state predicted half-way through the coming stretch of
        ``horizon`` seconds (``q + qdot horizon / 2``); plain floats: it runs per stretch.
        """
        qpos, qvel = self.data.qpos, self.data.qvel
        half = 0.5 * horizon
        q2 = float(qpos[self._q2_adr]) + half * float(qvel[self._q2_dof])
        q3 = q2 + float(qpos[self._elbow_adr]) + half * float(qvel[self._elbow_dof])
        g2, g3 = self.device.gravity.at(q2, q3)
        fr = self.model.actuator_forcerange
        for motor, lim, grav in zip(self._motor_ids, self._limits, (0.0, g2, g3), strict=True):
            fr[motor, 0] = -lim - grav
            fr[motor, 1] = lim - grav
