"""Same seed, same session: across processes and across SubprocVecEnv workers."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

SCRIPT = """
import numpy as np
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
env = RehabCircleEnv(patients="train", session_s=1.0)
obs, info = env.reset(seed=11)
rows = [obs]
for a in np.linspace(-1, 1, 40, dtype=np.float32).reshape(10, 4):
    rows.append(env.step(a)[0])
np.save(sys.argv[1], np.array(rows))
"""


def rollout_here() -> np.ndarray:
    env = RehabCircleEnv(patients="train", session_s=1.0)
    obs, _ = env.reset(seed=11)
    rows = [obs]
    for a in np.linspace(-1, 1, 40, dtype=np.float32).reshape(10, 4):
        rows.append(env.step(a)[0])
    return np.array(rows)


def test_bit_identical_in_another_process(tmp_path) -> None:
    out = tmp_path / "obs.npy"
    subprocess.run(
        [sys.executable, "-c", "import sys\n" + SCRIPT, str(out)], check=True, timeout=300
    )
    assert np.array_equal(np.load(out), rollout_here())


def test_subproc_workers_reproduce_and_differ_by_seed() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def run() -> np.ndarray:
        venv = SubprocVecEnv([lambda: RehabCircleEnv(patients="train", session_s=1.0)] * 2)
        venv.seed(21)
        rows = [venv.reset()]
        for _ in range(5):
            rows.append(venv.step(np.full((2, 4), 0.3, np.float32))[0])
        venv.close()
        return np.array(rows)

    a, b = run(), run()
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, 0], a[:, 1])  # the two workers got distinct seeds
