"""Training from a config: validation of the file, a tiny run, checkpoints and resume."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

from rehab_gym.agents.config import TrainConfig
from rehab_gym.agents.train import _save_atomically, checkpoints, latest_checkpoint, train
from rehab_gym.cli import main
from tests.conftest import acts_as_the_model_on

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


@pytest.mark.parametrize(
    "change, message",
    [
        (
            {"env_id": "Pong-v5"},
            "config key 'env_id': 'Pong-v5' is not one of RehabCircle-v0, RehabCircle-v1",
        ),
        ({"vec_env": "ray"}, "config key 'vec_env': 'ray' is not one of batched, subproc, dummy"),
        (
            {"algo": "dqn"},
            "config key 'algo': 'dqn' is not one of ppo, sac, td3, a2c, recurrentppo, tqc",
        ),
        ({"n_envs": True}, "config key 'n_envs' must be a positive integer, got True"),
        ({"n_envs": "2"}, "config key 'n_envs' must be a positive integer, got '2'"),
        ({"frame_stack": 0}, "config key 'frame_stack' must be a positive integer, got 0"),
        (
            {"train_patients": "nobody"},
            "config key 'train_patients': no patient set 'nobody'; "
            "choose from train, validation, test",
        ),
        (
            {"train_patients": "test"},
            "the test set is held out: train and evaluate on train / validation",
        ),
        ({"env": {"session_s": 0}}, "config key 'env.session_s' must be a positive number, got 0"),
        (
            {"env": {"session_s": True}},
            "config key 'env.session_s' must be a positive number, got True",
        ),
        (
            {"env": {"session_s": "60"}},
            "config key 'env.session_s' must be a positive number, got '60'",
        ),
        (
            {"env": {"gravity": 1}},
            "config key 'env.gravity' is unknown; allowed: session_s, "
            "decision_s, prescribed_radius, omega, max_center_speed, max_radius_rate",
        ),
        ({"env": [1]}, "config key 'env' must be a mapping"),
        ({"hyperparameters": 3}, "config key 'hyperparameters' must be a mapping"),
        ({"policy_kwargs": "big"}, "config key 'policy_kwargs' must be a mapping"),
        (
            {"visit_summary": [3, 3]},
            "config key 'visit_summary' must be true, false, three positive integers "
            "[cells_x, cells_y, cells_z] or a mapping of cells and min_visits, got [3, 3]",
        ),
        (
            {"visit_summary": "yes"},
            "config key 'visit_summary' must be true, false, three positive integers "
            "[cells_x, cells_y, cells_z] or a mapping of cells and min_visits, got 'yes'",
        ),
        (
            {"visit_summary": {"cells": [3, 3, 3], "min_visit": 2}},
            "config key 'visit_summary.min_visit' is unknown; allowed: cells, min_visits",
        ),
        (
            {"visit_summary": {"min_visits": 0}},
            "config key 'visit_summary.min_visits' must be a positive integer, got 0",
        ),
        *[
            (
                {"hyperparameters": {key: bad}},
                f"config key 'hyperparameters.{key}' must be "
                + ("a number of at least 0" if key == "learning_rate" else "a positive number")
                + f" or a linear schedule 'lin_<positive number>' (to 0 at the end), got {bad!r}",
            )
            for key, bad in [
                ("learning_rate", "lin_"),
                ("learning_rate", "lin_-1e-4"),
                ("learning_rate", "lin_nan"),
                ("learning_rate", "lin_1_0"),
                ("learning_rate", "cos_1e-4"),
                ("learning_rate", [1e-4]),
                ("learning_rate", True),
                ("learning_rate", -0.1),
                ("clip_range", "lin_0"),
                ("clip_range", "lin_inf"),
                ("clip_range", 0.0),
                ("clip_range_vf", "lin_x"),
            ]
        ],
        (
            {"hyperparameters": {"learning_rate": "1e-4"}},
            "config key 'hyperparameters.learning_rate' must be a number of at least 0 or a "
            "linear schedule 'lin_<positive number>' (to 0 at the end), got '1e-4' (YAML reads "
            "1e-4 as text: write it with a decimal point, e.g. 1.0e-4)",
        ),
    ],
)
def test_config_errors_name_the_key_the_value_and_the_choices(tmp_path, change, message) -> None:
    with pytest.raises(ValueError) as err:
        TrainConfig.load(write(tmp_path, {**TINY, **change}))
    assert str(err.value) == message


def test_a_yaml_list_train_freq_reaches_sb3_as_its_tuple(tmp_path) -> None:
    """YAML has no tuples and SB3 wraps anything but a tuple as a step count, so a
    ``[1, episode]`` train_freq must arrive as ``(1, "episode")`` (RL Zoo does the same)."""
    from stable_baselines3 import SAC

    data = {**TINY, "algo": "sac", "hyperparameters": {"train_freq": [1, "episode"]}}
    cfg = TrainConfig.load(write(tmp_path, data))
    assert cfg.hyperparameters["train_freq"] == (1, "episode")
    env = gym.make("RehabCircle-v1", session_s=1.0)
    model = SAC("MlpPolicy", env, device="cpu", **cfg.hyperparameters)
    assert model.train_freq.unit.value == "episode" and model.train_freq.frequency == 1


def test_config_file_errors_say_which_file_and_what(tmp_path) -> None:
    import re

    from rehab_gym.agents.config import TrainConfig as C

    missing = tmp_path / "nope.yaml"
    with pytest.raises(ValueError, match=f"^no config file {re.escape(str(missing))}$"):
        C.load(missing)
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ValueError) as err:
        C.load(bad)
    assert str(err.value).startswith(f"config {bad} is not valid YAML: while parsing")
    assert "\n" not in str(err.value)  # the parser's first line only
    for text, message in (("- 1\n", "must be a mapping of keys to values"),
                          ("name: x\nalgo: ppo\n", "needs the key 'total_timesteps'")):  # fmt: skip
        bad.write_text(text)
        with pytest.raises(ValueError) as err:
            C.load(bad)
        assert str(err.value) == f"config {bad} {message}"
    bad.write_text(yaml.safe_dump({**TINY, "learning_rat": 1}))
    with pytest.raises(ValueError) as err:
        C.load(bad)
    allowed = sorted(f.name for f in __import__("dataclasses").fields(C))
    assert str(err.value) == f"config key 'learning_rat' is unknown; allowed: {', '.join(allowed)}"
    # a positive fraction of a second is a valid setting
    assert C.load(write(tmp_path, {**TINY, "env": {"session_s": 0.5}})).env == {"session_s": 0.5}
    assert C.load(write(tmp_path, {**TINY, "env": {"session_s": 1}})).env == {"session_s": 1}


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


def test_the_batched_evaluation_runs_dummyvecenvs_sessions(tmp_path) -> None:
    """With ``vec_env: batched`` the evaluation's sessions run batched (``BatchedVecEnv``,
    on as many threads as training's sessions), and ``evaluate_policy`` gives the very
    returns and lengths of the same sessions one after the other in ``DummyVecEnv``
    (``vec_env: dummy``)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.train import eval_env, eval_seed
    from rehab_gym.agents.vec_env import BatchedVecEnv

    runs = {}
    for kind in ("batched", "dummy"):
        cfg = TrainConfig.load(write(tmp_path, {**TINY, "vec_env": kind, "normalize": False}))
        venv = eval_env(cfg)
        assert isinstance(venv, BatchedVecEnv if kind == "batched" else DummyVecEnv)
        if kind == "batched":  # as many threads as training's one session (a Ray task's CPUs)
            assert venv.batch.threads == 1
        model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=32, batch_size=32)
        venv.seed(eval_seed(cfg))
        runs[kind] = evaluate_policy(model, venv, n_eval_episodes=8, return_episode_rewards=True)
        venv.close()
    assert runs["batched"] == runs["dummy"] and len(runs["dummy"][0]) == 8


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


def test_a_linear_schedule_reaches_sb3_and_falls_to_zero_over_the_run(tmp_path) -> None:
    """``lin_<v>`` (RL Zoo's form) starts at ``v`` and ends at 0 with the run: SB3 sets
    the optimiser's rate from the schedule before each update, so after the last update
    of a 128-decision run (its progress left 0) the rate is 0; a constant stays put. The
    clip range follows the same schedule."""
    data = {**TINY, "normalize": False}
    data["hyperparameters"] = {
        **TINY["hyperparameters"], "learning_rate": "lin_0.002", "clip_range": "lin_0.3"
    }  # fmt: skip
    cfg = TrainConfig.load(write(tmp_path, data))
    train(cfg, tmp_path / "run", progress_bar=False)
    # the config and the run's record keep the text
    assert cfg.hyperparameters["learning_rate"] == "lin_0.002"
    settings = json.loads((tmp_path / "run" / "run_config.json").read_text())
    assert settings["hyperparameters"]["learning_rate"] == "lin_0.002"
    from stable_baselines3 import PPO

    model = PPO.load(str(tmp_path / "run" / "model.zip"), device="cpu")
    assert model.lr_schedule(1.0) == pytest.approx(0.002)
    assert model.lr_schedule(0.25) == pytest.approx(0.0005)
    assert model.clip_range(0.5) == pytest.approx(0.15)
    assert model.policy.optimizer.param_groups[0]["lr"] == 0.0
    assert model.num_timesteps == 128
    data["hyperparameters"]["learning_rate"] = 0.002
    train(TrainConfig.load(write(tmp_path, data)), tmp_path / "constant", progress_bar=False)
    constant = PPO.load(str(tmp_path / "constant" / "model.zip"), device="cpu")
    assert constant.policy.optimizer.param_groups[0]["lr"] == pytest.approx(0.002)
    # a resume to a larger total goes on along the longer schedule, to 0 at its end
    short = {**data, "total_timesteps": 64, "checkpoint_freq": 64}
    short["hyperparameters"] = {**data["hyperparameters"], "learning_rate": "lin_0.002"}
    cfg = TrainConfig.load(write(tmp_path, short))
    train(cfg, tmp_path / "resumed", progress_bar=False)
    cfg.total_timesteps = 128
    train(cfg, tmp_path / "resumed", resume=True, progress_bar=False)
    resumed = PPO.load(str(tmp_path / "resumed" / "model.zip"), device="cpu")
    assert resumed.num_timesteps == 128 and resumed.lr_schedule(0.5) == pytest.approx(0.001)
    assert resumed.policy.optimizer.param_groups[0]["lr"] == 0.0


@pytest.mark.parametrize("frame_stack", [1, 2])
def test_tiny_training_checkpoints_and_resumes(tmp_path, frame_stack) -> None:
    cfg = TrainConfig.load(
        write(tmp_path, {**TINY, "total_timesteps": 64, "frame_stack": frame_stack})
    )
    out = tmp_path / "run"
    first = train(cfg, out, progress_bar=False)
    assert first["total_timesteps"] == 64
    assert first["best_validation_reward"] is None  # no evaluation: eval_freq 10 000
    ckpt = latest_checkpoint(out)
    assert ckpt is not None and ckpt.name == "model_64_steps.zip"
    # an interrupted run continues from its latest checkpoint
    cfg.total_timesteps = 128
    second = train(cfg, out, resume=True, progress_bar=False)
    assert second["resumed_from"] == str(ckpt)
    assert second["total_timesteps"] == 128
    assert (out / "model.zip").exists() and (out / "model_vecnormalize.pkl").exists()
    assert json.loads((out / "training.json").read_text())["total_timesteps"] == 128
    # without resume, a run into the same folder starts again from its first step
    third = train(cfg, out, progress_bar=False)
    assert third["resumed_from"] is None and third["total_timesteps"] == 128
    assert third["previous_checkpoints"] == str(out / "checkpoints.previous-1")


def test_the_earlier_checkpoints_move_to_the_first_free_previous_folder(tmp_path) -> None:
    """Only a ``checkpoints/`` that holds something moves, whole, to
    ``checkpoints.previous-N`` with the first N not taken (1, then 2, then past a taken
    4 to 3 and then 5); the folder it went to is returned as a string, ``None`` when
    nothing moved."""
    from rehab_gym.agents.train import _move_earlier_checkpoints

    out = tmp_path / "run"
    assert _move_earlier_checkpoints(out) is None  # no folder at all
    (out / "checkpoints").mkdir(parents=True)
    assert _move_earlier_checkpoints(out) is None  # an empty one stays
    assert sorted(p.name for p in out.iterdir()) == ["checkpoints"]
    (out / "checkpoints.previous-4").mkdir()  # taken by hand
    for n in (1, 2, 3, 5):
        (out / "checkpoints").mkdir(exist_ok=True)
        (out / "checkpoints" / f"model_{n}_steps.zip").write_bytes(b"run %d" % n)
        moved = _move_earlier_checkpoints(out)
        assert isinstance(moved, str) and moved == str(out / f"checkpoints.previous-{n}")
        assert not (out / "checkpoints").exists()
        kept = out / f"checkpoints.previous-{n}" / f"model_{n}_steps.zip"
        assert kept.read_bytes() == b"run %d" % n
    assert list((out / "checkpoints.previous-4").iterdir()) == []


def test_a_fresh_run_in_a_used_folder_moves_the_earlier_checkpoints_aside(tmp_path, capsys) -> None:
    """A fresh run (no resume) where an earlier, longer run left checkpoints: those move
    to ``checkpoints.previous-1`` (then ``-2``), whole, and a later resume continues the
    new run from its own latest checkpoint, not from the earlier run's higher step."""
    out = tmp_path / "run"
    long = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 128}))
    train(long, out, progress_bar=False, verbose=0)
    earlier = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert "model_128_steps.zip" in earlier
    short = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64}))
    info = train(short, out, progress_bar=False, verbose=1)
    moved = out / "checkpoints.previous-1"
    assert info["previous_checkpoints"] == str(moved)
    assert sorted(p.name for p in moved.iterdir()) == earlier
    assert [c.name for c in checkpoints(out)] == ["model_64_steps.zip"]
    err = capsys.readouterr().err
    assert f"the earlier run's checkpoints moved to {moved}" in err
    short.total_timesteps = 96
    resumed = train(short, out, resume=True, progress_bar=False, verbose=0)
    assert resumed["resumed_from"] == str(out / "checkpoints" / "model_64_steps.zip")
    assert resumed["previous_checkpoints"] is None and resumed["total_timesteps"] == 96
    again = train(short, out, progress_bar=False, verbose=0)
    assert again["previous_checkpoints"] == str(out / "checkpoints.previous-2")
    assert sorted(p.name for p in moved.iterdir()) == earlier  # the first move kept


def test_a_save_cut_short_leaves_the_file_as_it_was(tmp_path) -> None:
    """A model whose saving stops part-way (a kill, a full disk) leaves nothing under
    its name, or the previous file whole, and no temporary file behind."""

    class CutShort:
        def get_vec_normalize_env(self) -> None:
            return None

        def save(self, fh) -> None:
            fh.write(b"PK\x03\x04 the first bytes of an archive")
            raise KeyboardInterrupt

    path = tmp_path / "model.zip"
    with pytest.raises(KeyboardInterrupt):
        _save_atomically(CutShort(), path)
    assert list(tmp_path.iterdir()) == []
    path.write_bytes(b"the previous model")
    with pytest.raises(KeyboardInterrupt):
        _save_atomically(CutShort(), path)
    assert list(tmp_path.iterdir()) == [path] and path.read_bytes() == b"the previous model"


@pytest.mark.parametrize("cut", ["truncated", "without its statistics"])
def test_resuming_passes_over_an_incomplete_checkpoint(tmp_path, cut) -> None:
    """The newest checkpoint of an older run, cut short by a kill: resuming starts from
    the one before it, says so, and saves that step's checkpoint again, whole."""
    import zipfile

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 128}))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False)
    first, newest = checkpoints(out)
    assert (first.name, newest.name) == ("model_64_steps.zip", "model_128_steps.zip")
    if cut == "truncated":
        data = newest.read_bytes()
        for end in (1, len(data) // 3, len(data) // 2, len(data) - 22, len(data) - 1):
            newest.write_bytes(data[:end])
            assert latest_checkpoint(out) == first, end
    else:
        (out / "checkpoints" / "model_vecnormalize_128_steps.pkl").unlink()
        assert latest_checkpoint(out) == newest  # a model without statistics is a zip
    assert latest_checkpoint(out, need_stats=True) == first
    cfg.total_timesteps = 192
    info = train(cfg, out, resume=True, progress_bar=False)
    assert info["resumed_from"] == str(first) and info["passed_over"] == [str(newest)]
    assert info["total_timesteps"] == 192
    assert zipfile.is_zipfile(newest)
    assert (out / "checkpoints" / "model_vecnormalize_128_steps.pkl").exists()
    assert latest_checkpoint(out, need_stats=True).name == "model_192_steps.zip"


def test_a_resumed_run_keeps_its_record_and_replaces_only_a_worse_best(tmp_path) -> None:
    """Resumed from its first checkpoint, a run keeps the evaluations up to it, adds
    its own after it, and keeps the best model while no evaluation beats its reward."""
    import numpy as np

    data = {**TINY, "total_timesteps": 128, "eval_freq": 32}
    cfg = TrainConfig.load(write(tmp_path, data))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False)
    old = dict(np.load(out / "eval" / "evaluations.npz"))
    assert old["timesteps"].tolist() == [32, 64, 96, 128]
    best = json.loads((out / "best" / "best.json").read_text())
    means = old["results"].mean(axis=1)
    assert best["mean_reward"] == pytest.approx(means.max())
    assert best["timesteps"] == old["timesteps"][means.argmax()]
    # as if the kill came before the second checkpoint, after a best no policy reaches
    for name in ("model_128_steps.zip", "model_vecnormalize_128_steps.pkl"):
        (out / "checkpoints" / name).unlink()
    unbeatable = {"timesteps": 96, "mean_reward": 1e9}
    (out / "best" / "best.json").write_text(json.dumps(unbeatable))
    model = (out / "best" / "best_model.zip").read_bytes()
    info = train(cfg, out, resume=True, progress_bar=False)
    assert info["resumed_from"].endswith("model_64_steps.zip")
    new = dict(np.load(out / "eval" / "evaluations.npz"))
    assert new["timesteps"].tolist() == [32, 64, 96, 128]
    np.testing.assert_array_equal(new["results"][:2], old["results"][:2])
    assert info["best_validation_reward"] == 1e9
    assert (out / "best" / "best_model.zip").read_bytes() == model
    assert json.loads((out / "best" / "best.json").read_text()) == unbeatable


def test_a_record_cut_short_while_saving_leaves_the_one_before(tmp_path, monkeypatch) -> None:
    """SB3 writes the evaluation record with ``np.savez``; a write that stops part-way
    (here the second evaluation's: half a file, then an interrupt) leaves the record
    of the first evaluation whole under its name."""
    import numpy as np

    real = np.savez
    calls = []

    def cut_short(file, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(file)
        if len(calls) == 2:
            Path(str(file) + ".npz").write_bytes(b"PK\x03\x04 half a record")
            raise KeyboardInterrupt
        return real(file, *args, **kwargs)

    monkeypatch.setattr(np, "savez", cut_short)
    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 128, "eval_freq": 32}))
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "run", progress_bar=False, verbose=0)
    monkeypatch.setattr(np, "savez", real)
    record = np.load(tmp_path / "run" / "eval" / "evaluations.npz")
    assert record["timesteps"].tolist() == [32] and record["results"].shape == (1, 8)


def test_training_keeps_the_best_models_statistics_and_no_spurious_warning(
    tmp_path, monkeypatch
) -> None:
    """The best model is saved with its VecNormalize statistics under the name loading
    looks for; SB3's warning that the (batched) training env and the evaluation's
    DummyVecEnv differ in type is not shown (the same transitions, tests/test_vector_env),
    and any other warning of the evaluation's start is."""
    import warnings

    from stable_baselines3.common.callbacks import EvalCallback

    real_init = EvalCallback._init_callback

    def init(self):  # type: ignore[no-untyped-def]
        warnings.warn("another warning at the evaluation's start", UserWarning, stacklevel=1)
        return real_init(self)

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64, "eval_freq": 32}))
    train(cfg, tmp_path / "run", progress_bar=False, verbose=0)
    monkeypatch.setattr(EvalCallback, "_init_callback", init)
    # without normalisation the two envs are not both VecNormalize: SB3 would warn
    bare = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 32, "eval_freq": 32,
                                             "normalize": False}))  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(bare, tmp_path / "bare", progress_bar=False, verbose=0)
    assert not [w for w in caught if "Training and eval env are not of the same" in str(w.message)]
    assert [str(w.message) for w in caught].count("another warning at the evaluation's start") == 1
    best = tmp_path / "run" / "best"
    assert (best / "best_model.zip").exists() and (best / "best_model_vecnormalize.pkl").exists()
    assert json.loads((best / "best.json").read_text())["timesteps"] in (32, 64)


@pytest.mark.parametrize("missing", ["best.json", "best_model.zip"])
def test_a_best_model_without_its_record_is_replaced_by_the_next_evaluation(
    tmp_path, missing
) -> None:
    """A ``best/`` without ``best.json`` (a run of an earlier release) or with a record
    but no model: the resumed run's first evaluation is the best so far."""
    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64, "eval_freq": 32}))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, verbose=0)
    (out / "best" / "best.json").write_text(json.dumps({"timesteps": 32, "mean_reward": 1e9}))
    (out / "best" / missing).unlink()
    cfg.total_timesteps = 96
    info = train(cfg, out, resume=True, progress_bar=False, verbose=0)
    assert info["resumed_from"].endswith("model_64_steps.zip")
    assert info["best_validation_reward"] is not None and info["best_validation_reward"] < 0
    record = json.loads((out / "best" / "best.json").read_text())
    assert record == {"timesteps": 96, "mean_reward": info["best_validation_reward"]}
    assert (out / "best" / "best_model.zip").exists()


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
    # no evaluation fell in either run (eval_freq 10 000): no best reward, and valid JSON
    assert info["best_validation_reward"] is None
    assert (out / "model.zip").exists()


@pytest.mark.parametrize("algo", ["recurrentppo", "tqc"])
def test_sb3_contrib_algorithms_train_on_v1_and_play_as_policies(tmp_path, algo) -> None:
    """RecurrentPPO (an LSTM policy) and TQC train from a config on RehabCircle-v1 and
    load as ``ALGO:MODEL`` policies; the recurrent one is played with its LSTM state
    carried from step to step, which changes its actions (its memory is used)."""
    import numpy as np

    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.registry import parse_policies
    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    hyper = (
        {"n_steps": 32, "batch_size": 32, "n_epochs": 1}
        if algo == "recurrentppo"
        else {"learning_starts": 16, "batch_size": 16, "buffer_size": 1000}
    )
    data = {**TINY, "algo": algo, "env_id": "RehabCircle-v1", "total_timesteps": 64,
            "hyperparameters": hyper}  # fmt: skip
    info = train(TrainConfig.load(write(tmp_path, data)), tmp_path / "run", progress_bar=False)
    assert info["algo"] == algo and info["total_timesteps"] == 64
    path = tmp_path / "run" / "model.zip"
    assert parse_policies(f"fixed,{algo}:{path}") == ["fixed", f"{algo}:{path}"]
    policy = TrainedPolicy.load(algo, path)
    env = RehabCircleV1Env(patients="validation-000", session_s=1.0)
    metrics, _ = run_episode(env, policy, seed=0)
    assert metrics.session_s == pytest.approx(1.0) and np.isfinite(metrics.effort_truth)
    if algo == "recurrentppo":
        obs, _ = env.reset(seed=0)
        batch = np.repeat(obs[None], 3, axis=0)
        carried, state = [], None
        for step in range(3):
            a, state = policy.predict(batch[step], state, np.array([step == 0]))
            carried.append(a)
        fresh = [policy.predict(batch[0], None, np.array([True]))[0] for _ in range(3)]
        assert np.array_equal(carried[0], fresh[0]) and not np.array_equal(carried[2], fresh[2])

        def play(carry: bool) -> tuple[float, ...]:
            obs, _ = env.reset(seed=0)
            state, done, start = None, False, True
            while not done:
                action, state = policy.predict(obs, state if carry else None, np.array([start]))
                start = not carry
                obs, _, terminated, truncated, info = env.step(action)
                done = terminated or truncated
            return tuple(info["center_m"])

        # run_episode (what compare plays) carries the state
        assert metrics.final_center_m == play(carry=True) != play(carry=False)


CONFIGS = sorted(Path(__file__).parents[1].joinpath("configs").glob("*.yaml"))
ZOO = sorted(Path(__file__).parents[1].joinpath("configs", "rl_zoo").glob("*.yml"))
#: RL Zoo's own keys, not arguments of the algorithm
ZOO_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "frame_stack", "env_wrapper"}
ZOO_ALGOS = {"ppo": "ppo", "sac": "sac", "ppo_lstm": "recurrentppo", "tqc": "tqc",
             "ppo_residual": "ppo"}  # fmt: skip


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_every_committed_config_builds_its_model(path) -> None:
    """Each ``configs/*.yaml`` passes validation, and its algorithm accepts every
    hyperparameter and policy argument (a misspelt key fails here, not an hour in)."""
    from rehab_gym.agents.train import env_class
    from rehab_gym.agents.trained import algorithm_class, policy_name

    cfg = TrainConfig.load(path)
    assert cfg.eval_patients == "validation" and cfg.train_patients == "train"
    env = env_class(cfg.env_id)(patients="train", session_s=1.0)
    model = algorithm_class(cfg.algo)(
        policy_name(cfg.algo), env, device="cpu", policy_kwargs=cfg.policy_kwargs or None,
        **cfg.algo_hyperparameters(),
    )  # fmt: skip
    assert model.gamma == cfg.hyperparameters["gamma"]  # unknown keys raised above


@pytest.mark.parametrize("path", ZOO, ids=lambda p: p.name)
def test_every_rl_zoo_file_names_a_registered_env_and_arguments_of_its_algorithm(path) -> None:
    import gymnasium as gym
    from rl_zoo3.utils import get_wrapper_class

    import rehab_gym  # noqa: F401
    from rehab_gym.agents.trained import algorithm_class, policy_name

    algo = ZOO_ALGOS[path.stem]
    for env_id, hyper in yaml.load(path.read_text(), Loader=yaml.UnsafeLoader).items():
        env = gym.make(env_id, session_s=1.0)
        wrapper = get_wrapper_class(hyper)  # as RL Zoo builds it
        if wrapper is not None:
            env = wrapper(env)
        args = {k: v for k, v in hyper.items() if k not in ZOO_KEYS}
        if isinstance(args.get("train_freq"), list):  # as RL Zoo's ExperimentManager does
            args["train_freq"] = tuple(args["train_freq"])
        kwargs = eval(args.pop("policy_kwargs", "dict()"))  # RL Zoo evaluates this string too
        assert hyper["policy"] == policy_name(algo)
        algorithm_class(algo)(hyper["policy"], env, device="cpu", policy_kwargs=kwargs, **args)


def test_a_frame_stack_trains_and_plays_as_sb3s_own_wrappers_stack_it(tmp_path) -> None:
    """``frame_stack: 3`` trains on VecFrameStack of the normalised observations; the
    loaded policy stacks raw observations itself and acts exactly as the model does on
    SB3's own VecFrameStack(VecNormalize(...)) over a session crossing an episode end."""
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    data = {**TINY, "env_id": "RehabCircle-v1", "total_timesteps": 64, "frame_stack": 3}
    train(TrainConfig.load(write(tmp_path, data)), tmp_path / "run", progress_bar=False)
    policy = TrainedPolicy.load("ppo", tmp_path / "run" / "model.zip")
    assert policy.model.observation_space.shape == (3 * 23,) and policy.frame_stack(23) == 3
    mine = RehabCircleV1Env(patients="validation-001", session_s=1.0)
    theirs = VecNormalize.load(
        str(tmp_path / "run" / "model_vecnormalize.pkl"),
        DummyVecEnv([lambda: RehabCircleV1Env(patients="validation-001", session_s=1.0)]),
    )
    theirs.training, theirs.norm_reward = False, False
    theirs = VecFrameStack(theirs, 3)
    acts_as_the_model_on(policy, mine, theirs)
    # without episode_start, the session time 0 marks the episode's start
    plain = TrainedPolicy.load("ppo", tmp_path / "run" / "model.zip")
    obs, _ = mine.reset(seed=4)
    first, _ = plain.predict(obs)
    assert np.array_equal(first, policy.predict(obs, None, np.array([True]))[0])


def test_the_visit_summary_key_chooses_the_grid(tmp_path) -> None:
    assert TrainConfig.load(write(tmp_path, TINY)).visit_cells is None
    assert TrainConfig.load(write(tmp_path, {**TINY, "visit_summary": False})).visit_cells is None
    assert TrainConfig.load(write(tmp_path, {**TINY, "visit_summary": True})).visit_cells == (
        3,
        3,
        3,
    )
    assert TrainConfig.load(write(tmp_path, {**TINY, "visit_summary": [2, 4, 1]})).visit_cells == (
        2,
        4,
        1,
    )


def test_a_visit_summary_trains_and_plays_as_the_gymnasium_wrapper_gives_it(tmp_path) -> None:
    """``visit_summary: [2, 2, 2]`` trains (batched) on ``VecVisitSummary`` inside
    ``VecNormalize``; the model keeps its grid, and the loaded policy on the bare env
    acts exactly as the model on ``VecNormalize(DummyVecEnv(VisitSummaryObservation))``,
    across an episode's end, and after a resume too."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
    from rehab_gym.wrappers.visit_summary import VisitSummaryObservation

    data = {**TINY, "env_id": "RehabCircle-v1", "total_timesteps": 64, "n_envs": 2,
            "visit_summary": {"cells": [2, 2, 2], "min_visits": 2}}  # fmt: skip
    cfg = TrainConfig.load(write(tmp_path, data))
    train(cfg, tmp_path / "run", progress_bar=False)
    cfg.total_timesteps = 128
    assert train(cfg, tmp_path / "run", resume=True, progress_bar=False)["resumed_from"]
    policy = TrainedPolicy.load("ppo", tmp_path / "run" / "model.zip")
    assert policy.visit_cells == (2, 2, 2) and policy.model.num_timesteps == 128
    assert policy.visit_min_visits == 2
    from rehab_gym.agents.train import _vec_env, eval_env
    from rehab_gym.agents.vec_env import VecVisitSummary

    for venv in (_vec_env(cfg, "train", 2, 0, True, "batched"), eval_env(cfg)):
        inner = venv  # the training and the evaluation sessions summarise alike
        while not isinstance(inner, VecVisitSummary):
            inner = inner.venv
        assert inner.memory.min_visits == 2 and inner.memory.cells == (2, 2, 2)
        venv.close()
    assert policy.model.observation_space.shape == (23 + 2 * 8 + 4,)
    assert policy.obs_rms.mean.shape == (23 + 2 * 8 + 4,) and policy.frame_stack(23) == 1

    def make():  # type: ignore[no-untyped-def]
        env = RehabCircleV1Env(patients="validation-001", session_s=1.0)
        return VisitSummaryObservation(env, cells=(2, 2, 2), min_visits=2)

    theirs = VecNormalize.load(
        str(tmp_path / "run" / "model_vecnormalize.pkl"), DummyVecEnv([make])
    )
    theirs.training, theirs.norm_reward = False, False
    acts_as_the_model_on(policy, RehabCircleV1Env(patients="validation-001", session_s=1.0), theirs)


def test_a_model_trained_at_longer_decisions_is_played_at_the_contests(tmp_path) -> None:
    """``env.decision_s: 0.5`` trains at 0.5 s decisions; the model keeps that, and the
    policy ``make_policy`` builds for a 0.1 s env (what ``compare`` plays) decides every
    5th decision and holds its action between."""
    import numpy as np

    from rehab_gym.agents.registry import make_policy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    data = {**TINY, "env_id": "RehabCircle-v1", "total_timesteps": 32,
            "env": {"session_s": 2.0, "decision_s": 0.5}}  # fmt: skip
    train(TrainConfig.load(write(tmp_path, data)), tmp_path / "run", progress_bar=False)
    env = RehabCircleV1Env(patients="validation-001", session_s=2.0)
    policy = make_policy(f"ppo:{tmp_path / 'run' / 'model.zip'}", env)
    assert policy.trained_decision_s == 0.5 and policy.hold == 5
    obs, _ = env.reset(seed=1)
    actions = []
    for _ in range(20):
        action, _ = policy.predict(obs)
        actions.append(action)
        obs, *_ = env.step(action)
    for k in range(0, 20, 5):
        assert all(np.array_equal(actions[k], a) for a in actions[k : k + 5])
    assert not np.array_equal(actions[0], actions[5])  # gSDE-free PPO: a new observation


def test_an_off_policy_frame_stack_trains_and_plays_as_its_wrappers_in_their_order(
    tmp_path,
) -> None:
    """Off-policy training stacks first and normalises the stacks (their replay buffer
    stores VecNormalize's original observations, so those must be stacked: the other
    order failed at the first step with a shape error); the loaded policy normalises
    its own stack with those statistics and acts as the model on
    VecNormalize(VecFrameStack(...)), across an episode's end. A stack of 2, the
    least that stacks, orders them so too."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    data = {**TINY, "algo": "tqc", "env_id": "RehabCircle-v1", "total_timesteps": 64,
            "frame_stack": 2, "env": {"session_s": 1.0},
            "hyperparameters": {"learning_starts": 16, "batch_size": 16,
                                "buffer_size": 200}}  # fmt: skip
    train(TrainConfig.load(write(tmp_path, data)), tmp_path / "run", progress_bar=False)
    policy = TrainedPolicy.load("tqc", tmp_path / "run" / "model.zip")
    assert policy.obs_rms.mean.shape == (2 * 23,) and policy.frame_stack(23) == 2
    mine = RehabCircleV1Env(patients="validation-001", session_s=1.0)
    stack = VecFrameStack(
        DummyVecEnv([lambda: RehabCircleV1Env(patients="validation-001", session_s=1.0)]), 2
    )
    theirs = VecNormalize.load(str(tmp_path / "run" / "model_vecnormalize.pkl"), stack)
    theirs.training, theirs.norm_reward = False, False
    acts_as_the_model_on(policy, mine, theirs)


def test_the_training_record_says_what_ran(tmp_path, monkeypatch, capsys) -> None:
    """``training.json``: the config's names and seed, the decisions the model took, the
    validation sessions per evaluation, the best evaluation's mean (read back from the
    evaluation record), the wall time (within the call's own), the command and SB3's
    version. With 2 environments the checkpoints and evaluations fall every
    ``checkpoint_freq`` and ``eval_freq`` decisions over both, not per environment, in
    whole steps of both (65 decisions: every 32 steps, 64 decisions). The
    config's policy arguments reach the model; ``verbose=1`` prints SB3's evaluation
    lines and nothing of the model's own log; the worker processes are stopped."""
    import multiprocessing
    import pickle
    import sys
    import time

    import numpy as np
    import stable_baselines3 as sb3
    from stable_baselines3 import PPO

    monkeypatch.setattr(sys, "argv", ["rehab-gym", "train", "--config", "cfg.yaml"])
    data = {**TINY, "name": "record-check", "env_id": "RehabCircle-v1", "n_envs": 2,
            "seed": 7, "eval_freq": 65, "checkpoint_freq": 65, "vec_env": "subproc",
            "policy_kwargs": {"net_arch": [8]}}  # fmt: skip
    cfg = TrainConfig.load(write(tmp_path, data))
    out = tmp_path / "runs" / "record"  # a folder whose parent does not exist yet
    start = time.time()
    info = train(cfg, out, progress_bar=False, verbose=1)
    elapsed = time.time() - start
    assert multiprocessing.active_children() == []
    record = np.load(out / "eval" / "evaluations.npz")
    assert record["timesteps"].tolist() == [64, 128] and record["results"].shape == (2, 8)
    # the validation sessions are the config's: 2 s, 20 decisions each
    assert record["ep_lengths"].tolist() == [[20] * 8] * 2
    assert [c.name for c in checkpoints(out)] == ["model_64_steps.zip", "model_128_steps.zip"]
    wall = info.pop("wall_time_s")
    assert 0 < wall < elapsed
    assert info == {
        "name": "record-check", "algo": "ppo", "env_id": "RehabCircle-v1", "seed": 7,
        "vec_env": "subproc", "total_timesteps": 128, "validation_sessions": 8,
        "best_validation_reward": pytest.approx(record["results"].mean(axis=1).max()),
        "resumed_from": None, "replay_buffer_restored": None, "passed_over": [],
        "removed_partial_writes": [], "previous_checkpoints": None,
        "command": "rehab-gym train --config cfg.yaml",
        "versions": {"stable_baselines3": sb3.__version__},
    }  # fmt: skip
    assert json.loads((out / "training.json").read_text()) == {**info, "wall_time_s": wall}
    # SB3's TensorBoard run, under the config's name
    assert [p.name for p in (out / "tensorboard").iterdir()] == ["record-check_1"]
    model = PPO.load(out / "model.zip", device="cpu")
    assert model.policy.mlp_extractor.policy_net[0].out_features == 8
    # the statistics were learnt from every training observation: 2 environments, the
    # reset at the start and 64 steps (VecNormalize's count starts at 1e-4)
    with open(out / "model_vecnormalize.pkl", "rb") as fh:
        stats = pickle.load(fh)
    assert stats.obs_rms.count == pytest.approx(2 * (1 + 64) + 1e-4)
    printed = capsys.readouterr().out
    assert [line.split(",")[0] for line in printed.splitlines() if line.startswith("Eval")] == [
        "Eval num_timesteps=64",
        "Eval num_timesteps=128",
    ]
    assert "rollout/" not in printed and "time/" not in printed


@pytest.mark.parametrize("kind", ["batched", "subproc", "dummy"])
def test_every_kind_of_training_env_plays_the_seeded_sessions_of_the_training_patients(
    tmp_path, kind
) -> None:
    """``_vec_env(cfg, patients, n, seed, ...)``: environment ``i`` of each ``vec_env``
    kind plays the session that one environment of those patients, reset with seed
    ``seed + i``, plays (the same observations and rewards, step by step), and each kind
    is the vector env its name says."""
    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from rehab_gym.agents.train import _vec_env, env_class
    from rehab_gym.agents.vec_env import BatchedVecEnv

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "env_id": "RehabCircle-v1",
                                            "normalize": False, "vec_env": kind}))  # fmt: skip
    venv = _vec_env(cfg, "validation-003", 2, 11, True, cfg.vec_env)
    try:
        expected = {"batched": BatchedVecEnv, "subproc": SubprocVecEnv, "dummy": DummyVecEnv}
        assert type(venv) is expected[kind]
        singles = [env_class(cfg.env_id)(patients="validation-003", **cfg.env) for _ in range(2)]
        for i, e in enumerate(singles):
            e.reset(seed=11 + i)
        # the vector env was reset once when built (as SB3's model resets it again)
        np.testing.assert_array_equal(venv.reset(), np.stack([e.reset()[0] for e in singles]))
        rng = np.random.default_rng(0)
        actions = rng.uniform(-1, 1, (4, *venv.action_space.shape)).astype(np.float32)
        seen = []
        for action in actions:  # both environments take the same actions
            obs, rewards, _, _ = venv.step(np.stack([action, action]))
            steps = [e.step(action) for e in singles]
            np.testing.assert_array_equal(obs, np.stack([s[0] for s in steps]))
            # float32 as DummyVecEnv stores them, float64 as SubprocVecEnv hands them on
            exact = np.array([s[1] for s in steps], rewards.dtype)
            np.testing.assert_array_equal(rewards, exact)
            seen.append(obs)
        assert not np.array_equal(seen[-1][0], seen[-1][1])  # two seeds, two sessions
    finally:
        venv.close()


def test_a_resumed_run_without_normalisation_or_with_a_first_evaluation_resumes_alike(
    tmp_path, capsys
) -> None:
    """Without ``normalize`` a run resumes with no statistics to load; ``eval_at_start``
    evaluates the untrained policy once, at step 0, and not again at the step a run
    resumes from. ``verbose=0`` prints nothing."""
    import numpy as np

    data = {**TINY, "total_timesteps": 64, "eval_freq": 32, "normalize": False,
            "eval_at_start": True}  # fmt: skip
    cfg = TrainConfig.load(write(tmp_path, data))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, verbose=0)
    assert not list(out.rglob("*vecnormalize*"))
    cfg.total_timesteps = 96
    info = train(cfg, out, resume=True, progress_bar=False, verbose=0)
    assert info["resumed_from"].endswith("model_64_steps.zip") and info["total_timesteps"] == 96
    record = np.load(out / "eval" / "evaluations.npz")
    assert record["timesteps"].tolist() == [0, 32, 64, 96]
    assert capsys.readouterr().out == ""


def test_the_training_env_learns_its_statistics_and_the_evaluation_env_only_reads_them(
    tmp_path,
) -> None:
    """With ``normalize``, the training env's observation statistics grow with every
    step and its rewards are scaled; the evaluation env, given the training env's
    statistics as SB3's ``EvalCallback`` gives them, keeps them as they are and hands on
    the sessions' own rewards. Both clip a normalised entry at 10."""
    import numpy as np
    from stable_baselines3.common.vec_env import sync_envs_normalization

    from rehab_gym.agents.train import _vec_env, eval_env

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "env_id": "RehabCircle-v1"}))
    training, evaluation = _vec_env(cfg, "validation-003", 2, 0, True, "dummy"), eval_env(cfg)
    for venv, learns in ((training, True), (evaluation, False)):
        if not learns:
            sync_envs_normalization(training, evaluation)
            assert evaluation.ret_rms.var.item() != 1.0  # statistics that scale rewards
        venv.reset()
        count = venv.obs_rms.count
        zero = np.zeros((venv.num_envs, *venv.action_space.shape), np.float32)
        for _ in range(3):
            _, rewards, _, _ = venv.step(zero)
            raw = venv.get_original_reward()
            assert np.all(raw < 0)  # every session's reward is a cost
            assert np.array_equal(rewards, raw) is not learns
        assert (venv.obs_rms.count > count) is learns
        # a normalised entry is clipped at 10 of its standard deviations, as SB3 and
        # RL Zoo clip them (README, the visit summary's first visits)
        far = venv.normalize_obs(venv.obs_rms.mean + 1e6 * np.sqrt(venv.obs_rms.var + 1.0))
        assert far.max() == 10.0 and venv.normalize_obs(-far * 1e6).min() == -10.0
        venv.close()


def test_train_seeds_runs_each_seed_in_its_own_folder_in_the_order_given(
    tmp_path, capsys, monkeypatch
) -> None:
    """``train_seeds`` (the local backend, which never starts Ray): one run per seed, in
    ``seed_<s>``, each with its own seed; the records in the order of the seeds, a line
    on stderr as each ends and nothing on stdout (not even the evaluations' lines);
    ``resume`` reaches every run, and without it a run starts afresh; bad seeds or a
    backend it does not know are refused before anything runs."""
    import rehab_gym.distributed
    from rehab_gym.agents.train import train_seeds

    def no_ray(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("the local backend handed its runs to Ray")

    monkeypatch.setattr(rehab_gym.distributed, "ray_map", no_ray)

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64, "eval_freq": 64}))
    out = tmp_path / "seeds"
    infos = train_seeds(cfg, out, [5, 2])
    assert [i["seed"] for i in infos] == [5, 2]
    assert sorted(p.name for p in out.iterdir()) == ["seed_2", "seed_5"]
    for seed in (5, 2):
        assert json.loads((out / f"seed_{seed}" / "training.json").read_text())["seed"] == seed
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert [line.split(",")[0] for line in lines] == [
        "rehab_gym: seed 5 trained (1/2",
        "rehab_gym: seed 2 trained (2/2",
    ]
    assert all(line.endswith(" s)") for line in lines)
    cfg.total_timesteps = 96
    again = train_seeds(cfg, out, [2, 5], resume=True)
    assert [i["seed"] for i in again] == [2, 5]
    assert all(i["resumed_from"].endswith("model_64_steps.zip") for i in again)
    assert all(i["total_timesteps"] == 96 for i in again)
    assert train_seeds(cfg, out, [2])[0]["resumed_from"] is None
    assert capsys.readouterr().out == ""
    for seeds, message in (([], "distinct and at least one"), ([1, 1], "distinct")):
        with pytest.raises(ValueError, match=message):
            train_seeds(cfg, tmp_path / "no", seeds)
    with pytest.raises(ValueError, match="backend must be 'local' or 'ray', got 'dask'"):
        train_seeds(cfg, tmp_path / "no", [1], backend="dask")
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize("kind", ["batched", "subproc", "dummy"])
def test_training_steps_the_vector_env_its_config_names(tmp_path, monkeypatch, kind) -> None:
    """The model learns on the config's ``vec_env`` kind (what every save sees as the
    model's env), and by default ``train`` counts the decisions on its own progress bar
    (stderr) rather than SB3's (rich, on stdout), with every warning of the run shown."""
    import warnings

    from stable_baselines3 import PPO

    import rehab_gym.agents.train as training

    saved, learnt = [], []
    real_save, real_learn = training._save_atomically, PPO.learn

    def save(model, path, **kwargs):  # type: ignore[no-untyped-def]
        saved.append(type(model.get_env().unwrapped).__name__)
        return real_save(model, path, **kwargs)

    def learn(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        callbacks = [type(c).__name__ for c in kwargs["callback"].callbacks]
        learnt.append((kwargs.get("progress_bar", False), callbacks.count("Progress")))
        warnings.warn("a warning of the run itself", UserWarning, stacklevel=1)
        return real_learn(self, *args, **kwargs)

    monkeypatch.setattr(training, "_save_atomically", save)
    monkeypatch.setattr(PPO, "learn", learn)
    data = {**TINY, "total_timesteps": 64, "n_envs": 2, "vec_env": kind}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(TrainConfig.load(write(tmp_path, data)), tmp_path / "run", verbose=0)
    assert [str(w.message) for w in caught].count("a warning of the run itself") == 1
    names = {"batched": "BatchedVecEnv", "subproc": "SubprocVecEnv", "dummy": "DummyVecEnv"}
    assert saved == [names[kind]] * 2  # the checkpoint at 64 steps, then model.zip
    assert learnt == [(False, 1)]  # SB3's bar off, the decisions counted on ours


@pytest.mark.parametrize(("n_envs", "cores", "task_cpus"), [(2, 3, 2), (4, 3, 3)])
def test_train_seeds_hands_ray_each_seeds_run_and_the_cpus_it_may_use(
    tmp_path, monkeypatch, capsys, n_envs, cores, task_cpus
) -> None:
    """With ``backend="ray"``, ``train_seeds`` hands ``ray_map`` one run per seed (the
    config, the folder, the seed and ``resume``), the cluster's address, this machine's
    cores for a local Ray and, per task, the config's ``n_envs`` CPUs but never more
    than those cores; each collected result is reported on stderr as a local run's is.
    (``tests/test_ray_backend.py`` runs it on a real local Ray.)"""
    import rehab_gym.distributed
    import rehab_gym.envs.vector
    from rehab_gym.agents.train import _train_seed, train_seeds

    handed = {}

    def fake_ray_map(fn, items, **kwargs):  # type: ignore[no-untyped-def]
        handed.update(fn=fn, items=items, **kwargs)
        results = [{"seed": item[2], "wall_time_s": 1.0} for item in items]
        for result in results:
            kwargs["on_result"](result)
        return results

    monkeypatch.setattr(rehab_gym.distributed, "ray_map", fake_ray_map)
    monkeypatch.setattr(rehab_gym.envs.vector, "available_cores", lambda: cores)
    cfg = TrainConfig.load(write(tmp_path, {**TINY, "n_envs": n_envs}))
    runs = train_seeds(cfg, tmp_path / "out", [8, 3], backend="ray", address="ray://head:10001",
                       resume=True)  # fmt: skip
    assert runs == [{"seed": 8, "wall_time_s": 1.0}, {"seed": 3, "wall_time_s": 1.0}]
    assert handed.pop("fn") is _train_seed and callable(handed.pop("on_result"))
    assert handed == {
        "items": [(cfg, tmp_path / "out", 8, True), (cfg, tmp_path / "out", 3, True)],
        "address": "ray://head:10001", "num_cpus": cores, "task_cpus": task_cpus,
    }  # fmt: skip
    assert capsys.readouterr().err.splitlines() == [
        "rehab_gym: seed 8 trained (1/2, 1 s)",
        "rehab_gym: seed 3 trained (2/2, 1 s)",
    ]


def test_a_fresh_run_into_a_used_folder_forgets_the_old_runs_best(tmp_path, monkeypatch) -> None:
    """Without ``resume``, a run into a folder that holds an earlier run's best model
    and evaluation record starts its own: its first evaluation is its best so far,
    whatever the old record says, and the record holds only its own evaluations. (A run
    with no command line, as in an embedded interpreter, records no command.)"""
    import sys

    import numpy as np

    data = {**TINY, "total_timesteps": 64, "eval_freq": 32, "eval_at_start": True}
    cfg = TrainConfig.load(write(tmp_path, data))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, verbose=0)
    (out / "best" / "best.json").write_text(json.dumps({"timesteps": 0, "mean_reward": 1e9}))
    cfg.eval_at_start = False
    monkeypatch.setattr(sys, "argv", [])
    info = train(cfg, out, progress_bar=False, verbose=0)
    assert info["resumed_from"] is None and info["command"] is None
    assert info["best_validation_reward"] is not None and info["best_validation_reward"] < 0
    best = json.loads((out / "best" / "best.json").read_text())
    assert best["mean_reward"] == info["best_validation_reward"]
    assert np.load(out / "eval" / "evaluations.npz")["timesteps"].tolist() == [32, 64]


def test_a_resume_with_another_config_is_refused_and_the_run_is_kept(tmp_path, capsys) -> None:
    """A checkpoint belongs to the settings its run started with (``run_config.json``):
    resuming it with any other key changed is refused with the keys and both values
    named, the run's files untouched; only the length and ``vec_env`` may change. A
    folder written before the record is checked by its checkpoints' statistics. The CLI
    refuses before it copies the config over the run's own."""
    from dataclasses import replace

    from rehab_gym.agents.train import RUN_CONFIG, check_resume

    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64}))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, verbose=0)
    record = json.loads((out / RUN_CONFIG).read_text())
    assert record["normalize"] is True and record["total_timesteps"] == 64
    assert record["hyperparameters"] == TINY["hyperparameters"] and record["seed"] == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for change, said in [
        ({"normalize": False}, "normalize: true there, false here"),
        ({"frame_stack": 2}, "frame_stack: 1 there, 2 here"),
        ({"seed": 3}, "seed: 0 there, 3 here"),
        ({"hyperparameters": {**TINY["hyperparameters"], "n_epochs": 2}},
         'hyperparameters: {"batch_size": 32, "n_epochs": 1, "n_steps": 32} there, '
         '{"batch_size": 32, "n_epochs": 2, "n_steps": 32} here'),
    ]:  # fmt: skip
        with pytest.raises(ValueError) as err:
            train(replace(cfg, total_timesteps=96, **change), out, resume=True,
                  progress_bar=False, verbose=0)  # fmt: skip
        assert str(err.value) == (
            f"cannot resume the run in {out} with another config ({said}); resume with its "
            f"own settings ({out / RUN_CONFIG}; only total_timesteps and vec_env may "
            "change), or train into another folder"
        )
    both = replace(cfg, normalize=False, frame_stack=2)
    with pytest.raises(ValueError, match="frame_stack: 1 there, 2 here; normalize: true there"):
        check_resume(both, out)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    # nothing to resume in another folder: any config starts afresh there
    check_resume(both, tmp_path / "elsewhere")

    # the CLI: one line, status 2, and the run's config.yaml as it was
    (out / "config.yaml").write_text("the run's own\n")
    other = write(tmp_path, {**TINY, "total_timesteps": 96, "normalize": False})
    capsys.readouterr()
    code = main(["train", "--config", other, "--out", str(out), "--resume", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "normalize: true there, false here" in err
    assert (out / "config.yaml").read_text() == "the run's own\n"
    seeds = tmp_path / "seeds"
    (seeds / "seed_4").mkdir(parents=True)
    for p in out.iterdir():  # the same run as seed 4 of a --seeds folder
        dest = seeds / "seed_4" / p.name
        dest.write_bytes(p.read_bytes()) if p.is_file() else __import__("shutil").copytree(p, dest)
    json_record = json.loads((seeds / "seed_4" / RUN_CONFIG).read_text())
    (seeds / "seed_4" / RUN_CONFIG).write_text(json.dumps({**json_record, "seed": 4}))
    code = main(["train", "--config", other, "--out", str(seeds), "--seeds", "4", "--resume"])
    assert code == 2 and f"the run in {seeds / 'seed_4'}" in capsys.readouterr().err
    assert not (seeds / "config.yaml").exists()
    same = write(tmp_path, {**TINY, "total_timesteps": 96})  # its own, seed 4 put in
    code = main(["train", "--config", same, "--out", str(seeds), "--seeds", "4", "--resume",
                 "--json"])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert json.loads(capsys.readouterr().out)["runs"][0]["resumed_from"].endswith(
        "model_64_steps.zip"
    )

    # a longer run, its environments another way: resumed
    info = train(replace(cfg, total_timesteps=96, vec_env="dummy"), out, resume=True,
                 progress_bar=False, verbose=0)  # fmt: skip
    assert info["resumed_from"].endswith("model_64_steps.zip") and info["total_timesteps"] == 96
    assert json.loads((out / RUN_CONFIG).read_text()) == record  # the run's, still

    # a folder from before the record: its statistics say it was normalised
    (out / RUN_CONFIG).unlink()
    with pytest.raises(ValueError) as err:
        check_resume(replace(cfg, normalize=False), out)
    assert str(err.value) == (
        f"cannot resume the run in {out}: its checkpoints have normalisation statistics "
        "and this config has normalize: false; resume with the run's own config, or train "
        "into another folder"
    )
    check_resume(replace(cfg, frame_stack=2), out)  # nothing else to check it by
    # a record without a key (a run started before the key existed) ran at its default
    (out / RUN_CONFIG).write_text(
        json.dumps({k: v for k, v in record.items() if k != "frame_stack"})
    )
    check_resume(cfg, out)
    with pytest.raises(ValueError, match="frame_stack: 1 there, 2 here"):
        check_resume(replace(cfg, frame_stack=2), out)
    (out / RUN_CONFIG).unlink()
    for stats in out.glob("checkpoints/*vecnormalize*"):
        stats.unlink()
    check_resume(replace(cfg, normalize=False), out)


def test_frequencies_of_one_decision_and_a_resume_one_decision_short(tmp_path) -> None:
    """The edges of the step counts: ``checkpoint_freq`` and ``eval_freq`` of 1 save and
    evaluate after every decision (with ``eval_at_start`` also at 0), each evaluation
    replaying the same sessions (learning rate 0, no normalisation: equal results); a resume one
    decision short of ``total_timesteps`` still trains (PPO then collects a whole
    rollout)."""
    import numpy as np

    data = {**TINY, "total_timesteps": 32, "eval_freq": 1, "checkpoint_freq": 1,
            "eval_at_start": True, "normalize": False, "env": {"session_s": 0.5}}  # fmt: skip
    data["hyperparameters"] = {**TINY["hyperparameters"], "learning_rate": 0.0}
    cfg = TrainConfig.load(write(tmp_path, data))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, verbose=0)
    assert [int(c.stem.split("_")[-2]) for c in checkpoints(out)] == list(range(1, 33))
    with np.load(out / "eval" / "evaluations.npz") as record:
        assert record["timesteps"].tolist() == list(range(33))
        results = record["results"]
    assert results.shape == (33, 8) and np.ptp(results, axis=0).max() == 0.0
    assert np.ptp(results[0]) > 0  # eight patients, eight sessions
    cfg.total_timesteps = 33
    info = train(cfg, out, resume=True, progress_bar=False, verbose=0)
    assert info["resumed_from"].endswith("model_32_steps.zip") and info["total_timesteps"] == 64


def test_a_resumed_off_policy_run_gets_its_replay_buffer_back(tmp_path) -> None:
    """An off-policy checkpoint saves the replay buffer with the model (only the newest
    keeps one), and a resume loads it. SB3 stores a step's transition after the step's
    callbacks, so the 64-step checkpoint's buffer holds 63 and the 128-step one, of the
    resumed run, 126: the first run's 63, then 63 of its own. A checkpoint without its
    buffer resumes from an empty one, with a warning and the record saying so."""
    import pickle
    import warnings

    import numpy as np

    data = {**TINY, "algo": "sac", "env_id": "RehabCircle-v1", "total_timesteps": 64,
            "normalize": False, "env": {"session_s": 1.0},
            "hyperparameters": {"learning_starts": 16, "batch_size": 16,
                                "buffer_size": 500}}  # fmt: skip
    cfg = TrainConfig.load(write(tmp_path, data))
    out = tmp_path / "run"
    first = train(cfg, out, progress_bar=False, verbose=0)
    assert first["replay_buffer_restored"] is None
    folder = out / "checkpoints"
    with (folder / "model_replay_buffer_64_steps.pkl").open("rb") as fh:
        kept = pickle.load(fh)
    assert kept.size() == 63
    cfg.total_timesteps = 128
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning: the buffer is there
        info = train(cfg, out, resume=True, progress_bar=False, verbose=0)
    assert info["resumed_from"].endswith("model_64_steps.zip")
    assert info["replay_buffer_restored"] is True
    assert sorted(p.name for p in folder.glob("*.pkl")) == ["model_replay_buffer_128_steps.pkl"]
    with (folder / "model_replay_buffer_128_steps.pkl").open("rb") as fh:
        buffer = pickle.load(fh)
    assert buffer.size() == 126
    np.testing.assert_array_equal(buffer.observations[:63], kept.observations[:63])
    np.testing.assert_array_equal(buffer.actions[:63], kept.actions[:63])

    (folder / "model_replay_buffer_128_steps.pkl").unlink()
    cfg.total_timesteps = 192
    with pytest.warns(UserWarning, match="has no replay buffer beside it .* empty buffer"):
        again = train(cfg, out, resume=True, progress_bar=False, verbose=0)
    assert again["resumed_from"].endswith("model_128_steps.zip")
    assert again["replay_buffer_restored"] is False
    with (folder / "model_replay_buffer_192_steps.pkl").open("rb") as fh:
        assert pickle.load(fh).size() == 63


def test_a_resume_removes_the_half_written_files_of_a_killed_save(tmp_path) -> None:
    """A run killed while saving leaves the temporary file of that save (``.<name>.<12
    hex>.tmp``, beside the complete file it was to replace). A resume removes those,
    wherever in the run's folder, and lists them in its record; every other file stays."""
    cfg = TrainConfig.load(write(tmp_path, {**TINY, "total_timesteps": 64}))
    out = tmp_path / "run"
    train(cfg, out, progress_bar=False, verbose=0)
    partial = [
        out / "checkpoints" / ".model_128_steps.zip.0123456789ab.tmp",
        out / "checkpoints" / ".model_vecnormalize_128_steps.pkl.00ff00ff00ff.tmp",
        out / ".training.json.abcdefabcdef.tmp",
    ]
    kept = [out / ".notes.tmp", out / "checkpoints" / "mine.0123456789ab.tmp",
            out / ".model.zip.0123.tmp", out / ".model.zip.0123456789AB.tmp"]  # fmt: skip
    for p in partial + kept:
        p.write_bytes(b"half")
    cfg.total_timesteps = 96
    info = train(cfg, out, resume=True, progress_bar=False, verbose=0)
    assert info["removed_partial_writes"] == sorted(str(p) for p in partial)
    assert not any(p.exists() for p in partial) and all(p.exists() for p in kept)
    assert info["resumed_from"].endswith("model_64_steps.zip")


def test_the_rl_zoo_residual_file_is_the_residual_config() -> None:
    """``configs/rl_zoo/ppo_residual.yml`` trains what ``configs/ppo_residual_v1.yaml``
    trains: the same hyperparameters, policy, environments and history, and its wrapper
    (built as RL Zoo builds it) maps an action of 0 to the population centre's circle
    and 1 to the scale's offset, as the config's residual does."""
    import gymnasium as gym
    import numpy as np
    from rl_zoo3.utils import get_wrapper_class

    import rehab_gym  # noqa: F401
    from rehab_gym.agents.policies import PopulationCircle

    root = Path(__file__).parents[1] / "configs"
    zoo = yaml.load((root / "rl_zoo" / "ppo_residual.yml").read_text(), Loader=yaml.UnsafeLoader)
    cfg = TrainConfig.load(root / "ppo_residual_v1.yaml")
    hyper = zoo[cfg.env_id]
    assert {k: v for k, v in hyper.items() if k not in ZOO_KEYS} == {
        **cfg.hyperparameters,
        "policy_kwargs": hyper["policy_kwargs"],
    }
    assert eval(hyper["policy_kwargs"]) == cfg.policy_kwargs
    assert (hyper["n_envs"], hyper["n_timesteps"], hyper["frame_stack"], hyper["normalize"]) == (
        cfg.n_envs, cfg.total_timesteps, cfg.frame_stack, cfg.normalize
    )  # fmt: skip
    assert cfg.residual_center == "population"
    assert hyper["env_wrapper"] == [
        {"rehab_gym.agents.policies.population_residual": {"scale": cfg.residual_scale}}
    ]
    env = get_wrapper_class(hyper)(gym.make(cfg.env_id, session_s=1.0))
    population = PopulationCircle(env)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(env.action(np.zeros(3)), population.predict(obs)[0], atol=1e-6)
    step = env.action(np.array([0.25, 0.0, 0.0])) - env.action(np.zeros(3))
    assert step[0] == pytest.approx(0.25 * cfg.residual_scale) and not step[1:].any()


def test_one_environment_runs_in_this_process_whatever_the_kind() -> None:
    """``vec_env: subproc`` with a single environment gives SB3's ``DummyVecEnv``: one
    session gains nothing from a worker process, which would only add its pipes."""
    import multiprocessing

    from rehab_gym.agents.train import _vec_env

    cfg = TrainConfig(name="one", algo="ppo", total_timesteps=32, n_envs=1, vec_env="subproc",
                      env={"session_s": 1.0})  # fmt: skip
    venv = _vec_env(cfg, "train", 1, 0, True, "subproc")
    try:
        assert type(venv.unwrapped).__name__ == "DummyVecEnv"
        assert multiprocessing.active_children() == []
    finally:
        venv.close()
    two = _vec_env(cfg, "train", 2, 0, True, "subproc")
    try:
        assert type(two.unwrapped).__name__ == "SubprocVecEnv"
    finally:
        two.close()


def test_training_runs_torch_on_one_thread_and_restores_it(tmp_path, monkeypatch) -> None:
    """The updates and forward passes of ``learn`` run on one torch thread (torch's idle
    pool would spin on the cores the batched sessions need), and torch's thread count
    is the caller's again afterwards."""
    import torch
    from stable_baselines3 import PPO

    seen = []
    learn = PPO.learn

    def counting(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(torch.get_num_threads())
        return learn(self, *args, **kwargs)

    monkeypatch.setattr(PPO, "learn", counting)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        train(TrainConfig.load(write(tmp_path, TINY)), tmp_path / "run", progress_bar=False)
        assert seen == [1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("terminal", [False, True])
def test_train_json_prints_only_json_with_the_progress_bar_on_stderr(
    tmp_path, capsys, monkeypatch, terminal
) -> None:
    """``train --json`` piped into a file or ``jq`` (no ``--no-progress``): stdout holds
    the JSON object alone. The bar goes to stderr, and only when stderr is a terminal,
    as ``compare``'s and ``effort-map``'s do."""
    monkeypatch.setattr("sys.stderr.isatty", lambda: terminal)
    cfg = write(tmp_path, {**TINY, "total_timesteps": 64})
    code = main(["train", "--config", cfg, "--out", str(tmp_path / "run"), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["total_timesteps"] >= 64
    assert ("decision" in captured.err) == terminal  # the bar, counted in decisions
