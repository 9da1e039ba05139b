"""Headless rendering chooses or names MUJOCO_GL=egl; a spawned worker that never
imported rehab_gym makes the env by its module-prefixed id."""

from __future__ import annotations

import multiprocessing as mp
import os
import subprocess
import sys

import pytest

MAKE = "env = gym.make('RehabCircle-v1', patients='default', render_mode='rgb_array')\n"


def _run(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    clean = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")
    }
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={**clean, **env},
        timeout=300, check=False,
    )  # fmt: skip


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="EGL is the Linux backend")
def test_without_a_display_import_chooses_egl_and_renders() -> None:
    out = _run(
        "import os, numpy as np, gymnasium as gym, rehab_gym\n"
        "print(os.environ['MUJOCO_GL'])\n" + MAKE + "env.reset(seed=0)\n"
        "print(env.render().shape)\n"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["egl", "(480,", "640,", "3)"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="GLFW needs a display")
def test_a_backend_that_cannot_render_headless_is_named_in_the_error() -> None:
    out = _run(
        "import gymnasium as gym, rehab_gym\n" + MAKE + "env.reset(seed=0)\n"
        "try:\n"
        "    env.render()\n"
        "except RuntimeError as e:\n"
        "    print('ERROR', e)\n",
        MUJOCO_GL="glfw",
    )
    assert "ERROR cannot create an OpenGL context" in out.stdout, out.stdout + out.stderr
    assert "MUJOCO_GL=egl" in out.stdout


def _make_in_a_fresh_process(queue) -> None:  # type: ignore[no-untyped-def]
    import gymnasium as gym

    env = gym.make("rehab_gym:RehabCircle-v1", patients="default", session_s=0.2)
    obs, _ = env.reset(seed=0)
    queue.put((env.spec.id, obs.shape, env.spec.max_episode_steps))


def test_a_spawned_worker_makes_the_env_by_its_module_prefixed_id() -> None:
    ctx = mp.get_context("spawn")  # a fresh interpreter: nothing imported rehab_gym
    queue = ctx.Queue()
    worker = ctx.Process(target=_make_in_a_fresh_process, args=(queue,))
    worker.start()
    worker.join(300)
    assert worker.exitcode == 0
    assert queue.get(timeout=5) == ("RehabCircle-v1", (23,), None)
