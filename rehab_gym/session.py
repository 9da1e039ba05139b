"""One simulated therapy session: device under PD+G, patient's muscles, armband.

The loop runs physics at 1 kHz (MuJoCo's timestep) and the patient's control and the
armband at 200 Hz: every 5 ms "tick" the patient controller sets the muscles'
excitations, then five physics steps follow, each with the PD+G torque recomputed from
the measured device state, and one EMG sample is taken. The same loop serves the
tracking demo, the assessment spiral, the effort map and the environment.

Every random draw (motor noise, EMG) comes from the one generator handed in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.device.controller import PDGController
from rehab_gym.device.physics import DevicePhysics
from rehab_gym.physiology.emg import Armband
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES, StreamingKernelFilter
from rehab_gym.physiology.neural import PatientController
from rehab_gym.physiology.patient import Patient
from rehab_gym.scene import SceneIndex, build_scene, place_arm_at_tip
from rehab_gym.trajectories import Trajectory

Array = NDArray[np.float64]

#: physics steps per patient-control / EMG tick (1 kHz / 200 Hz)
STEPS_PER_TICK = 5


@dataclass
class SessionLog:
    """What a session records. Device rate: 1 kHz; tick rate: 200 Hz."""

    time: list[float] = field(default_factory=list)  # device rate (s)
    tip: list[Array] = field(default_factory=list)  # (x, y, z) m
    desired: list[Array] = field(default_factory=list)
    q: list[Array] = field(default_factory=list)  # device joints (rad)
    q_desired: list[Array] = field(default_factory=list)
    torque_command: list[Array] = field(default_factory=list)  # eq. (24) before saturation
    torque: list[Array] = field(default_factory=list)  # applied device torque (N m)
    saturated: list[NDArray[np.bool_]] = field(default_factory=list)  # per joint
    tick_time: list[float] = field(default_factory=list)  # 200 Hz (s)
    activation: list[Array] = field(default_factory=list)  # 8 muscles
    emg_raw: list[NDArray[np.int8]] = field(default_factory=list)  # 8 channels (counts)
    n_emg: list[float] = field(default_factory=list)  # eq. (33) of the filtered channels
    emg_filtered: list[Array] = field(default_factory=list)  # 8 channels, eq. (2-4)

    def arrays(self) -> dict[str, NDArray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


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
        act = self.data.act[self.index.muscle_act]
        return float(np.mean(act**2))

    def run(self, trajectory: Trajectory, n_ticks: int, log: SessionLog | None = None) -> None:
        """Advance ``n_ticks`` ticks following ``trajectory`` (absolute session time)."""
        kin = self.device.kinematics
        d = self.data
        for _ in range(n_ticks):
            t0 = float(d.time)
            times = t0 + self.dt * np.arange(STEPS_PER_TICK)
            des = trajectory(times)
            q_des = kin.inverse(des.position)
            qd_des = kin.joint_velocity(q_des, des.velocity)
            if self.controller is not None:
                d.ctrl[self.index.muscles] = self.controller.excitation(d, trajectory, t0)
            for i in range(STEPS_PER_TICK):
                q = self.device.q
                cmd = self.pdg.command(q, self.device.qdot, q_des[i], qd_des[i])
                self.device.set_torque(cmd)
                if log is not None:
                    tau, sat = self.pdg.saturate(cmd)
                    log.time.append(float(d.time))
                    log.tip.append(d.site_xpos[self.index.tip_site].copy())
                    log.desired.append(des.position[i])
                    log.q.append(q)
                    log.q_desired.append(q_des[i])
                    log.torque_command.append(cmd)
                    log.torque.append(tau)
                    log.saturated.append(sat)
                mujoco.mj_step(self.model, d)
            if self.armband is not None:
                act = d.act[self.index.muscle_act].copy()
                raw = self.armband.sample(act)
                s = self.emg_filter.step(np.abs(raw.astype(float)))
                if log is not None:
                    log.tick_time.append(float(d.time))
                    log.activation.append(act)
                    log.emg_raw.append(raw)
                    log.n_emg.append(float(np.sqrt(np.sum(s**2))))
                    log.emg_filtered.append(s.copy())
