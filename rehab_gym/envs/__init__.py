"""Gymnasium environments of rehab_gym."""

from __future__ import annotations

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

__all__ = ["RehabCircleEnv"]
