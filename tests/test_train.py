"""Training from a config: validation of the file, a tiny run, checkpoints and resume."""

from __future__ import annotations

import json

import pytest
import yaml

from rehab_gym.agents.config import TrainConfig
from rehab_gym.agents.train import latest_checkpoint, train
from rehab_gym.cli import main

TINY = {
    "name": "tiny", "algo": "ppo", "total_timesteps": 128, "n_envs": 1,
    "eval_freq": 10_000, "checkpoint_freq": 64,
    "env": {"session_s": 2.0},
    "hyperparameters": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
}  # fmt: skip


def write(tmp_path, data) -> str:
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize(
    "change, needle",
    [
        ({"learning_rat": 0.1}, "config key 'learning_rat' is unknown"),
        ({"algo": "dqn"}, "config key 'algo'"),
        ({"total_timesteps": -5}, "'total_timesteps' must be a positive integer"),
        ({"train_patients": "nobody"}, "no patient set 'nobody'"),
        ({"eval_patients": "test"}, "held out"),
        ({"env": {"session_s": -1.0}}, "'env.session_s' must be a positive number"),
        ({"env": {"gravity": 1.0}}, "'env.gravity' is unknown"),
        ({"n_eval_episodes": 4}, "'n_eval_episodes' was replaced: use 'eval_sessions_per_patient'"),
        ({"eval_sessions_per_patient": 0}, "'eval_sessions_per_patient' must be a positive"),
    ],
)
def test_bad_configs_are_refused_before_anything_runs(tmp_path, change, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        TrainConfig.load(write(tmp_path, {**TINY, **change}))


def test_cli_reports_a_bad_config_in_one_line(tmp_path, capsys) -> None:
    assert main(["train", "--config", write(tmp_path, {**TINY, "n_envs": 0})]) == 2
    err = capsys.readouterr().err
    assert "n_envs" in err and len(err.strip().splitlines()) == 1


def test_every_evaluation_runs_the_same_session_of_every_validation_patient(tmp_path) -> None:
    """The evaluation env holds each validation patient once, in the set's order; the
    callback re-seeds it before every evaluation, so two evaluations of one policy give
    the same returns (without the re-seed, the second evaluation's sessions differ)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy

    from rehab_gym.agents.train import eval_env, eval_seed
    from rehab_gym.physiology.patient import resolve_patients

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "normalize": False}))
    venv = eval_env(cfg)
    ids = [p.patient_id for p in resolve_patients("validation")]
    assert venv.num_envs == len(ids) == 8
    for _ in range(2):  # whatever the seed, env i's sessions are patient i's
        venv.reset()
        assert [e.unwrapped.patient.patient_id for e in venv.envs] == ids
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=32, batch_size=32)
    returns = []
    for reseed in (True, True, False):
        if reseed:
            venv.seed(eval_seed(cfg))
        r, _ = evaluate_policy(model, venv, n_eval_episodes=8, return_episode_rewards=True)
        returns.append(sorted(r))
    assert returns[0] == returns[1] and returns[2] != returns[0]


def test_training_evaluates_an_unchanged_policy_alike_every_time(tmp_path) -> None:
    """With learning rate 0 the policy never changes, so evaluations that run the same
    sessions give the same returns: the training's callback re-seeds them."""
    import numpy as np

    data = {**TINY, "total_timesteps": 96, "eval_freq": 32, "normalize": False}
    data["hyperparameters"] = {**TINY["hyperparameters"], "learning_rate": 0.0}
    info = train(TrainConfig.load(write(tmp_path, data)), tmp_path / "run", progress_bar=False)
    results = np.load(tmp_path / "run" / "eval" / "evaluations.npz")["results"]
    assert results.shape == (3, 8) and info["validation_sessions"] == 8
    assert (results == results[0]).all()


def test_tiny_training_checkpoints_and_resumes(tmp_path) -> None:
    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64}))
    out = tmp_path / "run"
    first = train(cfg, out, progress_bar=False)
    assert first["total_timesteps"] == 64
    ckpt = latest_checkpoint(out)
    assert ckpt is not None and ckpt.name == "model_64_steps.zip"
    # an interrupted run continues from its latest checkpoint
    cfg.total_timesteps = 128
    second = train(cfg, out, resume=True, progress_bar=False)
    assert second["resumed_from"] == str(ckpt)
    assert second["total_timesteps"] == 128
    assert (out / "model.zip").exists() and (out / "model_vecnormalize.pkl").exists()
    assert json.loads((out / "training.json").read_text())["total_timesteps"] == 128


@pytest.mark.slow
def test_killed_training_resumes_from_its_latest_checkpoint(tmp_path) -> None:
    """Kill a training run after its first checkpoint, resume it, and let it finish."""
    import signal
    import subprocess
    import sys
    import time

    cfg = write(tmp_path, {**TINY, "total_timesteps": 100_000, "checkpoint_freq": 64})
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "rehab_gym.cli",
        "train",
        "--config",
        cfg,
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while latest_checkpoint(out) is None and time.time() < deadline and proc.poll() is None:
        time.sleep(0.5)
    time.sleep(2.0)  # let it get past the checkpoint
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    ckpt = latest_checkpoint(out)
    assert ckpt is not None and not (out / "model.zip").exists()
    steps_at_kill = int(ckpt.stem.split("_")[-2])
    target = steps_at_kill + 128
    proc = subprocess.run(
        [*cmd, "--resume", "--timesteps", str(target), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    info = json.loads(proc.stdout)
    assert info["resumed_from"] == str(ckpt)
    assert info["total_timesteps"] >= target
    # no evaluation fell in the resumed 128 decisions: no best reward, and valid JSON
    assert info["best_validation_reward"] is None
    assert (out / "model.zip").exists()
