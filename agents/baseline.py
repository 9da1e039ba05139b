"""The paper's method as a policy: assess with the spiral, fit, find the minimum, adapt.

:class:`NestedPolynomialBaseline` runs, inside the session and through the same action
interface as any agent:

1. **Assessment**: the exploratory vertical spiral -- ``levels`` circles of radius
   ``0.02 + 0.01 a`` (capped at the largest commandable radius) at heights stepping
   evenly through the admissible box, ``level_s`` seconds each (the paper's is 8 s;
   the rate limits smooth the jumps between levels). At every decision it records the
   tip position (the midpoint of the last two observed positions, the arc the interval's
   mean EMG belongs to) and the interval's N_EMG: the rows of the paper's MC (eq. 37).
2. **Characterisation**: the nested polynomial (degree 2 per axis, eq. 38) is fitted
   to MC, its critical points classified by Sylvester's criterion, and the least-effort
   point taken (:func:`rehab_gym.characterization.characterize_matrix`).
3. **Adaptation**: the paper's section 6 rules turn that point into the therapy circle
   (:func:`rehab_gym.adaptation.adapt_circle`), held for the rest of the session.

On ``RehabCircle-v1`` the radius is the prescription, so two steps change, and only
those: the spiral's circles keep the prescribed radius (the x-z spread the paper's
growing radius gives comes instead from moving the centre between two opposite
offsets, half-way to the centre region's x-z corners, at alternate levels; the heights
step through the centre region), and the minimum is projected onto the centre region
(the centres whose whole circle lies in Table 4's box) instead of going through
section 6's radius rule, which does not apply when the radius is prescribed.

If the fit fails (too few rows, no spread) the prescription at the origin is held and
the reason kept in :attr:`notes`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.adaptation import adapt_circle
from rehab_gym.agents.episodes import (
    N_EMG,
    TIP,
    TIP_SCALE,
    EpisodeStates,
    EpisodicPolicy,
    as_action_map,
)
from rehab_gym.characterization import CharacterizationError, characterize_matrix
from rehab_gym.task.action_map import CenterActionMap


@dataclass
class _EpisodeState:
    rows: list[tuple[float, float, float, float]] = field(default_factory=list)
    last_tip: NDArray[np.float64] | None = None
    held: NDArray[np.float32] | None = None
    result: Any = None
    center: NDArray[np.float64] | None = None  # the held circle's centre


class NestedPolynomialBaseline(EpisodicPolicy[_EpisodeState]):
    """The paper's pipeline (see module docstring) as an SB3-style ``predict`` policy.

    Args:
        env_or_map: the environment (bare, wrapped or vectorised; v0 or v1) or its
            action map.
        levels: number of spiral levels (the paper's 7).
        level_s: seconds per level (the paper's 8 s; default 3 s inside a session).
        degree: polynomial degree per axis (the paper's 2).
        offset_fraction: on v1, how far toward the centre region's x-z corners the
            spiral's centre moves at alternate levels (0: no x-z spread).
    """

    name = "NestedPolynomialBaseline"

    def __init__(
        self,
        env_or_map: Any,
        levels: int = 7,
        level_s: float = 3.0,
        degree: int = 2,
        offset_fraction: float = 0.5,
    ) -> None:
        if levels < 2 or level_s <= 0:
            raise ValueError("the assessment needs at least 2 levels of positive length")
        self.action_map = as_action_map(env_or_map)
        self.levels = int(levels)
        self.level_s = float(level_s)
        self.degree = degree
        self.assessment_s = self.levels * self.level_s
        if self.assessment_s >= self.action_map.session_s:
            raise ValueError(
                f"the assessment ({self.assessment_s} s) must be shorter than the session "
                f"({self.action_map.session_s} s)"
            )
        self.prescribed = isinstance(self.action_map, CenterActionMap)
        box = self.action_map.region if self.prescribed else self.action_map.box
        self.heights = np.linspace(box.lower[1], box.upper[1], self.levels)
        region = self.action_map.region
        mid, half = region.center, 0.5 * (region.hi - region.lo) * float(offset_fraction)
        self._offsets = (mid - half, mid + half)  # opposite x-z offsets (v1)
        self._episodes: EpisodeStates[_EpisodeState] = EpisodeStates(
            _EpisodeState, self.action_map.session_s, self.action_map.decision_s
        )
        self.notes: list[str] = []

    def spiral_circle(self, t: float) -> tuple[tuple[float, float, float], float]:
        """The assessment circle (centre, radius) at session time ``t``."""
        a = min(int(t // self.level_s), self.levels - 1)
        if self.prescribed:
            off = self._offsets[a % 2]
            return (float(off[0]), float(self.heights[a]), float(off[2])), (
                self.action_map.prescribed_radius
            )
        radius = min(0.02 + 0.01 * a, self.action_map.max_radius)
        return (0.0, float(self.heights[a]), 0.0), radius

    def act(self, ep: _EpisodeState, obs: NDArray[np.float64], t: float) -> NDArray[np.float32]:
        tip = obs[TIP] * TIP_SCALE
        if t > 0 and ep.held is None:  # the interval just ended belongs to the arc last_tip..tip
            mid = tip if ep.last_tip is None else 0.5 * (tip + ep.last_tip)
            ep.rows.append((mid[0], mid[2], mid[1], float(obs[N_EMG])))
        ep.last_tip = tip
        if ep.held is not None:
            return ep.held
        if t < self.assessment_s - 1e-9:
            center, radius = self.spiral_circle(t)
            return self.action_map.circle_to_action(center, radius)
        ep.held = self._adapt(ep)
        return ep.held

    def _adapt(self, ep: _EpisodeState) -> NDArray[np.float32]:
        mc = np.asarray(ep.rows[2:])  # the first rows are the move onto the spiral
        am = self.action_map
        try:
            c = characterize_matrix(mc, self.degree, "xzy", rate_hz=1.0 / am.decision_s)
        except CharacterizationError as err:
            self.notes.append(f"characterisation failed ({err}); holding the prescription")
            return am.circle_to_action((0, 0, 0), am.prescribed_radius)
        ep.result = c
        if self.prescribed:  # the radius is prescribed: the minimum, projected (no section 6)
            ep.center = am.project(c.minimum_xyz)
            return am.circle_to_action(ep.center, am.prescribed_radius)
        circle = adapt_circle(c.minimum_xyz, am.box)
        ep.center = np.asarray(circle.center, dtype=float)
        return am.circle_to_action(circle.center, circle.radius)

    @property
    def exploration_s(self) -> float:
        """How long the assessment lasts before the adapted circle is held (s)."""
        return self.assessment_s

    @property
    def last_result(self) -> Any:
        """The characterisation of the most recent episode (first environment)."""
        states = self._episodes.states
        return states[0].result if states else None
