"""What both ``RehabCircle`` versions share: a therapy session stepped decision by decision.

:class:`TherapySessionEnv` holds the patients, their compiled scenes, the session loop,
the rate-limited circle, the observation and the handling of failures. A version
(:mod:`rehab_gym.envs.rehab_circle_v0`, :mod:`rehab_gym.envs.rehab_circle_v1`) adds its
action map (what an action means), its observation fields and its reward terms, and
documents them in its class docstring.

Failures never pay. Every commandable circle is in reach by construction (the action
maps keep it within :data:`~rehab_gym.task.action_map.REACH_MARGIN_M` of Table 4's box,
and a patient who cannot reach that region is refused at reset). A failure that remains
(the physics diverging) ends the episode with ``terminated=True``, the reason in
``info["termination_reason"]``, ``info["failed"] = True`` and a reward of
:func:`~rehab_gym.task.reward.failure_cost`: no less than the worst completed step's
cost for every step cut short.

Both ends of a session are terminations, not truncations: the session's length is part
of the task (the observation carries the session's time), and nothing follows its last
decision, so there is no future return to estimate; a failure's cost already charges
every step it cut short. (Earlier releases made both truncations, so that SB3 added an
estimated value of the last observation to the last reward, and to a failure's cost.)
``truncated`` is gymnasium's ``TimeLimit``'s alone, when a ``max_episode_steps`` is given.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.compiled import session_loop
from rehab_gym.device.kinematics import DeviceKinematics
from rehab_gym.faults import FaultPlan, IntervalFaults, SensorFaults
from rehab_gym.interval import IntervalSummary
from rehab_gym.physiology.arm import ArmKinematics
from rehab_gym.physiology.emg_filter import kernel_dc_gain
from rehab_gym.physiology.patient import Patient, resolve_patients
from rehab_gym.session import UNSTABLE_WARNINGS, CoupledSession, IntervalJob, unstable_warnings
from rehab_gym.task.action_map import ActionMap, CenterActionMap
from rehab_gym.task.circle_command import CircleCommand, MovingCircle
from rehab_gym.task.reward import RewardWeights, failure_cost, reward_terms

#: compiled patient scenes an environment keeps (least recently used are dropped): as many
#: as the largest built-in set (``train``), so training on it compiles each scene once
#: and memory stays flat; a larger custom set is bounded by this (rebuilding scenes
#: fragments the heap, so memory then creeps up slowly)
MAX_CACHED_SESSIONS = 64
OBS_BOUND = 10.0
#: the least distance (m) between a commandable point and the edge of a reach: the
#: guided target is also evaluated a few milliseconds before and after an interval
#: (the patient's delayed and planned times), where a moving circle extrapolates by
#: at most (0.02 m/s + 0.01 m/s) x 0.07 s, about 2 mm
REACH_SLACK_M = 0.005
#: ``info["termination_reason"]`` of a session that ran its full length
SESSION_END = "session_end"
#: the patient's control and EMG tick (s)
TICK_S = 0.005
#: the shortest kernel time constant the environments take (EMG samples): the kernel's
#: weight of the last sample, about ``exp(-1/Ts)``, is 4.5e-5 here and underflows the
#: squares of the filtered EMG below about 0.0025 (the paper's Ts: 10 samples)
MIN_TS_SAMPLES = 0.1
#: the validity mask the observation carries when faults are on (1 valid, 0 not),
#: before its last three entries
MASK_FIELDS = (*((f"emg_valid_{c}", 1.0) for c in range(8)), ("tip_valid", 1.0))


def observation_fields(circle: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    """The observation layout ``(name, scale)`` with the version's circle entries
    ``circle`` (each of scale 1: they are normalised already)."""
    return (
        ("tip_x", 0.1), ("tip_y", 0.1), ("tip_z", 0.1),
        ("tip_vx", 1.0), ("tip_vy", 1.0), ("tip_vz", 1.0),
        ("target_x", 0.1), ("target_y", 0.1), ("target_z", 0.1),
        *((name, 1.0) for name in circle),
        *((f"emg_{c}", 1.0) for c in range(8)),
        ("n_emg", 1.0), ("n_emg_session_mean", 1.0), ("time", 1.0),
    )  # fmt: skip


@njit(cache=True, nogil=True)
def _scaled_observation(  # type: ignore[no-untyped-def]
    tip, velocity, target, circle, emg, n_emg, n_emg_session, time_fraction, scales, bound
):  # fmt: skip
    """The observation in :func:`observation_fields`' order: each value divided by its
    scale, NaN replaced by 0, clipped to ``[-bound, bound]``, as float32 (compiled: it
    runs for every ``env.step``). ``circle`` holds the version's circle entries."""
    k = circle.shape[0]
    raw = np.empty(scales.shape[0])
    raw[0:3], raw[3:6], raw[6:9], raw[9 : 9 + k] = tip, velocity, target, circle
    raw[9 + k : 17 + k] = emg
    raw[17 + k], raw[18 + k], raw[19 + k] = n_emg, n_emg_session, time_fraction
    out = np.empty(raw.shape[0], np.float32)
    for i in range(raw.shape[0]):
        v = raw[i] / scales[i]
        out[i] = 0.0 if math.isnan(v) else min(max(v, -bound), bound)
    return out


#: the keys ``reset``'s ``options`` may hold (``reset_mask`` is the vector env's own)
RESET_OPTIONS = ("patient",)


def patient_of(spec: Any) -> Any:
    """``spec`` as :func:`resolve_patients` takes it: a mapping of every field of
    :class:`Patient` (what a spec's JSON round trip makes of a ``Patient``; its lists as
    tuples) becomes that ``Patient``, and one of ``patient_id`` alone that id; anything
    else is passed on as it is. A partial mapping is refused: it would make a patient of
    defaults under a built-in patient's name."""
    if not isinstance(spec, Mapping):
        return spec
    if set(spec) == {"patient_id"}:  # the id alone: that patient, as its name would
        return spec["patient_id"]
    names = {f.name for f in dataclasses.fields(Patient)} - {"extra"}
    unknown = sorted(set(spec) - names - {"extra"})
    missing = sorted(names - set(spec))
    problems = [f"unknown field(s) {', '.join(map(repr, unknown))}"] if unknown else []
    if missing:
        problems.append(f"no {', '.join(missing)}")
    if problems:
        raise ValueError(
            "a patient given as a mapping takes every field of Patient (as a spec's JSON "
            f"writes it) or patient_id alone; this one has {' and '.join(problems)}"
        )
    return Patient(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()})


def check_positive(name: str, value: Any) -> None:
    """Refuse ``value`` unless it is a finite real number above 0 (a Python or NumPy
    int or float; not a bool), naming ``name``."""
    if (
        isinstance(value, bool | np.bool_)
        or not isinstance(value, numbers.Real)
        or not (math.isfinite(value) and value > 0)
    ):
        raise ValueError(f"{name} must be a positive number, got {value!r}")


def run_job(job: IntervalJob) -> tuple[int, bool, int, int] | Exception:
    """The compiled call of an interval's ``job``
    (:func:`rehab_gym.compiled.session_loop.run_interval`, which holds no GIL but for
    the typing of its arguments): what it returns (status, finiteness and the plan's
    reach), or the exception it raised, returned rather than raised."""
    try:
        return session_loop.run_interval(*job.args)  # type: ignore[no-any-return]
    except Exception as exc:
        return exc


def _failed(exc: Exception) -> str:
    """Why an interval failed, for ``info["termination_reason"]``."""
    return f"simulation failed: {type(exc).__name__}: {exc}"


def reach_problem(box: Any, device: DeviceKinematics, arm: ArmKinematics | None) -> str | None:
    """Why some point of ``box`` is out of the device's or the arm's reach (with
    :data:`REACH_SLACK_M` to spare), or ``None`` if every point is reachable.

    Each reach is a spherical shell about a shoulder (the device's links of equal length
    make its inner radius 0); a ball holds a box when it holds the box's eight corners,
    and the shell's hole misses the box when the box's nearest point is outside it.
    """
    corners = box.corners()
    far = float(np.max(np.linalg.norm(corners - device.shoulder, axis=1)))
    if far > device.l1 + device.l2 - REACH_SLACK_M:
        return (
            f"the commandable region reaches {far:.3f} m from the device's shoulder, "
            f"beyond its {device.l1 + device.l2:.3f} m links"
        )
    if arm is not None:
        s = np.asarray(arm.shoulder)
        far = float(np.max(np.linalg.norm(corners - s, axis=1)))
        near = float(box.distance_outside(s))
        if far > arm.upper + arm.lower - REACH_SLACK_M:
            return (
                f"the commandable region reaches {far:.3f} m from the patient's shoulder, "
                f"beyond the arm's {arm.upper + arm.lower:.3f} m"
            )
        if near < abs(arm.upper - arm.lower) + REACH_SLACK_M:
            return f"the commandable region comes within {near:.3f} m of the patient's shoulder"
    return None


class TherapySessionEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """The machinery of both versions (see the module docstring); not registered itself.

    Subclasses set :attr:`action_map` (an :class:`ActionMap` or
    :class:`CenterActionMap`), :attr:`OBS_FIELDS` (from :func:`observation_fields`) and
    :attr:`REWARD_TERMS`, and call :meth:`_setup` at the end of their ``__init__``.
    """

    #: the class's; each instance's ``render_fps`` is its own 1 / ``decision_s``
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}
    OBS_FIELDS: ClassVar[tuple[tuple[str, float], ...]]
    REWARD_TERMS: ClassVar[tuple[str, ...]]
    action_map: ActionMap | CenterActionMap

    def _init_common(
        self,
        *,
        patients: str | Patient,
        session_s: float,
        decision_s: float,
        prescribed_radius: float,
        omega: float,
        max_center_speed: float,
        max_radius_rate: float,
        reward_weights: Any,
        ts_samples: float,
        render_mode: str | None,
        compiled: bool,
        faults: Any = None,
    ) -> None:
        """Check and keep the arguments both versions take (before anything is built)."""
        self._pool = resolve_patients(patient_of(patients))
        for name, value in (
            ("session_s", session_s), ("decision_s", decision_s), ("omega", omega),
            ("prescribed_radius", prescribed_radius), ("max_center_speed", max_center_speed),
            ("max_radius_rate", max_radius_rate), ("ts_samples", ts_samples),
        ):  # fmt: skip
            check_positive(name, value)
        # Python floats from here on: a NumPy float32 would keep its own arithmetic
        session_s, decision_s, omega = float(session_s), float(decision_s), float(omega)
        prescribed_radius, ts_samples = float(prescribed_radius), float(ts_samples)
        max_center_speed, max_radius_rate = float(max_center_speed), float(max_radius_rate)
        if ts_samples < MIN_TS_SAMPLES:
            raise ValueError(
                f"ts_samples must be at least {MIN_TS_SAMPLES} samples, got {ts_samples!r}: "
                "below that the kernel weighs the last sample by about exp(-1/Ts), and the "
                "filtered EMG and its MVC reference vanish in floating point"
            )
        ticks = decision_s / 0.005
        # a whole number of 5 ms control ticks, at least one (a shorter decision would run
        # no physics at all)
        if round(ticks) < 1 or abs(ticks - round(ticks)) > 1e-9:
            raise ValueError(f"decision_s must be a positive multiple of 0.005 s, got {decision_s}")
        if decision_s > session_s:
            raise ValueError(f"decision_s {decision_s} exceeds session_s {session_s}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.reward_weights = RewardWeights.coerce(reward_weights, self.REWARD_TERMS)
        # a frame per decision: a video of the session plays at its own speed
        self.metadata = {**self.metadata, "render_fps": 1.0 / decision_s}  # type: ignore[misc]
        self.session_s = float(session_s)
        self.decision_s = float(decision_s)
        self.ticks_per_decision = round(ticks)
        #: decisions in a full session (600 by default: ``rehab_gym.MAX_EPISODE_STEPS``)
        self.max_decisions = math.ceil(self.session_s / self.decision_s - 1e-9)
        self.prescribed_radius = float(prescribed_radius)
        self.omega = float(omega)
        self.max_center_speed = float(max_center_speed)
        self.max_radius_rate = float(max_radius_rate)
        self.ts_samples = float(ts_samples)
        self.render_mode = render_mode
        self.compiled = bool(compiled)
        #: the sensors' faults (:mod:`rehab_gym.faults`), ``None`` when off
        self.faults = SensorFaults.coerce(faults)
        self.box = paper.admissible_box()

    def _setup(self) -> None:
        """Spaces, scales and empty state, once :attr:`action_map` is set."""
        problem = reach_problem(self.action_map.reach, DeviceKinematics(), None)
        if problem is not None:  # the device is fixed: this is a bug, not a user error
            raise RuntimeError(problem)
        n = self.action_map.action_dim
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        #: this instance's observation layout: the version's; with faults on, the validity
        #: mask (:data:`MASK_FIELDS`) goes before its last three entries (N_EMG, its
        #: session mean, time), so those keep their places counted from the end
        self.obs_fields = self.OBS_FIELDS
        if self.faults is not None:
            self.obs_fields = self.OBS_FIELDS[:-3] + MASK_FIELDS + self.OBS_FIELDS[-3:]
        self.observation_space = spaces.Box(
            -OBS_BOUND, OBS_BOUND, (len(self.obs_fields),), np.float32
        )
        self._scales = np.array([s for _, s in self.OBS_FIELDS])
        self._fault_plan: FaultPlan | None = None
        self._interval_faults: IntervalFaults | None = None
        self._sessions: OrderedDict[str, CoupledSession] = OrderedDict()
        self._reachable: dict[str, str | None] = {}
        self._renderer: Any = None
        self.patient: Patient | None = None
        self.session: CoupledSession | None = None
        self.command: CircleCommand | None = None

    # -- gymnasium API ----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        chosen = self._option_patient(options)  # checked before anything changes
        super().reset(seed=seed)
        rng = self.np_random
        patient = (
            self._pool[int(rng.integers(len(self._pool)))] if len(self._pool) > 1 else self._pool[0]
        )
        if chosen is not None:
            patient = chosen
        self._check_reach(patient)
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
        self._worst_step_cost = 0.0
        self._last = {
            "emg": np.zeros(8), "n_emg": 0.0, "target": start(0.0).position,
            "velocity": self.session.device.tip_velocity,
            "tip": self.session.device.tip_position, "valid": np.ones(len(MASK_FIELDS)),
        }  # fmt: skip
        if self.faults is not None:  # a stream of its own: the other draws stay the same
            self._fault_plan = self.faults.plan(
                rng.spawn(1)[0], self.session_s, TICK_S, self.decision_s
            )
        return self._observation(), {"patient": patient.patient_id}

    @staticmethod
    def _option_patient(options: dict[str, Any] | None) -> Patient | None:
        """The patient ``reset``'s ``options`` name (``None``: none), or the error that
        reset raises for options it does not take."""
        if not options:
            return None
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {', '.join(map(repr, unknown))}; the options "
                f"are {', '.join(map(repr, RESET_OPTIONS))}"
            )
        if "patient" not in options:
            return None
        try:
            chosen = resolve_patients(patient_of(options["patient"]))
        except ValueError as err:
            raise ValueError(f"options['patient']: {err}") from None
        if len(chosen) != 1:
            raise ValueError(
                f"options['patient'] must name one patient, got {options['patient']!r}, "
                f"a set of {len(chosen)} (give the set as the env's patients to draw from it)"
            )
        return chosen[0]

    def _check_reach(self, patient: Patient) -> None:
        """Refuse a patient whose arm cannot reach every commandable circle."""
        key = patient.fingerprint
        if key not in self._reachable:
            self._reachable[key] = reach_problem(
                self.action_map.reach, DeviceKinematics(), ArmKinematics.for_patient(patient)
            )
        if self._reachable[key] is not None:
            raise ValueError(f"patient {patient.patient_id}: {self._reachable[key]}")

    def _session_for(self, patient: Patient) -> CoupledSession:
        """The compiled scene of ``patient``, kept for the :data:`MAX_CACHED_SESSIONS` most
        recently used patients (compiling one takes ~10 ms; keeping all of a large set would
        let memory grow with the set). A new, a kept and a rebuilt session behave alike: the
        episode's generator is handed over only by the reset that follows."""
        # by every parameter: two patients of one id (a custom patient named like a
        # built-in one, or a sweep of one id) are two scenes
        key = patient.fingerprint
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
        path = self._begin_step(action)
        summary, reason = self._simulate(path)
        return self._finish_step(summary, reason)

    # A step in three parts, so that a batch of environments
    # (:class:`rehab_gym.envs.vector.RehabCircleVectorEnv`) can run the middle one's
    # compiled call on threads; run in this order they are ``step`` itself.
    def _begin_step(self, action: NDArray[np.floating]) -> Any:
        """Check ``action`` and plan the interval's path from the session's time."""
        a = self._check_action(action)
        assert self.session is not None and self.command is not None
        target_center, target_radius = self.action_map.to_circle(a)
        t0 = self.session.time
        return self.command.plan(target_center, target_radius, t0, self.decision_s, self.omega)

    def _check_action(self, action: NDArray[np.floating]) -> NDArray[np.float64]:
        """``action`` as float64, or the error a step with it raises (nothing changed)."""
        if self.session is None or self.command is None:
            raise RuntimeError("call reset() before step()")
        n = self.action_map.action_dim
        a = np.asarray(action, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"action must have shape ({n},), got {a.shape}")
        if not all(map(math.isfinite, a.tolist())):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        return a

    def _simulate(self, path: Any) -> tuple[IntervalSummary, str | None]:
        """Run the decision interval along ``path``: its summary, and why it failed
        (``None`` if it did not)."""
        s = self.session
        assert s is not None
        faults = self._next_faults()
        try:
            summary = s.run_interval(path, self.ticks_per_decision, self.box, faults)
        except Exception as exc:  # a failure of the physics ends the session, it is not a crash
            return IntervalSummary.empty(), _failed(exc)
        return self._checked(summary)

    def _next_faults(self) -> IntervalFaults | None:
        """The sensor faults of the coming interval's ticks (``None`` without faults)."""
        faults = None
        if self._fault_plan is not None:
            tick0 = self._n_decisions * self.ticks_per_decision
            faults = self._fault_plan.interval(tick0, self.ticks_per_decision)
        self._interval_faults = faults
        return faults

    # ``_simulate`` in three parts (the middle one :func:`run_job`), so that a batch runs
    # the compiled middle of every environment's interval at the same time
    # (:class:`rehab_gym.envs.vector.RehabCircleVectorEnv`); each part touches only this
    # environment's own session, and in this order they give what ``_simulate`` gives.
    def _start_interval(
        self, path: Any
    ) -> tuple[IntervalJob | None, tuple[IntervalSummary, str | None] | None]:
        """The interval's job for its compiled call (:meth:`CoupledSession.interval_job`),
        or, with no job, what :meth:`_simulate` returns: a session that is not compiled
        runs its whole interval here, and one that failed before the call says why."""
        s = self.session
        assert s is not None
        if not s.compiled:
            return None, self._simulate(path)
        faults = self._next_faults()
        try:
            return s.interval_job(path, self.ticks_per_decision, self.box, faults), None
        except Exception as exc:
            return None, (IntervalSummary.empty(), _failed(exc))

    def _end_interval(
        self, job: IntervalJob, ran: tuple[int, bool, int, int] | Exception
    ) -> tuple[IntervalSummary, str | None]:
        """:meth:`_simulate`'s return, from what :func:`run_job` of ``job`` returned."""
        assert self.session is not None
        try:
            if isinstance(ran, Exception):
                raise ran
            summary = self.session.interval_summary(job, *ran)
        except Exception as exc:
            return IntervalSummary.empty(), _failed(exc)
        return self._checked(summary)

    def _checked(self, summary: IntervalSummary) -> tuple[IntervalSummary, str | None]:
        """``summary`` of an interval that ran, and why it failed if its end state did."""
        s = self.session
        assert s is not None
        reason = None
        if not summary.finite_state:
            reason = "physics diverged (non-finite state)"
        elif unstable_warnings(s.data) > 0:  # MuJoCo then resets the state
            bad = next(w for w in UNSTABLE_WARNINGS if s.data.warning[w].number > 0)
            reason = f"MuJoCo warning {bad.name}: the simulation became unstable"
        return summary, reason

    def _finish_step(
        self, summary: IntervalSummary, reason: str | None
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Score the interval: ``step``'s five returns."""
        assert self.session is not None
        obs, reward, info = self._score(summary, reason)
        # the session ends after its whole number of decisions, counted, not read off the
        # accumulated physics time, so it ends exactly after ``max_decisions``
        if "termination_reason" not in info and self._n_decisions >= self.max_decisions:
            info["termination_reason"] = SESSION_END
        terminated = "termination_reason" in info
        return obs, reward, terminated, False, info

    def _score(self, summary: IntervalSummary, reason: str | None):  # type: ignore[no-untyped-def]
        assert self.command is not None and self.session is not None
        faults = self._interval_faults if self.faults is not None else None
        decision = self._n_decisions
        if summary.steps and summary.ticks and summary.emg_samples == 0:
            # every packet of the interval was lost: the readings of the last one stand
            n_emg, emg = float(self._last["n_emg"]), np.array(self._last["emg"])
        else:
            n_emg = summary.n_emg_mean / self._mvc_norm
            emg = summary.emg_mean / self._mvc
        self._n_emg_sum += n_emg
        self._n_decisions += 1
        tracking_mm = summary.tracking_rmse_m * 1e3
        reward, terms = reward_terms(
            self.reward_weights,
            n_emg_mvc=n_emg,
            tracking_mm=tracking_mm,
            radius=self.command.radius,
            prescribed_radius=self.prescribed_radius,
            outside_fraction=summary.outside_fraction,
            terms=self.REWARD_TERMS,
        )
        if reason is None and not math.isfinite(reward):
            reason = "non-finite reward"
        if reason is None:
            self._worst_step_cost = max(self._worst_step_cost, -reward)
        else:  # the session ends here: charge every step it cut short (this one included,
            # counted as the session's end is, not read off the physics clock)
            left = self.max_decisions - decision
            reward = -failure_cost(
                self.reward_weights, self._worst_step_cost, left, self.REWARD_TERMS
            )
        velocity = summary.tip_velocity if summary.steps else self.session.device.tip_velocity
        tip = self.session.device.tip_position
        valid = np.ones(len(MASK_FIELDS))
        fault_counts: dict[str, Any] | None = None
        if self._fault_plan is not None:
            tip_ok = decision >= len(self._fault_plan.tip_ok) or bool(
                self._fault_plan.tip_ok[decision]
            )
            if not tip_ok:  # the reading did not arrive: the last one that did stands
                tip, velocity = self._last["tip"], self._last["velocity"]
            fault_counts = {"tip_dropout": not tip_ok}
            if faults is not None and summary.steps:
                valid[:8] = faults.channel_valid()
                fault_counts.update(faults.counts())
            valid[8] = float(tip_ok)
        self._last = {
            "emg": emg, "n_emg": n_emg, "target": summary.last_desired, "velocity": velocity,
            "tip": tip, "valid": valid,
        }  # fmt: skip
        obs = self._observation()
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
            "failed": reason is not None,
        }
        if fault_counts is not None:
            info["faults"] = fault_counts
        if reason is not None:
            info["termination_reason"] = reason
        return obs, float(reward), info

    def _observation(self) -> NDArray[np.float32]:
        assert self.session is not None and self.command is not None
        s, last = self.session, self._last
        circle = np.array(self.action_map.observed_circle(self.command.center, self.command.radius))
        obs = _scaled_observation(
            last["tip"], last["velocity"], last["target"], circle,
            last["emg"], float(last["n_emg"]), self._n_emg_sum / max(self._n_decisions, 1),
            s.time / self.session_s, self._scales, OBS_BOUND,
        )  # fmt: skip
        if self.faults is None:
            return obs
        return np.concatenate([obs[:-3], last["valid"].astype(np.float32), obs[-3:]])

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

    # -- copying ----------------------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        """For ``copy.deepcopy`` and pickling: a copy continues exactly as the original
        would (each session rebuilds its MuJoCo addresses and views for its own copy of
        the model and data); the renderer, an OpenGL context, is not copied."""
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
