"""Fixed-circle policies: the prescription at the origin and the oracle's circle.

Both implement stable-baselines3's ``predict`` protocol and accept a single observation
or a batch (one row per environment of a vector env).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.task.action_map import ActionMap


class ConstantCircle:
    """Always asks for the same circle (centre ``(x, y, z)`` m, radius m)."""

    name = "ConstantCircle"

    def __init__(self, action_map: ActionMap, center: Any, radius: float) -> None:
        self.action_map = action_map
        self.center = tuple(float(v) for v in center)
        self.radius = float(radius)
        self._action = action_map.circle_to_action(self.center, self.radius)

    def predict(
        self,
        observation: NDArray[np.floating],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return self._action.copy(), state
        return np.tile(self._action, (obs.shape[0], 1)), state


class FixedCircle(ConstantCircle):
    """The prescription without adaptation: the 0.05 m circle at the origin."""

    name = "FixedCircle"

    def __init__(self, action_map: ActionMap) -> None:
        super().__init__(action_map, (0.0, 0.0, 0.0), action_map.prescribed_radius)


class OracleCircle(ConstantCircle):
    """The least-effort circle of the prescribed radius (privileged: a bound, not a rival).

    Its centre comes from :func:`rehab_gym.oracle.effort_map` of the patient, searched on
    the simulator's ground-truth effort.
    """

    name = "Oracle"

    def __init__(self, action_map: ActionMap, oracle_center: Any) -> None:
        super().__init__(action_map, oracle_center, action_map.prescribed_radius)
