"""A training reward from the simulator's ground truth (``reward: ground_truth``), an addition.

``RehabCircle-v1``'s reward is what a real system observes: N_EMG/MVC and the tracking
error. Held at the fixed circle, its N_EMG term has a standard deviation of 10 % to 17 %
of its mean from one 0.1 s decision to the next, and 4 % to 5 % over a lap (6 decisions;
4 patients), while the effort that adaptation can save is 1 % to 71 % of a patient's,
and differs a thousandfold between patients. In simulation the ground truth is
known, so an agent can be trained on it and still act on the observation alone (its
inputs are unchanged; only the reward it learns from differs). This module's reward
is each patient's gap to close, in units of that gap:

    ``cost = (E - E_min) / gap + w_tracking * tracking_mm``,
    ``gap = max(M(0) - E_min, GAP_FLOOR * M(0))``, ``reward = -cost``,

with ``M`` the patient's effort map on :data:`~rehab_gym.oracle.SESSION_ORACLE_GRID`
(steady circles of the prescribed radius, from the ground-truth table, trilinear between
its points), ``E_min`` its least value, ``M(0)`` its value at the fixed circle's centre,
and ``w_tracking`` the environment's own tracking weight. ``E`` is, by ``source``:

* ``"map"`` (training): ``M`` at the interval's commanded centre. It has no phase or
  EMG noise, so a better centre pays at once.
* ``"session"`` (model selection): the interval's own ``effort_truth``, so the cost of
  moving counts too. A session's summed cost is then ``n (E_session - E_min) / gap``
  plus its tracking term (about 0.05 x 3 mm a decision on the validation patients,
  much of the sum): between models that track alike it ranks them as the mean
  ``gap_closed`` with this gap does.

A holding circle at the map's least point is charged its tracking alone; at the fixed
circle, 1 more a decision (when the gap is above the floor). :data:`GAP_FLOOR` keeps the
patients with almost nothing to gain (on the train and validation patients' maps the
least gap is 1.2 % of ``M(0)``, the largest 71 %; the floor binds on 5 of the 72) from
outweighing the rest by up to sixtyfold. A failed interval costs, for itself and each
decision it cut short, the larger of the session's worst completed decision and the
map's worst point with a 10 mm tracking error, so breaking the simulation never pays
here either.

:class:`GroundTruthReward` is the Gymnasium wrapper; :class:`VecGroundTruthReward` the
same for a stable-baselines3 vector env, which training puts innermost in both its own
sessions and the validation sessions (the two chains of wrappers must match for SB3 to
share ``VecNormalize``'s statistics), and which gives ``Monitor``'s record the
ground-truth return that ``EvalCallback`` ranks by. Only train and validation
patients are ever scored so: :func:`patient_gaps` refuses a test patient, and
``TrainConfig`` the test set.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import RegularGridInterpolator
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from rehab_gym.oracle import PRESCRIBED_OMEGA, PRESCRIBED_RADIUS_M
from rehab_gym.task.reward import FAILURE_TERM_FLOOR

#: the least gap, as a fraction of the map's effort at the fixed circle (module docstring)
GAP_FLOOR = 0.05
#: the values of ``source``
SOURCES = ("map", "session")


@dataclass(frozen=True)
class PatientGap:
    """One patient's effort map as the reward reads it."""

    effort: RegularGridInterpolator
    least: float
    gap: float
    worst: float

    @classmethod
    def of_entry(cls, entry: dict[str, Any]) -> PatientGap:
        """From a ground-truth table entry (``grid_axes_m``, ``grid_effort``)."""
        axes = tuple(np.asarray(a, dtype=float) for a in entry["grid_axes_m"])
        grid = np.asarray(entry["grid_effort"], dtype=float)
        effort = RegularGridInterpolator(axes, grid, method="linear")
        least = float(grid.min())
        origin = float(effort(np.zeros((1, 3)))[0])
        return cls(effort, least, max(origin - least, GAP_FLOOR * origin), float(grid.max()))

    def regret(self, effort: float) -> float:
        """``effort`` above the map's least, in units of the gap."""
        return (effort - self.least) / self.gap

    def at(self, center: Any, region_lo: Any, region_hi: Any) -> float:
        """The map's effort at ``center`` (clipped to the region the map spans)."""
        c = np.clip(np.asarray(center, dtype=float), region_lo, region_hi)
        return float(self.effort(c[None, :])[0])


def patient_gaps(
    patients: str | list[Any], cache: Path | None = None, *,
    radius: float = PRESCRIBED_RADIUS_M, omega: float = PRESCRIBED_OMEGA,
) -> dict[str, PatientGap]:  # fmt: skip
    """Each patient's :class:`PatientGap`, from the ground-truth table ``cache`` (the
    committed one by default; missing maps are computed and added, as ``compare`` does).
    ``patients``: a set name, an id or patients; a test patient is refused."""
    from rehab_gym.agents.registry import DEFAULT_ORACLE_CACHE, effort_map_table
    from rehab_gym.oracle import SESSION_ORACLE_GRID
    from rehab_gym.physiology.patient import patient_set, resolve_patients

    resolved = resolve_patients(patients) if isinstance(patients, str) else list(patients)
    held_out = {p.patient_id for p in patient_set("test")}
    if any(p.patient_id in held_out for p in resolved):
        raise ValueError(
            "the test set is held out: no ground-truth reward is built for a test patient"
        )
    maps = effort_map_table(
        resolved, DEFAULT_ORACLE_CACHE if cache is None else cache, grid=SESSION_ORACLE_GRID,
        refine=False, radius=radius, omega=omega,
    )  # fmt: skip
    return {pid: PatientGap.of_entry(entry) for pid, entry in maps.items()}


class SessionScorer:
    """The ground-truth cost of one environment's decisions, session by session.

    Args:
        gaps: the patients' maps (:func:`patient_gaps`).
        source: ``"map"`` or ``"session"`` (module docstring).
        tracking_weight: the tracking term's weight (the environment's).
        max_decisions: decisions a session has (what a failure is charged for).
        region: the centre region's corners ``(lo, hi)`` (m).
    """

    def __init__(
        self, gaps: dict[str, PatientGap], source: str, tracking_weight: float,
        max_decisions: int, region: tuple[Any, Any],
    ) -> None:  # fmt: skip
        if source not in SOURCES:
            raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
        self.gaps = gaps
        self.source = source
        self.tracking_weight = float(tracking_weight)
        self.max_decisions = int(max_decisions)
        self.lo, self.hi = (np.asarray(v, dtype=float) for v in region)
        self.start()

    def start(self) -> None:
        """A new session: no decision made, no cost seen."""
        self.decisions = 0
        self.worst = 0.0

    def _gap(self, patient: Any) -> PatientGap:
        try:
            return self.gaps[patient]
        except KeyError:
            raise ValueError(
                f"no ground-truth effort map for patient {patient!r}: the ground-truth "
                f"reward knows {len(self.gaps)} patients (the train and validation sets)"
            ) from None

    def reward(self, info: dict[str, Any]) -> float:
        """The reward of the decision ``info`` (the environment's) reports."""
        gap = self._gap(info["patient"])
        self.decisions += 1
        if info["failed"]:  # this decision and the ones it cut short
            left = self.max_decisions - self.decisions + 1
            floor = gap.regret(gap.worst) + self.tracking_weight * FAILURE_TERM_FLOOR["tracking"]
            return -max(self.worst, floor) * max(left, 1)
        if self.source == "map":
            effort = gap.at(info["center_m"], self.lo, self.hi)
        else:
            effort = float(info["effort_truth"])
        cost = gap.regret(effort) + self.tracking_weight * float(info["tracking_rmse_mm"])
        self.worst = max(self.worst, cost)
        return -cost


def _scorer(
    gaps: dict[str, PatientGap], source: str, weights: Any, max_decisions: int, action_map: Any
) -> SessionScorer:
    """A :class:`SessionScorer` with an environment's tracking weight, session length and
    centre region."""
    region = action_map.region
    return SessionScorer(gaps, source, weights.tracking, max_decisions, (region.lo, region.hi))


class GroundTruthReward(gym.Wrapper):  # type: ignore[type-arg]
    """A ``RehabCircle-v1`` whose reward is the ground-truth cost (module docstring);
    ``info["observed_reward"]`` keeps the environment's own.

    Args:
        env: the environment.
        gaps: the patients' maps (:func:`patient_gaps`).
        source: ``"map"`` or ``"session"``.
    """

    def __init__(self, env: gym.Env, gaps: dict[str, PatientGap], source: str = "map") -> None:  # type: ignore[type-arg]
        super().__init__(env)
        u = env.unwrapped
        self.scorer = _scorer(gaps, source, u.reward_weights, u.max_decisions, u.action_map)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.scorer.start()
        return self.env.reset(**kwargs)  # type: ignore[no-any-return]

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, observed, terminated, truncated, info = self.env.step(action)
        info["observed_reward"] = float(observed)
        return obs, self.scorer.reward(info), terminated, truncated, info


class VecGroundTruthReward(VecEnvWrapper):  # type: ignore[misc]
    """:class:`GroundTruthReward` for each environment of an SB3 vector env; a finished
    session's scorer restarts with the next (SB3 resets it in the same step). A
    finished episode's ``info["episode"]["r"]`` (``Monitor``'s record, which SB3's
    logger and ``evaluate_policy`` read) becomes its ground-truth return, rounded as
    ``Monitor`` rounds; ``info["episode"]["observed_r"]`` keeps the environment's.

    Args:
        venv: ``RehabCircle-v1`` environments (``BatchedVecEnv``, ``DummyVecEnv``, ...).
        gaps: the patients' maps (:func:`patient_gaps`).
        source: ``"map"`` or ``"session"``.
    """

    def __init__(self, venv: VecEnv, gaps: dict[str, PatientGap], source: str = "map") -> None:
        super().__init__(venv)
        self.scorers = [
            _scorer(gaps, source, *attrs)
            for attrs in zip(
                venv.get_attr("reward_weights"), venv.get_attr("max_decisions"),
                venv.get_attr("action_map"), strict=True,
            )
        ]  # fmt: skip
        self._returns = np.zeros(self.num_envs)

    def reset(self) -> Any:
        for s in self.scorers:
            s.start()
        self._returns[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, observed, dones, infos = self.venv.step_wait()
        rewards: NDArray[np.float32] = np.empty_like(observed)
        for i, (scorer, info) in enumerate(zip(self.scorers, infos, strict=True)):
            info["observed_reward"] = float(observed[i])
            reward = scorer.reward(info)
            rewards[i] = reward
            self._returns[i] += reward  # in float64, as Monitor sums a single env's
            if dones[i]:
                episode = info.get("episode")
                if episode is not None:
                    episode["observed_r"] = episode["r"]
                    episode["r"] = round(float(self._returns[i]), 6)
                scorer.start()
                self._returns[i] = 0.0
        return obs, rewards, dones, infos
