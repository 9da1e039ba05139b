"""The paper's trajectories (eq. 30-32): values and derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.trajectories import Circle, HorizontalSpiral, VerticalSpiral, make_trajectory


@pytest.mark.parametrize(
    "traj", [Circle(), HorizontalSpiral(), Circle(0.05, 7.0, (0.01, 0.02, -0.01))]
)
def test_velocity_and_acceleration_are_derivatives(traj) -> None:
    t = np.linspace(0.1, 3.0, 50)
    h = 1e-6
    s, sp, sm = traj(t), traj(t + h), traj(t - h)
    np.testing.assert_allclose(s.velocity, (sp.position - sm.position) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(s.acceleration, (sp.velocity - sm.velocity) / (2 * h), atol=1e-5)


def test_circle_is_eq30() -> None:
    t = np.array([0.0, 0.1, 1.0])
    p = Circle()(t).position
    np.testing.assert_allclose(p[:, 0], 0.03 * np.sin(10 * t))
    np.testing.assert_allclose(p[:, 2], 0.03 * np.cos(10 * t))
    np.testing.assert_allclose(p[:, 1], 0.0)


def test_horizontal_spiral_is_eq31() -> None:
    t = np.array([0.5, 2.0, 3.5])
    p = HorizontalSpiral()(t).position
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 2]), 0.02 * t)
    np.testing.assert_allclose(p[:, 1], 0.0)


def test_vertical_spiral_levels() -> None:
    vs = VerticalSpiral()
    assert vs.duration == 56.0
    t = 8.0 * np.arange(7) + 4.0
    p = vs(t).position
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 2]), 0.02 + 0.01 * np.arange(7))
    np.testing.assert_allclose(p[:, 1], -0.08 + 0.025 * np.arange(7))
    assert p[-1, 1] == pytest.approx(0.07)
    # within a level the derivatives are the circle's
    tt = np.linspace(8.5, 15.5, 20)
    h = 1e-6
    np.testing.assert_allclose(
        vs(tt).velocity, (vs(tt + h).position - vs(tt - h).position) / (2 * h), atol=1e-6
    )


def test_unknown_trajectory_is_named() -> None:
    with pytest.raises(ValueError, match="unknown trajectory 'square'"):
        make_trajectory("square")
    assert make_trajectory("vertical-spiral").name == "vertical_spiral"
