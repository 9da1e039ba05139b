"""``RehabCircle-v1``: the contest at the prescribed range of motion.

The therapist prescribes the circle's radius; the policy chooses only *where* the
circle is, among the centres at which the whole prescribed circle lies in Table 4's box.
"""

from __future__ import annotations

from typing import Any

from rehab_gym.envs.session_env import TherapySessionEnv, observation_fields
from rehab_gym.faults import SensorFaults
from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES
from rehab_gym.physiology.patient import Patient
from rehab_gym.task.action_map import CenterActionMap
from rehab_gym.task.reward import V1_TERMS, RewardWeights

#: observation layout: (name, scale) per entry; values are divided by the scale
OBS_FIELDS = observation_fields(("center_x", "center_y", "center_z"))

__all__ = ["OBS_FIELDS", "RehabCircleV1Env"]


class RehabCircleV1Env(TherapySessionEnv):
    """A therapy session at the prescribed radius: the policy chooses the circle's centre.

    ## Description
    The same session as ``RehabCircle-v0``: a 3-DOF desktop haptic device (Phantom Omni
    class) guides a seated patient's hand round a horizontal circle with the paper's
    PD+G controller (Table 1 circle gains) while a muscle-driven arm follows the guided
    target and an 8-channel armband records EMG at 200 Hz. In v1 the radius is the
    therapist's prescription (``prescribed_radius``, 0.05 m) for the whole session and
    the action is the centre only: the question is *where* this patient's least-effort
    circle is, not how small a circle saves effort. Moving the centre is rate-limited,
    so moving costs time, and every method must plan for it. Physics runs at 1 kHz, the
    patient's control and the EMG at 200 Hz, decisions every ``decision_s`` (0.1 s).

    ## Action Space
    ``Box(-1, 1, (3,), float32)``, scaled inside the environment to a *target* centre in
    the region where the whole prescribed circle lies in Table 4's box (the box shrunk
    by the radius in x and z):

    | index | action | maps to (r = 0.05 m) | unit |
    |---|---|---|---|
    | 0 | centre x | [-0.02, 0.02] | m |
    | 1 | centre y (height) | [-0.06, 0.07] | m |
    | 2 | centre z | [-0.02, 0.015] | m |

    Out-of-range actions are clipped; NaN or infinite actions raise ``ValueError``. The
    commanded centre moves toward the target at most ``max_center_speed`` (m/s), so the
    guided path stays smooth; the guided target never leaves the box.

    ## Observation Space
    ``Box(-10, 10, (23,), float32)``; each value divided by its scale, then clipped:

    | index | observation | scale | unit |
    |---|---|---|---|
    | 0-2 | tip position x, y, z | 0.1 | m |
    | 3-5 | tip velocity | 1 | m/s |
    | 6-8 | guided target position | 0.1 | m |
    | 9-11 | commanded centre, normalised to [-1, 1] over the centre region | - | - |
    | 12-19 | filtered EMG per channel (eq. 2-4), mean over the interval | MVC | fraction |
    | 20 | N_EMG (eq. 33), mean over the interval | MVC | fraction |
    | 21 | N_EMG, mean over the session so far | MVC | fraction |
    | 22 | session time / ``session_s`` | - | - |

    "MVC" is the patient's filtered EMG at maximal voluntary contraction (a per-patient
    calibration the armband provides). No ground truth is observed. With ``faults`` on
    (:mod:`rehab_gym.faults`) the readings may fail, and 9 entries more, a validity mask
    (``emg_valid_0`` .. ``emg_valid_7``, ``tip_valid``: 1 valid, 0 not), come before
    N_EMG, which so moves to index 29; ``env.obs_fields`` names every entry.

    ## Rewards
    ``reward = -(w_n_emg * n_emg_mvc + w_tracking * tracking)`` with the weights of
    ``reward_weights`` (:class:`~rehab_gym.task.reward.RewardWeights`: 10, 0.05):
    n_emg_mvc is the interval's mean N_EMG as a fraction of MVC, tracking the RMS tip error
    in mm. Both are what a real system observes; the ground truth never enters the
    reward. ``info`` holds both terms (``reward_terms``), the ground-truth effort
    ``effort_truth`` (mean squared muscle activation, for evaluation only), the circle,
    tracking error, device force and saturation. A failed step (the physics diverged)
    costs no less than the worst completed step for every step it cut short
    (:func:`~rehab_gym.task.reward.failure_cost`): breaking the simulation never pays.

    ## Starting State
    A patient is drawn (with the episode's generator) from ``patients``;
    ``reset(options={"patient": "test-003"})`` picks one instead (a custom patient
    whose arm cannot reach the box is refused with ``ValueError``). The circle starts
    as the prescription at the origin; device and arm start at rest with the tip on its
    first point.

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
    | ``prescribed_radius`` | ``0.05`` | the prescription's radius (m), held all session |
    | ``omega`` | ``10.0`` | angular speed of the circle (rad/s) |
    | ``max_center_speed`` | ``0.02`` | rate limit of the centre (m/s) |
    | ``reward_weights`` | ``None`` | ``RewardWeights``, a mapping of n_emg_mvc/tracking to weight, or ``None`` |
    | ``ts_samples`` | ``10.0`` | the paper's kernel time constant Ts (EMG samples), at least 0.1 |
    | ``render_mode`` | ``None`` | ``"rgb_array"`` renders offscreen (MUJOCO_GL=egl) |
    | ``compiled`` | ``True`` | compiled decisions; ``False``: the reference form (same numbers) |
    | ``faults`` | ``None`` | sensor faults: ``None``/``"off"``, ``"mild"``, ``"moderate"``, ``"severe"`` or a ``SensorFaults`` (``rehab_gym.faults``); on, a validity mask of 9 entries goes before the observation's last three (``env.obs_fields`` names them) |

    ## Version History
    * v1 (this release): a session's end and a failure are terminations
      (``terminated=True``, ``info["termination_reason"]``), no longer truncations
      (``info["truncation_reason"]``), whose value SB3 bootstrapped; the sessions, the
      rewards and the observations are unchanged.
    * v1: the radius is the prescription and the action the centre only (mapped onto
      the centres whose whole circle lies in Table 4's box); the reward has no range or
      box terms (neither can be violated). Same session, patients and observation as
      v0, less the radius entry. Registered without ``max_episode_steps`` (a session
      ends itself, whatever its length; a limit of 600 had cut longer ones at 60 s with
      no ``truncation_reason``).
    * v0: the action also chose the radius (see ``RehabCircle-v0``).
    """  # noqa: E501

    OBS_FIELDS = OBS_FIELDS
    REWARD_TERMS = V1_TERMS

    def __init__(
        self,
        patients: str | Patient = "train",
        session_s: float = 60.0,
        decision_s: float = 0.1,
        prescribed_radius: float = 0.05,
        omega: float = 10.0,
        max_center_speed: float = 0.02,
        reward_weights: RewardWeights | dict[str, float] | None = None,
        ts_samples: float = DEFAULT_TS_SAMPLES,
        render_mode: str | None = None,
        compiled: bool = True,
        faults: SensorFaults | str | dict[str, Any] | None = None,
    ) -> None:
        self._init_common(
            patients=patients, session_s=session_s, decision_s=decision_s,
            prescribed_radius=prescribed_radius, omega=omega,
            max_center_speed=max_center_speed, max_radius_rate=1.0,
            reward_weights=reward_weights, ts_samples=ts_samples, render_mode=render_mode,
            compiled=compiled, faults=faults,
        )  # fmt: skip
        try:
            self.box.shrink(self.prescribed_radius)
        except ValueError:
            raise ValueError(
                f"prescribed_radius {prescribed_radius} m: no circle of that radius fits in "
                f"Table 4's box"
            ) from None
        self.action_map: CenterActionMap = CenterActionMap(
            self.box, self.prescribed_radius, self.session_s, self.decision_s,
            self.max_center_speed,
        )  # fmt: skip
        self._setup()
