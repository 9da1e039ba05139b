"""One simulated therapy session: device under PD+G, patient's muscles, armband.

The loop runs physics at 1 kHz (MuJoCo's timestep) and the patient's control and the
armband at 200 Hz: every 5 ms "tick" the patient controller sets the muscles'
excitations, then five physics steps follow, each with the PD+G torque recomputed from
the measured device state, and one EMG sample is taken. The same loop serves the
tracking demo, the assessment spiral, the effort map and the environment.

Every random draw (motor noise, EMG) comes from the one generator handed in.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.device.controller import PDGController
from rehab_gym.device.physics import DevicePhysics
from rehab_gym.physiology.emg import Armband
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES, StreamingKernelFilter
from rehab_gym.physiology.muscles import effort_truth
from rehab_gym.physiology.neural import PatientController
from rehab_gym.physiology.patient import Patient
from rehab_gym.scene import SceneIndex, build_scene, place_arm_at_tip
from rehab_gym.trajectories import Trajectory

Array = NDArray[np.float64]

#: physics steps per patient-control / EMG tick (1 kHz / 200 Hz)
STEPS_PER_TICK = 5


#: fields a session records: (name, per-row shape, dtype); device rate first, then ticks
DEVICE_FIELDS = (
    ("time", (), np.float64),  # s
    ("tip", (3,), np.float64),  # (x, y, z) m, MuJoCo's tip site
    ("desired", (3,), np.float64),
    ("q", (3,), np.float64),  # device joints (rad)
    ("q_desired", (3,), np.float64),
    ("torque_command", (3,), np.float64),  # eq. (24) before saturation (N m)
    ("torque", (3,), np.float64),  # applied (N m)
    ("saturated", (3,), np.bool_),  # per joint
)
TICK_FIELDS = (
    ("tick_time", (), np.float64),  # 200 Hz (s)
    ("activation", (8,), np.float64),  # 8 muscles
    ("emg_raw", (8,), np.int8),  # 8 channels (counts)
    ("n_emg", (), np.float64),  # eq. (33) of the filtered channels
    ("emg_filtered", (8,), np.float64),  # 8 channels, eq. (2-4)
)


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
        rng: the episode's generator (motor noise, EMG).
        gains: PD gains of the device (default Table 1's circle gains).
        ts_samples: time constant of the paper's EMG kernel filter (samples).
    """

    def __init__(
        self,
        patient: Patient | None,
        rng: np.random.Generator,
        gains: paper.PDGains | None = None,
        ts_samples: float = DEFAULT_TS_SAMPLES,
    ) -> None:
        self.patient = patient
        self.rng = rng
        self.model = build_scene(patient)
        self.data = mujoco.MjData(self.model)
        self.index = SceneIndex.of(self.model)
        self.device = DevicePhysics(self.model, self.data)
        self.pdg = PDGController(
            gains or paper.pdg_gains("circle"), self.device.gravity, tuple(self.device.torque_limit)
        )
        self.dt = float(self.model.opt.timestep)
        self.tick = STEPS_PER_TICK * self.dt
        if patient is not None:
            self.controller: PatientController | None = PatientController(
                patient, self.model, self.index, rng, period=self.tick
            )
            self.armband: Armband | None = Armband(patient, rng)
        else:
            self.controller = None
            self.armband = None
        self.emg_filter = StreamingKernelFilter(8, ts_samples)
        self.reset()

    def reset(
        self, start_position: Array | None = None, rng: np.random.Generator | None = None
    ) -> None:
        """Device at rest at home (or at ``start_position``); the arm holding the stylus.

        ``rng``, if given, becomes the generator of this episode for every component.
        """
        if rng is not None:
            self.rng = rng
            if self.controller is not None and self.armband is not None:
                self.controller.rng = rng
                self.armband.rng = rng
        if start_position is None:
            self.device.reset()
        else:
            self.device.reset(self.device.kinematics.inverse(start_position))
        if self.patient is not None:
            place_arm_at_tip(self.model, self.data, self.patient, self.index)
            assert self.controller is not None and self.armband is not None
            self.controller.reset(self.data)
            self.armband.reset()
        self.emg_filter.reset()

    @property
    def time(self) -> float:
        return float(self.data.time)

    def effort(self) -> float:
        """Ground-truth effort now: mean squared activation of the muscles."""
        if self.patient is None:
            return 0.0
        return effort_truth(self.data.act[self.index.muscle_act])

    def run(self, trajectory: Trajectory, n_ticks: int, log: SessionLog | None = None) -> None:
        """Advance ``n_ticks`` ticks following ``trajectory`` (absolute session time).

        The desired joint motion of the whole stretch is computed at once (it does not
        depend on the state); the PD+G law (eq. 24) is then evaluated in plain floats at
        every physics step from the measured state, the device's own gravity vector
        included, and MuJoCo clamps the motors at their limits.
        """
        if n_ticks <= 0:
            return
        kin = self.device.kinematics
        d, m = self.data, self.model
        n = n_ticks * STEPS_PER_TICK
        t_start = float(d.time)
        times = t_start + self.dt * np.arange(n)
        des = trajectory(times)
        q_des = kin.inverse(des.position)
        qd_des = kin.joint_velocity(q_des, des.velocity)
        q_log = np.empty((n, 3))
        tip_log = np.empty((n, 3)) if log is not None else None
        cmd_log = np.empty((n, 3))
        n_t = n_ticks if self.armband is not None else 0
        act_log = np.empty((n_t, 8))
        raw_log = np.empty((n_t, 8), np.int8)
        filt_log = np.empty((n_t, 8))
        tick_t = np.empty(n_t)
        # the control law's constants, as floats
        kp1, kp2, kp3 = (float(v) for v in self.pdg.gains.kp)
        kd1, kd2, kd3 = (float(v) for v in self.pdg.gains.kd)
        g = self.device.gravity
        gu = g.g * g.m_u
        gf = g.g * g.m_f
        a1, a2, a3 = (int(v) for v in self.index.device_qpos)
        v1, v2, v3 = (int(v) for v in self.index.device_dof)
        c1, c2, c3 = (int(v) for v in self.index.motors)
        tip_id = self.index.tip_site
        qpos, qvel, ctrl, site = d.qpos, d.qvel, d.ctrl, d.site_xpos
        qd_list = q_des.tolist()
        vd_list = qd_des.tolist()
        cos, sin = math.cos, math.sin
        k = 0
        for tick in range(n_ticks):
            if self.controller is not None:
                ctrl[self.index.muscles] = self.controller.excitation(d, trajectory, float(d.time))
            for _ in range(STEPS_PER_TICK):
                x1 = qpos[a1]
                x2 = qpos[a2]
                x3 = x2 + qpos[a3]  # q3 = q2 + elbow_rel
                w1 = qvel[v1]
                w2 = qvel[v2]
                w3 = w2 + qvel[v3]
                r1, r2, r3 = qd_list[k]
                s1, s2, s3 = vd_list[k]
                c2x, s2x = cos(x2), sin(x2)
                grav2 = gu * (g.c_u * c2x - g.b_u * s2x) + gf * g.l1 * c2x
                grav3 = gf * (g.c_f * cos(x3) - g.b_f * sin(x3))
                u1 = -kp1 * (x1 - r1) - kd1 * (w1 - s1)
                u2 = -kp2 * (x2 - r2) - kd2 * (w2 - s2) + grav2
                u3 = -kp3 * (x3 - r3) - kd3 * (w3 - s3) + grav3
                ctrl[c1] = u1
                ctrl[c2] = u2
                ctrl[c3] = u3
                q_log[k] = (x1, x2, x3)
                cmd_log[k] = (u1, u2, u3)
                if tip_log is not None:
                    tip_log[k] = site[tip_id]
                mujoco.mj_step(m, d)
                k += 1
            if self.armband is not None:
                act = d.act[self.index.muscle_act]
                raw = self.armband.sample(act)
                filt_log[tick] = self.emg_filter.step(np.abs(raw.astype(float)))
                act_log[tick] = act
                raw_log[tick] = raw
                tick_t[tick] = d.time
        if log is None:
            return
        tau, sat = self.pdg.saturate(cmd_log)
        for name, block in (
            ("time", times), ("tip", tip_log), ("desired", des.position), ("q", q_log),
            ("q_desired", q_des), ("torque_command", cmd_log), ("torque", tau),
            ("saturated", sat), ("tick_time", tick_t), ("activation", act_log),
            ("emg_raw", raw_log), ("n_emg", np.sqrt(np.sum(filt_log**2, axis=1))),
            ("emg_filtered", filt_log),
        ):  # fmt: skip
            log.add(name, block)  # type: ignore[arg-type]
