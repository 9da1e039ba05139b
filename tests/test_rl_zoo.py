"""RL Zoo runs RehabCircle-v0 unchanged."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.slow
def test_rl_zoo_trains_ppo(tmp_path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "rl_zoo3.train",
            "--algo",
            "ppo",
            "--env",
            "RehabCircle-v0",
            "--gym-packages",
            "rehab_gym",
            "-n",
            "2000",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "logs" / "ppo").is_dir()
