"""The therapy task: the commanded circle, the observation and the reward."""

from __future__ import annotations

from rehab_gym.task.circle_command import CircleCommand, MovingCircle
from rehab_gym.task.reward import RewardWeights, reward_terms

__all__ = ["CircleCommand", "MovingCircle", "RewardWeights", "reward_terms"]
