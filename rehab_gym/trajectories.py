"""The paper's desired Cartesian trajectories (eq. 30-32) as functions of time.

Each trajectory maps time ``t`` (s, scalar or array of shape ``(n,)``) to a
:class:`TrajectorySample` of position, velocity and acceleration, each ``(x, y, z)``
in the device frame (m, m/s, m/s^2), shape ``(3,)`` or ``(n, 3)``. The circle is
traced in the horizontal x-z plane: ``x = c_x + r sin(w t)``, ``z = c_z + r cos(w t)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TrajectorySample:
    """Desired position, velocity and acceleration at one or many times."""

    position: Array
    velocity: Array
    acceleration: Array


class Trajectory(Protocol):
    """A desired tip trajectory; ``duration`` is its natural length (s)."""

    name: str
    duration: float

    def __call__(self, t: ArrayLike) -> TrajectorySample: ...


def _circle(t: Array, radius: Array, omega: float, center: Array, height: Array):
    s, c = np.sin(omega * t), np.cos(omega * t)
    pos = np.stack([center[0] + radius * s, height, center[2] + radius * c], axis=-1)
    vel = np.stack([radius * omega * c, np.zeros_like(t), -radius * omega * s], axis=-1)
    acc = np.stack([-radius * omega**2 * s, np.zeros_like(t), -radius * omega**2 * c], axis=-1)
    return pos, vel, acc


@dataclass(frozen=True)
class Circle:
    """Eq. (30): a horizontal circle, by default r = 0.03 m at 10 rad/s about the origin."""

    radius: float = 0.03
    omega: float = 10.0
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration: float = 10.0
    name: str = "circle"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.radius) and self.radius >= 0):
            raise ValueError(
                f"circle radius must be a finite non-negative number, got {self.radius}"
            )

    def __call__(self, t: ArrayLike) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        c = np.asarray(self.center, dtype=float)
        r = np.full_like(t, self.radius)
        return TrajectorySample(*_circle(t, r, self.omega, c, np.full_like(t, c[1])))


@dataclass(frozen=True)
class HorizontalSpiral:
    """Eq. (31): radius ``rate * t`` growing at 0.02 m/s, at 10 rad/s, in the plane y = 0.

    The default duration 3.5 s ends at a radius of 0.07 m, the edge of the Table 4 box.
    """

    rate: float = 0.02
    omega: float = 10.0
    duration: float = 3.5
    name: str = "horizontal_spiral"

    def __call__(self, t: ArrayLike) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        r = self.rate * t
        pos, vel, acc = _circle(t, r, self.omega, np.zeros(3), np.zeros_like(t))
        s, c = np.sin(self.omega * t), np.cos(self.omega * t)
        # d/dt of r(t) = rate t adds the radial terms
        vel = vel + self.rate * np.stack([s, np.zeros_like(t), c], axis=-1)
        acc = acc + 2 * self.rate * self.omega * np.stack([c, np.zeros_like(t), -s], axis=-1)
        return TrajectorySample(pos, vel, acc)


@dataclass(frozen=True)
class VerticalSpiral:
    """Eq. (32) as read in DESIGN.md: seven 8 s levels ``a = 0..6``.

    Level ``a`` is a circle of radius ``0.02 + 0.01 a`` at 10 rad/s at height
    ``-0.08 + 0.025 a``. Radius and height jump at the level boundaries (the paper notes
    the force spikes this causes); the velocity and acceleration returned are those of
    the circle within the level (the jumps are not differentiable).
    """

    base_radius: float = 0.02
    radius_step: float = 0.01
    base_height: float = -0.08
    height_step: float = 0.025
    levels: int = 7
    level_duration: float = 8.0
    omega: float = 10.0
    name: str = "vertical_spiral"

    @property
    def duration(self) -> float:  # type: ignore[override]
        return self.levels * self.level_duration

    def level(self, t: ArrayLike) -> Array:
        """Level index ``a`` at time ``t`` (clipped to the last level)."""
        t = np.asarray(t, dtype=float)
        return np.clip(np.floor(t / self.level_duration), 0, self.levels - 1)

    def __call__(self, t: ArrayLike) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        a = self.level(t)
        r = self.base_radius + self.radius_step * a
        y = self.base_height + self.height_step * a
        return TrajectorySample(*_circle(t, r, self.omega, np.zeros(3), y))


TRAJECTORIES: dict[str, type] = {
    "circle": Circle,
    "horizontal_spiral": HorizontalSpiral,
    "vertical_spiral": VerticalSpiral,
}


def make_trajectory(name: str) -> Trajectory:
    """The paper's trajectory ``name`` (``circle``, ``horizontal_spiral``, ``vertical_spiral``)."""
    key = name.replace("-", "_")
    if key not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {name!r}; choose from {sorted(TRAJECTORIES)}")
    return TRAJECTORIES[key]()
