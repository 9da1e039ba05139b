"""A trained stable-baselines3 agent behind the common ``predict`` protocol."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np


class TrainedPolicy:
    """An SB3 model plus the observation normalisation it was trained with.

    ``predict`` normalises raw environment observations with the saved
    ``VecNormalize`` statistics (if any) and returns the model's action.
    """

    def __init__(
        self,
        model: Any,
        obs_rms: Any = None,
        clip_obs: float = 10.0,
        epsilon: float = 1e-8,
        name: str | None = None,
    ) -> None:
        self.model = model
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.name = name or type(model).__name__

    @classmethod
    def load(cls, algo: str, path: Path) -> TrainedPolicy:
        import stable_baselines3 as sb3

        classes = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C}
        if algo not in classes:
            raise ValueError(f"unknown algorithm {algo!r}; choose from {sorted(classes)}")
        if not path.exists():
            raise ValueError(f"no model file {path}")
        model = classes[algo].load(str(path), device="cpu")
        stats = path.with_name(path.stem + "_vecnormalize.pkl")
        obs_rms, clip = None, 10.0
        if stats.exists():
            with stats.open("rb") as fh:
                vn = pickle.load(fh)
            obs_rms, clip = vn.obs_rms, vn.clip_obs
        return cls(model, obs_rms, clip, name=f"{algo.upper()}({path.stem})")

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.obs_rms is None:
            return obs
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = self.normalize(np.asarray(observation, dtype=np.float32))
        return self.model.predict(obs, state, episode_start, deterministic)
