"""TorchRL runs the environments as its users write it: one ``GymEnv``, and the batch
through :class:`rehab_gym.envs.vector.NumericInfo` and ``GymWrapper``. Each rollout is
checked against the same sessions stepped through gymnasium's own API."""

from __future__ import annotations

import multiprocessing
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

from rehab_gym.envs.vector import NumericInfo, numeric_info

SHORT = {"session_s": 0.5}  # sessions of 5 decisions: a rollout of 12 crosses two ends


@pytest.fixture(scope="module")
def torchrl_envs():
    """``torchrl.envs``, imported here rather than when the tests are collected:
    importing TorchRL sets multiprocessing's start method to "spawn" for the whole
    process, which the tests that run process pools on a patched simulator cannot
    have. The method is put back after this module's tests."""
    method = multiprocessing.get_start_method(allow_none=True)
    envs = pytest.importorskip("torchrl.envs")
    yield envs
    multiprocessing.set_start_method(method, force=True)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        yield


def check_env_specs(env) -> None:  # type: ignore[no-untyped-def]
    from torchrl.envs.utils import check_env_specs as check

    check(env)


def test_importing_torchrl_sets_the_spawn_start_method(torchrl_envs) -> None:
    # what the fixture (and the README's note for TorchRL users) guards against, in a
    # fresh interpreter: one where a process pool has run has its method set already,
    # and TorchRL keeps a method that is set
    code = "import multiprocessing as m, torchrl.envs; print(m.get_start_method(allow_none=True))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split()[-1] == "spawn"


@pytest.mark.parametrize("env_id", ["rehab_gym:RehabCircle-v1", "rehab_gym:RehabCircle-v0"])
def test_torchrls_gym_env_passes_its_checker_and_plays_gymnasiums_sessions(
    torchrl_envs, env_id
) -> None:
    env = torchrl_envs.GymEnv(env_id, **SHORT)
    check_env_specs(env)
    env.set_seed(7)
    td = env.rollout(4)
    env.close()
    ref = gym.make(env_id, **SHORT)
    ref.reset(seed=7)  # TorchRL's set_seed; its rollout then resets once more
    obs, _ = ref.reset()
    np.testing.assert_array_equal(td["observation"][0].numpy(), obs)
    for k, action in enumerate(td["action"].numpy()):
        obs, reward, *_ = ref.step(action)
        np.testing.assert_array_equal(td["next", "observation"][k].numpy(), obs)
        assert td["next", "reward"][k].item() == pytest.approx(reward, rel=1e-6)  # float32


def _batch(mode: str):
    return gym.make_vec(
        "RehabCircle-v1", num_envs=2, vectorization_mode="vector_entry_point",
        autoreset_mode=gym.vector.AutoresetMode(mode), **SHORT,
    )  # fmt: skip


@pytest.mark.parametrize("mode", ["Disabled", "SameStep"])
def test_the_batch_runs_in_torchrl_through_numeric_info(torchrl_envs, mode) -> None:
    env = torchrl_envs.GymWrapper(NumericInfo(_batch(mode)))
    if mode == "Disabled":  # TorchRL reads the info only when asked, in this mode
        env.auto_register_info_dict()
    check_env_specs(env)
    env.set_seed(3)
    td = env.rollout(12, break_when_any_done=False)  # (2 sessions, 12 steps)
    env.close()
    assert td["next", "done"].squeeze(-1).sum().item() == 4  # each session ended twice
    ref = _batch(mode)
    ref.reset(seed=3)  # TorchRL's set_seed; its rollout then resets once more
    ref.reset()
    for k in range(12):
        obs, reward, terminated, truncated, info = ref.step(td["action"][:, k].numpy())
        done = terminated | truncated
        # the step's own last observation, also where the episode ended and reset
        last = np.stack(info["final_obs"]) if mode == "SameStep" and done.any() else obs
        np.testing.assert_array_equal(td["next", "observation"][:, k].numpy(), last)
        np.testing.assert_allclose(td["next", "reward"][:, k, 0].numpy(), reward, rtol=1e-6)
        if done.any():  # TorchRL resets the ended sessions itself, in both modes (in
            ref.reset(options={"reset_mask": done})  # SameStep after the batch's own reset)
        # the info as numbers: the sessions' own values (of a session that ended in
        # SameStep, gymnasium's final_info, which TorchRL reads)
        ended = info.get("final_info", {}) if mode == "SameStep" else {}
        for i in range(2):
            own = ended if done[i] and ended else info
            for key in ("n_emg_mvc", "effort_truth"):
                assert td["next", key][i, k].item() == own[key][i]
            tracking = own["reward_terms"]["tracking"][i]
            assert td["next", "reward_terms_tracking"][i, k].item() == tracking
            np.testing.assert_array_equal(td["next", "center_m"][i, k].numpy(), own["center_m"][i])
    ref.close()


def test_numeric_info_keeps_the_numbers_of_each_environments_info() -> None:
    # against each single environment's own info, read key by key
    batch = _batch("NextStep")
    batch.reset(seed=0)
    singles = [gym.make("RehabCircle-v1", **SHORT) for _ in range(2)]
    for i, e in enumerate(singles):
        e.reset(seed=i)
    actions = np.array([[0.3, -0.2, 0.1], [-0.5, 0.4, 0.0]], np.float32)
    *_, info = batch.step(actions)
    out = numeric_info(info, 2)
    assert "patient" not in out and "_patient" not in out  # text has no array form
    assert all(isinstance(v, np.ndarray) and v.dtype.kind in "biuf" for v in out.values())
    for i, e in enumerate(singles):
        *_, own = e.step(actions[i])
        assert out["n_emg_mvc"][i] == own["n_emg_mvc"] and out["failed"][i] == own["failed"]
        for term, value in own["reward_terms"].items():
            assert out[f"reward_terms_{term}"][i] == value
        np.testing.assert_array_equal(out["center_m"][i], own["center_m"])
        np.testing.assert_array_equal(out["tracking_rmse_xyz_mm"][i], own["tracking_rmse_xyz_mm"])
    batch.close()


def test_numeric_info_fills_the_rows_an_entry_is_missing_from_and_keeps_the_final_step() -> None:
    info = {
        "xyz": np.array([[1.0, 2.0, 3.0], None], dtype=object), "_xyz": np.array([True, False]),
        "reason": np.array([None, "session end"], dtype=object),
        "_reason": np.array([False, True]),
        "terms": {"a": np.array([0.5, 0.0]), "_a": np.array([True, False])},
        "_terms": np.array([True, False]),
        "final_obs": np.array([None, np.zeros(2)], dtype=object),
        "_final_obs": np.array([False, True]),
        "final_info": {"n": np.array([0.0, 4.0]), "_n": np.array([False, True]),
                       "who": np.array([None, "p"], dtype=object),
                       "_who": np.array([False, True])},
        "_final_info": np.array([False, True]),
    }  # fmt: skip
    out = numeric_info(info, 2)
    np.testing.assert_array_equal(out["xyz"], [[1.0, 2.0, 3.0], [np.nan] * 3])
    np.testing.assert_array_equal(out["_xyz"], [True, False])
    assert "reason" not in out and "_reason" not in out
    np.testing.assert_array_equal(out["terms_a"], [0.5, 0.0])
    np.testing.assert_array_equal(out["_terms_a"], [True, False])
    assert "terms" not in out
    assert out["final_obs"] is info["final_obs"]
    assert set(out["final_info"]) == {"n", "_n"}
    np.testing.assert_array_equal(out["final_info"]["n"], [0.0, 4.0])


def _v1_short():  # type: ignore[no-untyped-def]
    from torchrl.envs import GymEnv

    return GymEnv("rehab_gym:RehabCircle-v1", **SHORT)


def _still(td):  # type: ignore[no-untyped-def]
    """A policy that holds the circle where it is (zero action)."""
    import torch

    td["action"] = torch.zeros((*td.batch_size, 3))
    return td


@pytest.mark.slow
def test_a_parallel_env_of_two_plays_what_a_serial_env_plays(torchrl_envs) -> None:
    """TorchRL's ParallelEnv spawns its workers, which import the package through the
    id's module prefix: they play the sessions the same environments play in this
    process (TorchRL's SerialEnv, seeded the same way), bit for bit."""
    runs = []
    for kind in (torchrl_envs.ParallelEnv, torchrl_envs.SerialEnv):
        env = kind(2, _v1_short)
        try:
            env.set_seed(11)
            runs.append(env.rollout(4, policy=_still))
        finally:
            env.close()
    parallel, serial = runs
    assert parallel.batch_size == serial.batch_size == (2, 4)
    for key in (("next", "observation"), ("next", "reward")):
        np.testing.assert_array_equal(parallel[key].numpy(), serial[key].numpy())
    assert not np.array_equal(
        parallel["next", "observation"][0], parallel["next", "observation"][1]
    )
