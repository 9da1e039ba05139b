"""rehab_gym: a simulator for adaptive robotic rehabilitation with the human in the loop."""

from __future__ import annotations

import os
import sys

__version__ = "0.2.0"

ENV_ID = "RehabCircle-v0"
ENV_ID_V1 = "RehabCircle-v1"
#: decisions in a default session (60 s at 0.1 s). The registrations set no
#: ``max_episode_steps``: a session ends itself after its own number of decisions, with
#: ``terminated`` and ``info["termination_reason"]`` (a registration limit of 600 cut any
#: longer session at 60 s, without a reason)
MAX_EPISODE_STEPS = 600


def _default_offscreen_gl() -> None:
    """On a Linux machine without a display, MuJoCo's default OpenGL backend (GLFW)
    cannot render; choose EGL (offscreen) unless the user chose a backend. MuJoCo reads
    ``MUJOCO_GL`` when it is first imported, so this runs before rehab_gym imports it;
    if it was imported earlier, the renderer's error names the setting instead."""
    if (
        sys.platform.startswith("linux")
        and "MUJOCO_GL" not in os.environ
        and not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
    ):
        os.environ["MUJOCO_GL"] = "egl"


def register_envs() -> None:
    """Register ``RehabCircle-v0`` and ``RehabCircle-v1`` with gymnasium (idempotent),
    each with its batched vector env (:mod:`rehab_gym.envs.vector`) as its
    ``vector_entry_point``.

    Runs on ``import rehab_gym``; ``gym.make("rehab_gym:RehabCircle-v1")`` imports the
    package itself, so the ids work without an explicit import (and in worker processes
    that never imported rehab_gym, such as TorchRL's spawned ``ParallelEnv`` workers).
    """
    from gymnasium.envs.registration import register, registry

    for env_id, entry, vector_entry in (
        (ENV_ID, "rehab_gym.envs.rehab_circle_v0:RehabCircleEnv", "rehab_gym.envs.vector:make_v0"),
        (ENV_ID_V1, "rehab_gym.envs.rehab_circle_v1:RehabCircleV1Env",
         "rehab_gym.envs.vector:make_v1"),
    ):  # fmt: skip
        if env_id not in registry:
            register(id=env_id, entry_point=entry, vector_entry_point=vector_entry)


_default_offscreen_gl()
register_envs()

__all__ = ["ENV_ID", "ENV_ID_V1", "MAX_EPISODE_STEPS", "__version__", "register_envs"]
