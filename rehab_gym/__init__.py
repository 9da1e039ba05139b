"""rehab_gym: a simulator for adaptive robotic rehabilitation with the human in the loop."""

from __future__ import annotations

__version__ = "0.1.0"

ENV_ID = "RehabCircle-v0"


def register_envs() -> None:
    """Register ``RehabCircle-v0`` with gymnasium (idempotent).

    Runs on ``import rehab_gym``; ``gym.make("rehab_gym:RehabCircle-v0")`` imports the
    package itself, so the id works without an explicit import.
    """
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="rehab_gym.envs.rehab_circle_v0:RehabCircleEnv")


register_envs()

__all__ = ["ENV_ID", "__version__", "register_envs"]
