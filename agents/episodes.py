"""What the hand-written policies read from an observation, and where episodes begin.

Both environment versions end their observation with the same entries (see their
``Observation Space``): ``..., N_EMG of the interval, N_EMG of the session so far,
session time / session_s``, and start with the tip position (x, y, z) / 0.1 m; the
commanded centre sits at indices 9-11, normalised by the version's action map. The
policies read those by the indices below, which hold for v0 and v1 alike.

:class:`EpisodeStates` keeps one state per environment of a (vector) env and finds the
episodes' boundaries: from ``episode_start`` when the caller passes it (SB3's
``evaluate_policy`` does), and otherwise from the observation's session time, which is
0 at every reset and grows by one decision per step. A plain ``predict(obs)`` loop
therefore works, and a policy never carries one episode's measurements into the next.

The observation holds the time as a float32 fraction of the session, a few microseconds
off the decision grid (about half the decision times of a 60 s session fall below it).
Given the decision length, :class:`EpisodeStates` snaps the time back onto the grid, so
a policy's "hold 0.3 s" is three decisions, never four.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from rehab_gym.task.action_map import ActionMap, CenterActionMap, action_map_of

#: observation entries both versions share (see the module docstring)
TIP = slice(0, 3)
TIP_SCALE = 0.1
CENTER = slice(9, 12)
N_EMG = -3
N_EMG_SESSION = -2
TIME = -1

S = TypeVar("S")


def as_action_map(env_or_map: Any) -> ActionMap | CenterActionMap:
    """The action map of an environment (bare, wrapped or vectorised) or the map itself;
    anything else raises ``TypeError`` saying what to pass."""
    try:
        return action_map_of(env_or_map)
    except TypeError:
        raise TypeError(
            f"a policy is built from a RehabCircle environment (e.g. gym.make("
            f"'RehabCircle-v1') or its .unwrapped) or its action_map, got "
            f"{type(env_or_map).__name__}"
        ) from None


class EpisodeStates(Generic[S]):
    """One state per environment, renewed at each episode's start.

    Args:
        factory: makes a fresh state for a new episode.
        session_s: the session length, to turn the observation's time fraction into s.
        decision_s: the decision length; given, each time is snapped to the nearest
            whole number of decisions (the float32 observation is microseconds off).
    """

    def __init__(
        self, factory: Callable[[], S], session_s: float, decision_s: float | None = None
    ) -> None:
        if decision_s is not None and not decision_s > 0:
            raise ValueError(f"decision_s must be > 0, got {decision_s}")
        self.factory = factory
        self.session_s = float(session_s)
        self.decision_s = None if decision_s is None else float(decision_s)
        self.states: list[S] = []
        self._last_time: list[float] = []

    def step(
        self, observation: Any, episode_start: Any = None
    ) -> tuple[NDArray[np.float64], list[tuple[S, float]], bool]:
        """Observations as rows (n, dim), each environment's ``(state, time in s)``, and
        whether the input was a single observation."""
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        rows = np.atleast_2d(obs)
        n = rows.shape[0]
        if len(self.states) != n:
            self.states = [self.factory() for _ in range(n)]
            self._last_time = [np.inf] * n
        starts = None if episode_start is None else np.atleast_1d(np.asarray(episode_start))
        if starts is not None and len(starts) != n:
            raise ValueError(f"episode_start has {len(starts)} entries for {n} observations")
        out = []
        for i in range(n):
            t = float(rows[i, TIME]) * self.session_s
            if self.decision_s is not None:
                t = round(t / self.decision_s) * self.decision_s
            new = t <= 1e-9 or t < self._last_time[i] - 1e-9
            if starts is not None and bool(starts[i]):
                new = True
            if new:
                self.states[i] = self.factory()
            self._last_time[i] = t
            out.append((self.states[i], t))
        return rows, out, single


def observed_center(
    action_map: ActionMap | CenterActionMap, row: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The commanded centre (3,) an observation row shows."""
    if isinstance(action_map, CenterActionMap):
        return action_map.to_circle(row[CENTER])[0]
    lo, hi = action_map.box.lo, action_map.box.hi
    return lo + (np.clip(row[CENTER], -1.0, 1.0) + 1.0) / 2.0 * (hi - lo)


class EpisodicPolicy(Generic[S]):
    """The ``predict`` of the policies that keep a state per episode: each observation
    row goes to :meth:`act` with its environment's episode state and session time.

    Subclasses set :attr:`_episodes` (an :class:`EpisodeStates`) and implement
    :meth:`act`.
    """

    _episodes: EpisodeStates[S]

    def act(self, ep: S, row: NDArray[np.float64], t: float) -> NDArray[np.float32]:
        raise NotImplementedError

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        rows, episodes, single = self._episodes.step(observation, episode_start)
        actions = np.stack(
            [self.act(ep, row, t) for row, (ep, t) in zip(rows, episodes, strict=True)]
        )
        return (actions[0] if single else actions), state

    @property
    def episode_states(self) -> list[S]:
        """Each environment's current episode state, in the order of the last batch."""
        return list(self._episodes.states)

    @property
    def last_episode(self) -> S | None:
        """The most recent episode's state (first environment)."""
        states = self._episodes.states
        return states[0] if states else None
