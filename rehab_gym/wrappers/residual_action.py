"""Actions as offsets from a reference circle: residual control around a known-good centre.

A policy network starts out with actions near 0, the middle of the action space: on
``RehabCircle-v1`` the middle of the centre region. With a residual action the same
policy starts at a reference circle instead (the ``train`` population's least-effort
centre, say: :class:`rehab_gym.agents.policies.PopulationCircle`) and learns only how
far, and where, to move from it (residual policy learning: Silver et al. 2018,
arXiv:1812.06298; Johannink et al. 2019, ICRA). The session is unchanged; only the
meaning of the policy's action is.

:class:`ResidualMap` is the map itself. In the env's normalised action units, with
``r`` the reference circle's action (``action_map.circle_to_action(centre, radius)``)
and ``s`` the scale,

    ``env_action = clip(r + s * clip(a, -1, 1), -1, 1)``,

so ``a = 0`` is the reference circle and, for ``s >= 2``, every action of the env can
still be reached. :class:`ResidualAction` is the Gymnasium wrapper;
``rehab_gym.agents.vec_env.VecResidualAction`` the stable-baselines3 one (training),
and a trained agent's ``predict`` applies the map it was trained with (saved with the
model).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

__all__ = ["DEFAULT_SCALE", "ResidualAction", "ResidualMap", "check_scale", "offset_action"]

#: the default scale: from any reference, the whole action range stays reachable
DEFAULT_SCALE = 2.0


def check_scale(scale: Any) -> float:
    """``scale`` as a float, or ``ValueError`` unless it is a positive finite number."""
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not scale > 0:
        raise ValueError(f"the residual scale must be a positive number, got {scale!r}")
    if not np.isfinite(scale):
        raise ValueError(f"the residual scale must be finite, got {scale!r}")
    return float(scale)


def offset_action(reference: Any, scale: float, action: Any) -> NDArray[np.float32]:
    """``clip(reference + scale * clip(action, -1, 1), -1, 1)`` in float32, the map of
    the module docstring (``reference`` one action, or one a row of a batch)."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return np.clip(reference + scale * a, -1.0, 1.0).astype(np.float32)


class ResidualMap:
    """``a -> clip(reference + scale * clip(a, -1, 1), -1, 1)`` (module docstring).

    Args:
        reference: the reference action, in the env's normalised units, each entry in
            [-1, 1].
        scale: a positive number: how far, in normalised units, an action of 1 moves
            from the reference.
    """

    def __init__(self, reference: Any, scale: float = DEFAULT_SCALE) -> None:
        ref = np.asarray(reference, dtype=np.float64)
        if ref.ndim != 1 or ref.size == 0 or not np.all(np.abs(ref) <= 1.0):
            raise ValueError(
                f"the reference action must be a vector of entries in [-1, 1], got {reference!r}"
            )
        self.scale = check_scale(scale)
        self.reference = ref

    @classmethod
    def of_circle(cls, env: Any, center: Any, scale: float = DEFAULT_SCALE) -> ResidualMap:
        """The map about the circle of centre ``center`` (m, device frame) and the
        prescribed radius of ``env`` (bare, wrapped or vectorised). A centre outside
        the commandable region is refused, not moved: a reference the env would
        silently project is not the circle the user named."""
        from rehab_gym.task.action_map import action_map_of

        amap = action_map_of(env)
        c = np.asarray(center, dtype=np.float64)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(
                f"the reference centre must be three finite numbers (m), got {center!r}"
            )
        region = amap.region
        if np.any(c < region.lo - 1e-12) or np.any(c > region.hi + 1e-12):
            raise ValueError(
                f"the reference centre {np.round(c, 4).tolist()} m lies outside the region of "
                f"commandable centres, {np.round(region.lo, 4).tolist()} to "
                f"{np.round(region.hi, 4).tolist()} m"
            )
        return cls(amap.circle_to_action(c, amap.prescribed_radius), scale)

    def __call__(self, action: Any) -> NDArray[np.float32]:
        """The env's action(s) for the policy's ``action`` (one, or a batch (n, dim))."""
        shape = np.shape(action)
        if shape[-1:] != self.reference.shape:
            raise ValueError(
                f"actions of {self.reference.size} entries expected, got shape {shape}"
            )
        return offset_action(self.reference, self.scale, action)

    def __repr__(self) -> str:
        return f"ResidualMap(reference={self.reference.tolist()}, scale={self.scale})"


class ResidualAction(gym.ActionWrapper):  # type: ignore[type-arg]
    """The policy's action is an offset from a reference circle (:class:`ResidualMap`).

    Args:
        env: a ``RehabCircle`` environment (or one wrapping it).
        center: the reference circle's centre (m, device frame), within the env's
            commandable region; its radius is the prescription.
        scale: as :class:`ResidualMap`'s.
    """

    def __init__(self, env: gym.Env, center: Any, scale: float = DEFAULT_SCALE) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        self.residual = ResidualMap.of_circle(env, center, scale)

    def action(self, action: Any) -> NDArray[np.float32]:
        return self.residual(action)
