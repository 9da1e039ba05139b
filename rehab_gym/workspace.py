"""Manipulability map of the device model and its admissible region.

A point is *admissible* when the elbow-up inverse kinematics reaches it, the joint
coordinates are inside the model's joint ranges with a margin, and the
manipulability ``M = sqrt(det(J J^T))`` (paper eq. 42) is at least a fraction of its
value at the home position. The map is compared with the paper's Table 4 box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rehab_gym.device.physics import DevicePhysics
from rehab_gym.geometry import AXES, Box

Array = NDArray[np.float64]

#: default admissibility thresholds (documented in the CLI's --help)
DEFAULT_MIN_RELATIVE_MANIPULABILITY = 0.25
DEFAULT_JOINT_MARGIN_RAD = 0.05


@dataclass
class WorkspaceMap:
    """Manipulability on a regular grid ``axes[0] x axes[1] x axes[2]`` (x, y, z)."""

    axes: tuple[Array, Array, Array]
    manipulability: Array  # (nx, ny, nz), NaN where unreachable or outside joint ranges
    admissible: NDArray[np.bool_]  # (nx, ny, nz)
    home_manipulability: float
    min_relative: float
    joint_margin: float
    physics: DevicePhysics

    def points(self) -> Array:
        grid = np.meshgrid(*self.axes, indexing="ij")
        return np.stack(grid, axis=-1)

    def admissible_extent(self) -> Box:
        """Bounding box of the admissible grid points (``ValueError`` if there is none)."""
        pts = self.points()[self.admissible]
        if len(pts) == 0:
            raise ValueError(
                f"no grid point is admissible (joint_margin {self.joint_margin} rad, "
                f"min_relative {self.min_relative}): ask for less"
            )
        return Box(tuple(pts.min(axis=0)), tuple(pts.max(axis=0)))  # type: ignore[arg-type]

    def axis_extent_through(self, center: Array) -> dict[str, tuple[float, float]]:
        """Admissible interval along each axis through ``center`` (grid resolution)."""
        out = {}
        idx = [int(np.argmin(np.abs(a - c))) for a, c in zip(self.axes, center, strict=True)]
        for ax in range(3):
            sl = list(idx)
            sl[ax] = slice(None)
            line = self.admissible[tuple(sl)]
            vals = self.axes[ax][line]
            out[AXES[ax]] = (float(vals.min()), float(vals.max())) if vals.size else (np.nan,) * 2
        return out

    def compare_with_box(self, box: Box) -> dict[str, object]:
        """How the admissible region covers ``box`` (fractions of the box's grid points)."""
        pts = self.points()
        inside = box.contains(pts)
        reach = np.isfinite(self.manipulability)
        m_in = self.manipulability[inside & reach]
        corners = np.array(
            [
                [box.lower[i] if (c >> i) & 1 == 0 else box.upper[i] for i in range(3)]
                for c in range(8)
            ]
        )
        q = self.physics.kinematics.inverse(corners, check=False)
        corner_ok = np.isfinite(q[:, 0]) & self.physics.within_limits(
            np.nan_to_num(q), self.joint_margin
        )
        extent = self.admissible_extent()
        return {
            "box_admissible_fraction": float(np.mean(self.admissible[inside])),
            "box_reachable_fraction": float(np.mean(reach[inside])),
            "box_min_relative_manipulability": float(np.min(m_in) / self.home_manipulability),
            "box_corners_reachable": int(np.sum(corner_ok)),
            "admissible_extent_m": {
                a: [extent.lower[i], extent.upper[i]] for i, a in enumerate(AXES)
            },
            "admissible_extent_through_origin_m": {
                k: list(v) for k, v in self.axis_extent_through(np.zeros(3)).items()
            },
        }


def manipulability_map(
    *,
    half_width: float = 0.2,
    resolution: float = 0.005,
    min_relative: float = DEFAULT_MIN_RELATIVE_MANIPULABILITY,
    joint_margin: float = DEFAULT_JOINT_MARGIN_RAD,
    physics: DevicePhysics | None = None,
) -> WorkspaceMap:
    """Map manipulability on a cube ``[-half_width, half_width]^3`` around the origin.

    Args:
        half_width: half the side of the mapped cube (m).
        resolution: grid spacing (m).
        min_relative: admissible points need ``M >= min_relative * M(home)``.
        joint_margin: admissible points keep this distance from the joint limits (rad).
        physics: the device model (its kinematics and joint ranges).
    """
    for name, val in (("half_width", half_width), ("resolution", resolution)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a positive number of metres, got {val}")
    if resolution > half_width:
        raise ValueError(f"resolution {resolution} m is coarser than the half width {half_width} m")
    if not 0 <= min_relative < 1:
        raise ValueError(f"min_relative must be in [0, 1), got {min_relative}")
    physics = physics or DevicePhysics()
    # a margin of half the narrowest joint range leaves no posture admissible
    widest = float(np.min(np.diff(physics.joint_range, axis=1))) / 2
    if not (np.isfinite(joint_margin) and 0 <= joint_margin < widest):
        raise ValueError(
            f"joint_margin must be in [0, {widest:.3f}) rad (half the narrowest joint "
            f"range), got {joint_margin}"
        )
    kin = physics.kinematics
    n = round(2 * half_width / resolution) + 1
    ax = np.linspace(-half_width, half_width, n)
    pts = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1)
    q = kin.inverse(pts, check=False)
    reach = np.isfinite(q[..., 0])
    q0 = np.where(reach[..., None], q, 0.0)
    in_limits = physics.within_limits(q0) & reach
    m = np.where(in_limits, kin.manipulability(q0), np.nan)
    m_home = float(kin.manipulability(kin.home))
    admissible = (
        physics.within_limits(q0, joint_margin)
        & reach
        & (np.nan_to_num(m) >= min_relative * m_home)
    )
    if not admissible.any():
        raise ValueError(
            f"no grid point is admissible with joint_margin {joint_margin} rad and "
            f"min_relative {min_relative}: ask for less"
        )
    return WorkspaceMap(
        (ax, ax.copy(), ax.copy()), m, admissible, m_home, min_relative, joint_margin, physics
    )
