"""``RehabCircle-v0``: choose the therapy circle while the robot guides the patient round it."""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.interval import IntervalSummary
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES, kernel_dc_gain
from rehab_gym.physiology.patient import Patient, resolve_patients
from rehab_gym.session import UNSTABLE_WARNINGS, CoupledSession, unstable_warnings
from rehab_gym.task.action_map import ActionMap
from rehab_gym.task.circle_command import CircleCommand, MovingCircle
from rehab_gym.task.reward import RewardWeights, reward_terms

#: observation layout: (name, scale) per entry; values are divided by the scale
OBS_FIELDS: tuple[tuple[str, float], ...] = (
    ("tip_x", 0.1), ("tip_y", 0.1), ("tip_z", 0.1),
    ("tip_vx", 1.0), ("tip_vy", 1.0), ("tip_vz", 1.0),
    ("target_x", 0.1), ("target_y", 0.1), ("target_z", 0.1),
    ("center_x", 1.0), ("center_y", 1.0), ("center_z", 1.0), ("radius", 1.0),
    *((f"emg_{c}", 1.0) for c in range(8)),
    ("n_emg", 1.0), ("n_emg_session_mean", 1.0), ("time", 1.0),
)  # fmt: skip
#: compiled patient scenes an environment keeps (least recently used are dropped): as many
#: as the largest built-in set (``train``), so training on it compiles each scene once
#: and memory stays flat; a larger custom set is bounded by this (rebuilding scenes
#: fragments the heap, so memory then creeps up slowly)
MAX_CACHED_SESSIONS = 64
OBS_BOUND = 10.0


@njit(cache=True)
def _scaled_observation(  # type: ignore[no-untyped-def]
    tip, velocity, target, circle, emg, n_emg, n_emg_session, time_fraction, scales, bound
):  # fmt: skip
    """The observation in :data:`OBS_FIELDS`' order: each value divided by its scale, NaN
    replaced by 0, clipped to ``[-bound, bound]``, as float32 (compiled: it runs for every
    ``env.step``)."""
    raw = np.empty(scales.shape[0])
    raw[0:3], raw[3:6], raw[6:9], raw[9:13], raw[13:21] = tip, velocity, target, circle, emg
    raw[21], raw[22], raw[23] = n_emg, n_emg_session, time_fraction
    out = np.empty(raw.shape[0], np.float32)
    for i in range(raw.shape[0]):
        v = raw[i] / scales[i]
        out[i] = 0.0 if math.isnan(v) else min(max(v, -bound), bound)
    return out


class RehabCircleEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """A therapy session on a simulated haptic robot with a simulated patient.

    ## Description
    A 3-DOF desktop haptic device (Phantom Omni class) guides a seated patient's hand
    round a horizontal circle with the paper's PD+G controller (Table 1 circle gains,
    recomputed every 1 ms). The patient is a muscle-driven arm that follows the guided
    target; an 8-channel armband records EMG at 200 Hz. The policy chooses the circle --
    its centre in the admissible box (Table 4) and its radius -- as the session goes,
    seeing the tip, the circle and the EMG but never the ground-truth effort. The
    prescription is a 0.05 m circle at 10 rad/s; the aim is the least effort at the full
    range of motion. Physics runs at 1 kHz, the patient's control and the EMG at 200 Hz,
    decisions every ``decision_s`` (default 0.1 s).

    ## Action Space
    ``Box(-1, 1, (4,), float32)``, scaled inside the environment to a *target* circle:

    | index | action | maps to | unit |
    |---|---|---|---|
    | 0 | centre x | [-0.07, 0.07] (Table 4 box) | m |
    | 1 | centre y (height) | [-0.06, 0.07] | m |
    | 2 | centre z | [-0.07, 0.065] | m |
    | 3 | radius | [``min_radius``, ``max_radius``] = [0.01, 0.07] | m |

    Out-of-range actions are clipped; NaN or infinite actions raise ``ValueError``. The
    commanded circle moves toward the target at most ``max_center_speed`` (m/s) and
    ``max_radius_rate`` (m/s), so the guided path stays smooth.

    ## Observation Space
    ``Box(-10, 10, (24,), float32)``; each value divided by its scale, then clipped:

    | index | observation | scale | unit |
    |---|---|---|---|
    | 0-2 | tip position x, y, z | 0.1 | m |
    | 3-5 | tip velocity | 1 | m/s |
    | 6-8 | guided target position | 0.1 | m |
    | 9-11 | commanded centre, box-normalised to [-1, 1] | - | - |
    | 12 | commanded radius, normalised to [-1, 1] over [min, max] | - | - |
    | 13-20 | filtered EMG per channel (eq. 2-4), mean over the interval | MVC | fraction |
    | 21 | N_EMG (eq. 33), mean over the interval | MVC | fraction |
    | 22 | N_EMG, mean over the session so far | MVC | fraction |
    | 23 | session time / ``session_s`` | - | - |

    "MVC" is the patient's filtered EMG at maximal voluntary contraction (a per-patient
    calibration the armband provides). No ground truth is observed.

    ## Rewards
    ``reward = -(w_effort * effort + w_tracking * tracking + w_range * range_shortfall +
    w_box * outside_box)`` with the weights of ``reward_weights``
    (:class:`~rehab_gym.task.reward.RewardWeights`: 10, 0.05, 2, 5): effort is the
    interval's mean N_EMG as a fraction of MVC; tracking the RMS tip error in mm;
    range_shortfall ``max(0, 0.05 - r) / 0.05``; outside_box the fraction of the interval
    the guided target was outside Table 4's box. ``info`` holds every term
    (``reward_terms``), the ground-truth effort ``effort_truth`` (mean squared muscle
    activation, for evaluation only), the circle, tracking error, device force and
    saturation.

    ## Starting State
    A patient is drawn (with the episode's generator) from ``patients``;
    ``reset(options={"patient": "test-003"})`` picks one instead. The circle starts as
    the prescription at the origin; device and arm start at rest with the tip on its
    first point.

    ## Episode End
    * Termination: never (a session has no failure state).
    * Truncation: after ``session_s`` seconds of session time, or at once if the physics
      becomes unstable (``info["truncation_reason"]`` says why; observations stay finite).

    ## Arguments
    | argument | default | description |
    |---|---|---|
    | ``patients`` | ``"train"`` | a set (train, validation, test), an id, or a ``Patient`` |
    | ``session_s`` | ``60.0`` | session length (s) |
    | ``decision_s`` | ``0.1`` | time between decisions (s); a multiple of 5 ms |
    | ``prescribed_radius`` | ``0.05`` | the prescription's radius (m) |
    | ``omega`` | ``10.0`` | angular speed of the circle (rad/s) |
    | ``min_radius`` | ``0.01`` | smallest commandable radius (m) |
    | ``max_radius`` | ``0.07`` | largest commandable radius (m) |
    | ``max_center_speed`` | ``0.02`` | rate limit of the centre (m/s) |
    | ``max_radius_rate`` | ``0.01`` | rate limit of the radius (m/s) |
    | ``reward_weights`` | ``None`` | a ``RewardWeights``; ``None`` gives its defaults |
    | ``ts_samples`` | ``10.0`` | the paper's kernel time constant Ts (EMG samples) |
    | ``render_mode`` | ``None`` | ``"rgb_array"`` renders offscreen (MUJOCO_GL=egl) |
    | ``compiled`` | ``True`` | compiled decisions; ``False``: the reference form (same numbers) |

    ## Version History
    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        patients: str | Patient = "train",
        session_s: float = 60.0,
        decision_s: float = 0.1,
        prescribed_radius: float = 0.05,
        omega: float = 10.0,
        min_radius: float = 0.01,
        max_radius: float = 0.07,
        max_center_speed: float = 0.02,
        max_radius_rate: float = 0.01,
        reward_weights: RewardWeights | None = None,
        ts_samples: float = DEFAULT_TS_SAMPLES,
        render_mode: str | None = None,
        compiled: bool = True,
    ) -> None:
        self._pool = resolve_patients(patients)
        for name, value in (
            ("session_s", session_s), ("decision_s", decision_s), ("omega", omega),
            ("prescribed_radius", prescribed_radius), ("min_radius", min_radius),
            ("max_radius", max_radius), ("max_center_speed", max_center_speed),
            ("max_radius_rate", max_radius_rate), ("ts_samples", ts_samples),
        ):  # fmt: skip
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        ticks = decision_s / 0.005
        if abs(ticks - round(ticks)) > 1e-9:
            raise ValueError(f"decision_s must be a multiple of 0.005 s, got {decision_s}")
        if not min_radius <= prescribed_radius <= max_radius:
            raise ValueError(
                f"prescribed_radius {prescribed_radius} must lie in [min_radius, max_radius]"
                f" = [{min_radius}, {max_radius}]"
            )
        if decision_s > session_s:
            raise ValueError(f"decision_s {decision_s} exceeds session_s {session_s}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.session_s = float(session_s)
        self.decision_s = float(decision_s)
        self.ticks_per_decision = round(ticks)
        self.prescribed_radius = float(prescribed_radius)
        self.omega = float(omega)
        self.min_radius, self.max_radius = float(min_radius), float(max_radius)
        self.max_center_speed = float(max_center_speed)
        self.max_radius_rate = float(max_radius_rate)
        self.reward_weights = reward_weights or RewardWeights()
        self.ts_samples = float(ts_samples)
        self.render_mode = render_mode
        self.compiled = bool(compiled)
        self.box = paper.admissible_box()
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (len(OBS_FIELDS),), np.float32)
        self._scales = np.array([s for _, s in OBS_FIELDS])
        self._action_map = ActionMap(
            self.box, self.min_radius, self.max_radius, self.prescribed_radius,
            self.session_s, self.decision_s,
        )  # fmt: skip
        self._sessions: OrderedDict[str, CoupledSession] = OrderedDict()
        self._renderer: Any = None
        self.patient: Patient | None = None
        self.session: CoupledSession | None = None
        self.command: CircleCommand | None = None

    # -- action scaling ---------------------------------------------------------------
    @property
    def action_map(self) -> ActionMap:
        """Actions <-> circles, with the session's timing (policies plan with it)."""
        return self._action_map

    # -- gymnasium API ----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        patient = (
            self._pool[int(rng.integers(len(self._pool)))] if len(self._pool) > 1 else self._pool[0]
        )
        if options and "patient" in options:
            patient = resolve_patients(options["patient"])[0]
        self.patient = patient
        self.session = self._session_for(patient)
        self.command = CircleCommand(
            np.zeros(3), self.prescribed_radius, self.max_center_speed, self.max_radius_rate
        )
        start = MovingCircle(
            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.prescribed_radius, 0.0, 0.0, self.omega
        )
        self.session.reset(start(0.0).position, rng=rng)
        self._mvc = self.session.armband.mvc_amplitude() * kernel_dc_gain(self.ts_samples)  # type: ignore[union-attr]
        self._mvc_norm = float(np.linalg.norm(self._mvc))
        self._n_emg_sum = 0.0
        self._n_decisions = 0
        self._last = {
            "emg": np.zeros(8), "n_emg": 0.0, "target": start(0.0).position,
            "velocity": self.session.device.tip_velocity,
        }  # fmt: skip
        return self._observation(), {"patient": patient.patient_id}

    def _session_for(self, patient: Patient) -> CoupledSession:
        """The compiled scene of ``patient``, kept for the :data:`MAX_CACHED_SESSIONS` most
        recently used patients (compiling one takes ~10 ms; keeping all of a large set would
        let memory grow with the set). A new, a kept and a rebuilt session behave alike: the
        episode's generator is handed over only by the reset that follows."""
        key = patient.patient_id
        if key in self._sessions:
            self._sessions.move_to_end(key)
        else:
            # built with a generator of its own: the episode's generator goes only to the
            # reset that follows, so a new session and a kept one draw the same streams
            self._sessions[key] = CoupledSession(
                patient, np.random.default_rng(0), ts_samples=self.ts_samples,
                compiled=self.compiled,
            )  # fmt: skip
            while len(self._sessions) > MAX_CACHED_SESSIONS:
                self._sessions.popitem(last=False)
        return self._sessions[key]

    def step(
        self, action: NDArray[np.floating]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        if self.session is None or self.command is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {a.shape}")
        if not all(map(math.isfinite, a.tolist())):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        target_center, target_radius = self.action_map.to_circle(a)
        s = self.session
        t0 = s.time
        path = self.command.plan(target_center, target_radius, t0, self.decision_s, self.omega)
        reason = None
        try:
            summary = s.run_interval(path, self.ticks_per_decision, self.box)
        except Exception as exc:  # a failure of the physics ends the session, it is not a crash
            reason = f"simulation failed: {type(exc).__name__}: {exc}"
            summary = IntervalSummary.empty()
        if reason is None and not summary.finite_state:
            reason = "physics diverged (non-finite state)"
        if reason is None and unstable_warnings(s.data) > 0:  # MuJoCo then resets the state
            bad = next(w for w in UNSTABLE_WARNINGS if s.data.warning[w].number > 0)
            reason = f"MuJoCo warning {bad.name}: the simulation became unstable"
        obs, reward, info = self._score(summary, reason)
        truncated = reason is not None or s.time >= self.session_s - 1e-9
        return obs, reward, False, truncated, info

    def _score(self, summary: IntervalSummary, reason: str | None):  # type: ignore[no-untyped-def]
        assert self.command is not None and self.session is not None
        n_emg = summary.n_emg_mean / self._mvc_norm
        emg = summary.emg_mean / self._mvc
        self._n_emg_sum += n_emg
        self._n_decisions += 1
        tracking_mm = summary.tracking_rmse_m * 1e3
        reward, terms = reward_terms(
            self.reward_weights,
            effort=n_emg,
            tracking_mm=tracking_mm,
            radius=self.command.radius,
            prescribed_radius=self.prescribed_radius,
            outside_fraction=summary.outside_fraction,
        )
        velocity = summary.tip_velocity if summary.steps else self.session.device.tip_velocity
        self._last = {
            "emg": emg, "n_emg": n_emg, "target": summary.last_desired, "velocity": velocity
        }  # fmt: skip
        obs = self._observation()
        if not np.isfinite(reward):
            reward, reason = -100.0, reason or "non-finite reward"
        info: dict[str, Any] = {
            "patient": self.patient.patient_id if self.patient else None,
            "reward_terms": terms,
            "effort_truth": summary.effort_truth,
            "n_emg_mvc": n_emg,
            "tracking_rmse_mm": tracking_mm,
            "tracking_rmse_xyz_mm": [v * 1e3 for v in summary.tracking_rmse_xyz_m],
            "center_m": self.command.center.tolist(),
            "radius_m": float(self.command.radius),
            "outside_box_fraction": summary.outside_fraction,
            "peak_force_n": summary.peak_force_n if reason is None else 0.0,
            "saturation_fraction": summary.saturation_fraction,
            "session_time_s": float(self.session.time),
        }
        if reason is not None:
            info["truncation_reason"] = reason
        return obs, float(reward), info

    def _observation(self) -> NDArray[np.float32]:
        assert self.session is not None and self.command is not None
        s, last = self.session, self._last
        return _scaled_observation(
            s.device.tip_position, last["velocity"], last["target"],
            self.action_map.circle_to_action(self.command.center, self.command.radius),
            last["emg"], float(last["n_emg"]), self._n_emg_sum / max(self._n_decisions, 1),
            s.time / self.session_s, self._scales, OBS_BOUND,
        )  # fmt: skip

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array" or self.session is None:
            return None
        from rehab_gym.envs.rendering import render_frame

        if self._renderer is None or self._renderer.model is not self.session.model:
            from rehab_gym.envs.rendering import SceneRenderer

            self._renderer = SceneRenderer(self.session.model)
        return render_frame(self._renderer, self.session, self.command, self._last["n_emg"])

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
