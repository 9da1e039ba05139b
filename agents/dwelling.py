"""Policies that measure the effort of whole circles: travel to a centre, settle, dwell.

Human-in-the-loop optimisation evaluates a setting by holding it for a while and
averaging the measured cost. :class:`DwellingPolicy` does the bookkeeping for the
methods that work this way (:mod:`rehab_gym.agents.dwell`, :mod:`rehab_gym.agents.bo`):

1. **travel**: ask for the next centre; the environment moves the commanded centre
   toward it at its rate limit (the policy sees it arrive in the observation);
2. **settle**: hold it for ``settle_s`` (the EMG filter and the muscles' activation
   follow the new circle within about 0.2 s);
3. **dwell**: hold it for ``dwell_s`` and average the observed N_EMG of those
   decisions (default 1.3 s: two turns of the 10 rad/s circle, so every phase of the
   circle counts about alike);
4. hand the measurement to the method (:meth:`DwellingPolicy.next_center`), which
   returns the next centre to visit, or ``None`` when its budget is spent; then
   :meth:`DwellingPolicy.final_center` is held for the rest of the session.

Only what a real system observes is used: the commanded centre and N_EMG/MVC from the
observation, and the session time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.agents.episodes import (
    N_EMG,
    EpisodeStates,
    EpisodicPolicy,
    as_action_map,
    observed_center,
)

#: how close (m) the commanded centre must be to the requested one to count as arrived
ARRIVAL_TOLERANCE_M = 1e-4


@dataclass
class Dwell:
    """One measured circle: its centre (m), mean N_EMG/MVC and the decisions averaged."""

    center: tuple[float, float, float]
    n_emg: float
    samples: int
    started_s: float


@dataclass
class DwellEpisode:
    """What a dwelling policy knows in one episode."""

    target: NDArray[np.float64] | None = None
    phase: str = "start"  # start, travel, settle, dwell, hold
    phase_start_s: float = 0.0
    samples: list[float] = field(default_factory=list)
    dwells: list[Dwell] = field(default_factory=list)
    held: NDArray[np.float64] | None = None
    path: list[tuple[float, tuple[float, float, float]]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)


class DwellingPolicy(EpisodicPolicy[DwellEpisode]):
    """The travel / settle / dwell cycle; subclasses choose the centres.

    Args:
        env_or_map: the environment (v1, or v0 at the prescribed radius) or its action map.
        settle_s: seconds held before measuring.
        dwell_s: seconds measured per centre.
    """

    name = "DwellingPolicy"

    def __init__(self, env_or_map: Any, settle_s: float = 0.3, dwell_s: float = 1.3) -> None:
        self.action_map = as_action_map(env_or_map)
        if not (settle_s >= 0 and dwell_s > 0):
            raise ValueError(f"need settle_s >= 0 and dwell_s > 0, got {settle_s}, {dwell_s}")
        dt = self.action_map.decision_s
        self.settle_s = float(settle_s)
        self.dwell_s = max(float(dwell_s), dt)
        self.region = self.action_map.region
        self._episodes: EpisodeStates[DwellEpisode] = EpisodeStates(
            DwellEpisode, self.action_map.session_s, self.action_map.decision_s
        )

    # -- what a method supplies -----------------------------------------------------
    def first_center(self, ep: DwellEpisode) -> NDArray[np.float64]:
        """The first centre to measure (default: where the session starts, the origin)."""
        return self.action_map.project(np.zeros(3))

    def next_center(self, ep: DwellEpisode, t: float) -> NDArray[np.float64] | None:
        """The next centre to measure after ``ep.dwells``, or ``None`` to stop."""
        raise NotImplementedError

    def final_center(self, ep: DwellEpisode) -> NDArray[np.float64]:
        """The centre held once the measurements are over."""
        raise NotImplementedError

    def dwell_length(self, ep: DwellEpisode) -> float:
        """Seconds the coming dwell measures (default ``dwell_s``, every dwell alike)."""
        return self.dwell_s

    @property
    def exploration_s(self) -> float | None:
        """When the last episode's measurements ended and its final centre was asked for
        (s; ``None`` if they never ended)."""
        ep = self.last_episode
        return None if ep is None else ep.extra.get("held_from_s")

    # -- the cycle ----------------------------------------------------------------------
    def travel_s(self, a: Any, b: Any) -> float:
        """Seconds the rate-limited centre needs from ``a`` to ``b``."""
        distance = float(np.linalg.norm(np.asarray(b) - np.asarray(a)))
        return distance / self.action_map.max_center_speed

    def act(self, ep: DwellEpisode, row: NDArray[np.float64], t: float) -> NDArray[np.float32]:
        am = self.action_map
        now = observed_center(am, row)
        ep.path.append((t, (float(now[0]), float(now[1]), float(now[2]))))
        if ep.phase == "start":
            ep.target, ep.phase, ep.phase_start_s = self.first_center(ep), "travel", t
        if ep.phase == "travel" and np.linalg.norm(now - ep.target) <= ARRIVAL_TOLERANCE_M:
            ep.phase, ep.phase_start_s = "settle", t
        if ep.phase == "settle" and t >= ep.phase_start_s + self.settle_s - 1e-9:
            ep.phase, ep.phase_start_s, ep.samples = "dwell", t, []
        elif ep.phase == "dwell":
            ep.samples.append(float(row[N_EMG]))  # the interval just ended: measured
            if t >= ep.phase_start_s + self.dwell_length(ep) - 1e-9:
                assert ep.target is not None
                ep.dwells.append(
                    Dwell(tuple(float(v) for v in ep.target), float(np.mean(ep.samples)),  # type: ignore[arg-type]
                          len(ep.samples), ep.phase_start_s)
                )  # fmt: skip
                nxt = self.next_center(ep, t)
                if nxt is None:
                    ep.held, ep.phase = np.asarray(self.final_center(ep), dtype=float), "hold"
                    ep.target, ep.extra["held_from_s"] = ep.held, t
                else:
                    ep.target, ep.phase, ep.phase_start_s = np.asarray(nxt, float), "travel", t
                    if np.linalg.norm(now - ep.target) <= ARRIVAL_TOLERANCE_M:
                        ep.phase = "settle"
        assert ep.target is not None
        return am.circle_to_action(ep.target, am.prescribed_radius)
