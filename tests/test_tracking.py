"""PD+G tracking of the paper's trajectories by the simulated device."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.tracking import track
from rehab_gym.trajectories import Circle, HorizontalSpiral, VerticalSpiral


def test_circle_is_tracked_well_under_a_millimetre() -> None:
    result = track(Circle(), duration=4.0)
    m = result.metrics(settle_time=1.0)
    assert m["rmse_mm"]["total"] < 1.0
    assert m["max_error_mm"] < 1.5
    assert m["saturation_fraction"] == 0.0
    # the start from home (30 mm from the circle's first point) saturates briefly
    assert m["saturation_fraction_all"] > 0.0


def test_horizontal_spiral_tracking() -> None:
    m = track(HorizontalSpiral()).metrics()
    assert m["rmse_mm"]["total"] < 2.0
    assert m["desired_outside_joint_limits_fraction"] == 0.0


def test_vertical_spiral_force_spikes_at_the_level_jumps() -> None:
    vs = VerticalSpiral()
    result = track(vs, duration=24.0)
    tau = np.abs(result.torque).max(axis=1)
    t = result.time
    jumps = [8.0, 16.0]
    near = np.zeros_like(t, dtype=bool)
    for tj in jumps:
        near |= (t >= tj) & (t < tj + 0.3)
    steady = (t > 2.0) & ~near
    for tj in jumps:
        window = (t >= tj) & (t < tj + 0.05)
        assert tau[window].max() > 3.0 * tau[steady].max()
    assert result.metrics(settle_time=1.0)["saturation_fraction"] > 0.0


def test_metrics_refuse_a_settle_time_longer_than_the_run() -> None:
    result = track(Circle(), duration=0.2)
    with pytest.raises(ValueError, match="settle time"):
        result.metrics(settle_time=1.0)


def test_duration_must_be_positive() -> None:
    with pytest.raises(ValueError, match="duration must be a positive"):
        track(Circle(), duration=-1.0)
