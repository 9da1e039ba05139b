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
    def _box_lo_span(self) -> tuple[list[float], list[float]]:
        return self.box.lo.tolist(), (self.box.hi - self.box.lo).tolist()

    def to_circle(self, action: Any) -> tuple[NDArray[np.float64], float]:
        """Target centre (3,) and radius of an action (4,), or of a batch (..., 4)."""
        a = np.asarray(action, dtype=float)
        lo, span = self._box_lo_span
        r_lo, r_span = self.min_radius, self.max_radius - self.min_radius
        if a.shape == (4,):  # one action (every env.step): plain floats
            x, y, z, r = (min(max(v, -1.0), 1.0) for v in a.tolist())
            center = [lo[i] + (v + 1.0) / 2.0 * span[i] for i, v in enumerate((x, y, z))]
            return np.array(center), r_lo + (r + 1.0) / 2.0 * r_span
        a = np.clip(a, -1.0, 1.0)
        center = np.asarray(lo) + (a[..., :3] + 1.0) / 2.0 * np.asarray(span)
        return center, r_lo + (a[..., 3] + 1.0) / 2.0 * r_span  # type: ignore[return-value]

    def circle_to_action(self, center: Any, radius: float) -> NDArray[np.float32]:
        """The action (4,) whose target is the circle ``center`` (3,), ``radius``."""
        lo, span = self._box_lo_span
        c = np.asarray(center, dtype=float).tolist()
        r_span = self.max_radius - self.min_radius
        out = [2.0 * (c[i] - lo[i]) / span[i] - 1.0 for i in range(3)]
        out.append(2.0 * (float(radius) - self.min_radius) / r_span - 1.0)
        return np.array([min(max(v, -1.0), 1.0) for v in out], dtype=np.float32)

    @classmethod
    def of(cls, env: Any) -> ActionMap:
        """The map of a ``RehabCircle`` env (wrapped or not, or a vector env's first)."""
        inner = env.unwrapped if hasattr(env, "unwrapped") else env
        if hasattr(inner, "action_map"):
            return inner.action_map
        if hasattr(env, "get_attr"):  # a vector env
            return env.get_attr("action_map")[0]
        raise TypeError(f"{env!r} is not a RehabCircle environment")
