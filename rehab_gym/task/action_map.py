"""The map between the policy's normalised actions and circles in the device frame."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym.geometry import Box


@dataclass(frozen=True)
class ActionMap:
    """Action ``a`` in ``[-1, 1]^4`` <-> target centre in ``box`` and radius in range.

    Also carries the session's timing and prescription, which policies that plan in
    time (the paper's baseline) need.
    """

    box: Box
    min_radius: float
    max_radius: float
    prescribed_radius: float
    session_s: float
    decision_s: float

    @cached_property
    def _box_lo_span(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.box.lo, self.box.hi - self.box.lo

    def to_circle(self, action: Any) -> tuple[NDArray[np.float64], float]:
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        lo, span = self._box_lo_span
        center = lo + (a[..., :3] + 1.0) / 2.0 * span
        radius = self.min_radius + (a[..., 3] + 1.0) / 2.0 * (self.max_radius - self.min_radius)
        return center, radius  # type: ignore[return-value]

    def circle_to_action(self, center: Any, radius: float) -> NDArray[np.float32]:
        lo, span = self._box_lo_span
        out = np.empty(4)
        out[:3] = 2.0 * (np.asarray(center, dtype=float) - lo) / span
        out[3] = 2.0 * (radius - self.min_radius) / (self.max_radius - self.min_radius)
        out -= 1.0
        return np.minimum(np.maximum(out, -1.0), 1.0).astype(np.float32)

    @classmethod
    def of(cls, env: Any) -> ActionMap:
        """The map of a ``RehabCircle`` env (wrapped or not, or a vector env's first)."""
        inner = env.unwrapped if hasattr(env, "unwrapped") else env
        if hasattr(inner, "action_map"):
            return inner.action_map
        if hasattr(env, "get_attr"):  # a vector env
            return env.get_attr("action_map")[0]
        raise TypeError(f"{env!r} is not a RehabCircle environment")
