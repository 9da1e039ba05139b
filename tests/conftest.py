"""Shared fixtures."""

from __future__ import annotations

import os

# headless offscreen rendering; must be set before MuJoCo is imported
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from rehab_gym.device.physics import DevicePhysics


@pytest.fixture
def physics() -> DevicePhysics:
    return DevicePhysics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_joint_configs(physics: DevicePhysics, rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform samples inside the model's joint ranges, in device coordinates."""
    lo, hi = physics.joint_range[:, 0], physics.joint_range[:, 1]
    q_mj = rng.uniform(lo + 0.05, hi - 0.05, size=(n, 3))
    q = q_mj.copy()
    q[:, 2] = q_mj[:, 1] + q_mj[:, 2]  # q3 = q2 + elbow_rel
    return q


@pytest.fixture
def report(capsys):
    """Print a measured number to the terminal, uncaptured, so test logs show it."""

    def _print(*args: object) -> None:
        with capsys.disabled():
            print(*args)

    return _print
