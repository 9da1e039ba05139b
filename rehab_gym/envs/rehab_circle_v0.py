"""``RehabCircle-v0``: choose the therapy circle while the robot guides the patient round it."""

from __future__ import annotations

from typing import Any

from rehab_gym.envs.session_env import (
    MAX_CACHED_SESSIONS,
    OBS_BOUND,
    TherapySessionEnv,
    check_positive,
    observation_fields,
)
from rehab_gym.faults import SensorFaults
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES
from rehab_gym.physiology.patient import Patient
from rehab_gym.task.action_map import ActionMap
from rehab_gym.task.reward import V0_TERMS, RewardWeights

#: observation layout: (name, scale) per entry; values are divided by the scale
OBS_FIELDS = observation_fields(("center_x", "center_y", "center_z", "radius"))

__all__ = ["MAX_CACHED_SESSIONS", "OBS_BOUND", "OBS_FIELDS", "RehabCircleEnv"]


class RehabCircleEnv(TherapySessionEnv):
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
    centre is then clipped in x and z so that the smallest circle (``min_radius``) lies
    within 0.004 m of the box: with the defaults to [-0.064, 0.064] and [-0.064, 0.059]
    (so an x action beyond about ±0.91, and z's ends, give the same centre). The
    radius is then capped so the whole circle stays within 0.004 m of the box in x and z
    (:data:`~rehab_gym.task.action_map.REACH_MARGIN_M`), a region the device and every
    built-in patient reach: no action commands an unreachable circle. The commanded
    circle moves toward the target at most ``max_center_speed`` (m/s) and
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
    calibration the armband provides). No ground truth is observed. With ``faults`` on
    (:mod:`rehab_gym.faults`) the readings may fail, and 9 entries more, a validity mask
    (``emg_valid_0`` .. ``emg_valid_7``, ``tip_valid``: 1 valid, 0 not), come before
    N_EMG, which so moves to index 30; ``env.obs_fields`` names every entry.

    ## Rewards
    ``reward = -(w_n_emg * n_emg_mvc + w_tracking * tracking + w_range * range_shortfall +
    w_box * outside_box)`` with the weights of ``reward_weights``
    (:class:`~rehab_gym.task.reward.RewardWeights`: 10, 0.05, 2, 5): n_emg_mvc is the
    interval's mean N_EMG as a fraction of MVC; tracking the RMS tip error in mm;
    range_shortfall ``max(0, 0.05 - r) / 0.05``; outside_box the fraction of the interval
    the guided target was outside Table 4's box. ``info`` holds every term
    (``reward_terms``), the ground-truth effort ``effort_truth`` (mean squared muscle
    activation, for evaluation only), the circle, tracking error, device force and
    saturation. A failed step (the physics diverged) costs no less than the worst
    completed step for every step it cut short
    (:func:`~rehab_gym.task.reward.failure_cost`): breaking the simulation never pays.

    ## Starting State
    A patient is drawn (with the episode's generator) from ``patients``;
    ``reset(options={"patient": "test-003"})`` picks one instead (a custom patient
    whose arm cannot reach every commandable circle is refused with ``ValueError``).
    The circle starts as the prescription at the origin; device and arm start at rest
    with the tip on its first point.

    ## Episode End
    * Termination: after ``ceil(session_s / decision_s - 1e-9)`` decisions, counted (the
      last may run past ``session_s`` when ``decision_s`` does not divide it;
      ``info["termination_reason"] == "session_end"``; 600 decisions by default; the
      registration sets no ``max_episode_steps``, so any ``session_s`` runs whole), or
      at once if the physics fails (``info["termination_reason"]`` says why,
      ``info["failed"]`` is True; observations stay finite). ``terminated`` is True
      exactly when ``info`` has a ``termination_reason``. The session's end is part of
      the task (the observation carries its time), so nothing is left to bootstrap.
    * Truncation: only by a ``max_episode_steps`` given to ``gym.make`` or
      ``make_vec`` (gymnasium's ``TimeLimit``, which gives no reason).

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
    | ``reward_weights`` | ``None`` | ``RewardWeights``, a mapping of term to weight, or ``None`` |
    | ``ts_samples`` | ``10.0`` | the paper's kernel time constant Ts (EMG samples), at least 0.1 |
    | ``render_mode`` | ``None`` | ``"rgb_array"`` renders offscreen (MUJOCO_GL=egl) |
    | ``compiled`` | ``True`` | compiled decisions; ``False``: the reference form (same numbers) |
    | ``faults`` | ``None`` | sensor faults: ``None``/``"off"``, ``"mild"``, ``"moderate"``, ``"severe"`` or a ``SensorFaults`` (``rehab_gym.faults``); on, a validity mask of 9 entries goes before the observation's last three (``env.obs_fields`` names them) |

    ## Version History
    * v0 (this release): a session's end and a failure are terminations
      (``terminated=True``, ``info["termination_reason"]``), no longer truncations
      (``info["truncation_reason"]``), whose value SB3 bootstrapped; the sessions, the
      rewards and the observations are unchanged.
    * v0 (0.2): bug fixes: every commandable circle is in reach (the radius cap above);
      a failure costs at least the worst completed step per step left, and sets
      ``truncated``; ``info["truncation_reason"] = "session_end"`` at a normal end;
      ``reward_weights`` may be a mapping (a spec's JSON round trip); registered without
      ``max_episode_steps`` (a session ends itself, whatever its length: a limit of 600
      had cut longer ones at 60 s with no ``truncation_reason``); copies and pickles
      continue as the original.
    * v0 (0.1): initial version.
    * See ``RehabCircle-v1`` for the contest at the prescribed radius.
    """  # noqa: E501

    OBS_FIELDS = OBS_FIELDS
    REWARD_TERMS = V0_TERMS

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
        reward_weights: RewardWeights | dict[str, float] | None = None,
        ts_samples: float = DEFAULT_TS_SAMPLES,
        render_mode: str | None = None,
        compiled: bool = True,
        faults: SensorFaults | str | dict[str, Any] | None = None,
    ) -> None:
        self._init_common(
            patients=patients, session_s=session_s, decision_s=decision_s,
            prescribed_radius=prescribed_radius, omega=omega,
            max_center_speed=max_center_speed, max_radius_rate=max_radius_rate,
            reward_weights=reward_weights, ts_samples=ts_samples, render_mode=render_mode,
            compiled=compiled, faults=faults,
        )  # fmt: skip
        for name, value in (("min_radius", min_radius), ("max_radius", max_radius)):
            check_positive(name, value)
        if min_radius > max_radius:
            raise ValueError(f"min_radius {min_radius} exceeds max_radius {max_radius}")
        if not min_radius <= prescribed_radius <= max_radius:
            raise ValueError(
                f"prescribed_radius {prescribed_radius} must lie in [min_radius, max_radius]"
                f" = [{min_radius}, {max_radius}]"
            )
        self.min_radius, self.max_radius = float(min_radius), float(max_radius)
        self.action_map: ActionMap = ActionMap(
            self.box, self.min_radius, self.max_radius, self.prescribed_radius,
            self.session_s, self.decision_s, self.max_center_speed,
        )  # fmt: skip
        self._setup()
