"""The therapy circle as the policy commands it: rate-limited parameters, a smooth path.

The policy sets a *target* circle (centre ``(x, y, z)`` and radius); the commanded
circle moves toward it at bounded rates, so the guided path stays trackable. Within one
decision interval the parameters move linearly; the desired tip position is::

    p(t) = c(t) + r(t) (sin(w t), 0, cos(w t))

with the phase ``w t`` running continuously (the circle keeps turning while it moves).
:class:`MovingCircle` is that path for one interval, with exact velocity and
acceleration (the parameters' own motion included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rehab_gym.trajectories import TrajectorySample

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MovingCircle:
    """A circle whose centre and radius move linearly from time ``t0``."""

    center0: tuple[float, float, float]
    center_rate: tuple[float, float, float]
    radius0: float
    radius_rate: float
    t0: float
    omega: float = 10.0
    duration: float = np.inf
    name: str = "moving_circle"

    def __call__(self, t: ArrayLike) -> TrajectorySample:
        t = np.asarray(t, dtype=float)
        tau = (t - self.t0)[..., None]
        c0, cd = np.asarray(self.center0), np.asarray(self.center_rate)
        center = c0 + tau * cd
        r = (self.radius0 + (t - self.t0) * self.radius_rate)[..., None]
        s, c = np.sin(self.omega * t)[..., None], np.cos(self.omega * t)[..., None]
        zero = np.zeros_like(s)
        u = np.concatenate([s, zero, c], axis=-1)  # radial unit vector
        du = np.concatenate([c, zero, -s], axis=-1) * self.omega
        pos = center + r * u
        vel = cd + self.radius_rate * u + r * du
        acc = 2 * self.radius_rate * du - r * self.omega**2 * u
        return TrajectorySample(pos, vel, acc)

    def sample_into(self, t: Array, position: Array, velocity: Array) -> None:
        """Position and velocity rows at the times ``t`` (n,) into (n, 3) arrays: the
        same path as :meth:`__call__`, compiled (the session's compiled interval samples
        it the same way, from :meth:`compiled_params`)."""
        from rehab_gym.compiled.interval import moving_circle  # numba: only when used

        moving_circle(self.compiled_params(), t, position, velocity)

    def compiled_params(self) -> tuple[float, ...]:
        """The path's parameters as :func:`rehab_gym.compiled.interval.moving_circle`
        takes them: ``(centre x, y, z, its rate x, y, z, radius, its rate, t0, omega)``."""
        c, r = self.center0, self.center_rate
        return (
            float(c[0]), float(c[1]), float(c[2]), float(r[0]), float(r[1]), float(r[2]),
            float(self.radius0), float(self.radius_rate), float(self.t0), float(self.omega),
        )  # fmt: skip


@dataclass
class CircleCommand:
    """Rate-limited circle parameters (device frame, m and m/s).

    Args:
        center: the current centre ``(x, y, z)``.
        radius: the current radius.
        max_center_speed: largest speed of the centre (m/s).
        max_radius_rate: largest rate of change of the radius (m/s).
    """

    center: Array
    radius: float
    max_center_speed: float = 0.02
    max_radius_rate: float = 0.01

    def plan(
        self, target_center: ArrayLike, target_radius: float, t0: float, dt: float, omega: float
    ) -> MovingCircle:
        """The path for the interval ``[t0, t0 + dt]`` toward the target; advances the state."""
        # plain floats: it runs once per decision, on three numbers
        tx, ty, tz = np.asarray(target_center, dtype=float).tolist()
        cx, cy, cz = self.center.tolist()
        dx, dy, dz = tx - cx, ty - cy, tz - cz
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        step = min(dist, self.max_center_speed * dt)
        rate = (
            (dx / dist * step / dt, dy / dist * step / dt, dz / dist * step / dt)
            if dist > 0
            else (0.0, 0.0, 0.0)
        )
        limit = self.max_radius_rate * dt
        dr = min(max(float(target_radius) - self.radius, -limit), limit)
        path = MovingCircle(
            (cx, cy, cz),
            rate,
            float(self.radius),
            dr / dt,
            t0,
            omega,  # type: ignore[arg-type]
        )
        self.center = np.array([cx + rate[0] * dt, cy + rate[1] * dt, cz + rate[2] * dt])
        self.radius = self.radius + dr
        return path
