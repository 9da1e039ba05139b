"""A trained stable-baselines3 agent behind the common ``predict`` protocol."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np


def algorithm_class(algo: str) -> Any:
    """The stable-baselines3 (or sb3-contrib) class of ``algo`` (:data:`ALGORITHMS`)."""
    import sb3_contrib
    import stable_baselines3 as sb3

    from rehab_gym.agents.registry import ALGORITHMS

    classes = {
        "ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C,
        "recurrentppo": sb3_contrib.RecurrentPPO, "tqc": sb3_contrib.TQC,
    }  # fmt: skip
    assert set(classes) == set(ALGORITHMS)
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
    return classes[algo]


def policy_name(algo: str) -> str:
    """The policy ``algo`` trains: an LSTM for ``recurrentppo``, an MLP otherwise."""
    return "MlpLstmPolicy" if algo == "recurrentppo" else "MlpPolicy"


class TrainedPolicy:
    """An SB3 model plus the ``VecNormalize`` statistics it was trained with.

    ``predict`` normalises raw environment observations with SB3's own
    ``VecNormalize.normalize_obs`` (when statistics were saved) and returns the model's
    action.
    """

    def __init__(self, model: Any, normalization: Any = None, name: str | None = None) -> None:
        self.model = model
        self.normalization = normalization
        self.name = name or type(model).__name__

    @property
    def obs_rms(self) -> Any:
        """The observation running mean and variance, or ``None`` without normalisation."""
        return None if self.normalization is None else self.normalization.obs_rms

    @classmethod
    def load(cls, algo: str, path: Path) -> TrainedPolicy:
        model_cls = algorithm_class(algo)
        if not path.exists():
            raise ValueError(f"no model file {path}")
        model = model_cls.load(str(path), device="cpu")
        stats = path.with_name(path.stem + "_vecnormalize.pkl")
        normalization = None
        if stats.exists():
            with stats.open("rb") as fh:
                normalization = pickle.load(fh)
        return cls(model, normalization, name=f"{algo.upper()}({path.stem})")

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if self.normalization is not None:
            obs = self.normalization.normalize_obs(obs)
        return self.model.predict(obs, state, episode_start, deterministic)
