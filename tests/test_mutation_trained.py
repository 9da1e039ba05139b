"""A trained agent's ``predict`` around a fake model: what the model is handed.

The fake model returns the observation it is handed, and the fake statistics normalise
by a known affine map, so the normalisation, the frame stack (SB3's ``VecFrameStack``:
zeros at an episode's start, the newest last) and their order can be read off exactly.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from gymnasium import spaces

from rehab_gym.agents.trained import TrainedPolicy, algorithm_class, policy_name, trained_name

DIM = 4  # the fake environment's observation: (a, b, c, session time fraction)


class _Model:
    def __init__(self, k: int) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (k * DIM,), np.float32)
        self.calls: list = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
        self.calls.append((obs, state, episode_start, deterministic))
        return obs, "next-state"


class _Norm:
    """``VecNormalize``'s ``normalize_obs`` as (x - 1) * 2, over ``width`` entries."""

    def __init__(self, width: int) -> None:
        self.obs_rms = SimpleNamespace(mean=np.zeros(width))
        self.seen: list = []

    def normalize_obs(self, x):  # type: ignore[no-untyped-def]
        self.seen.append(np.array(x))
        return ((x - 1.0) * 2.0).astype(np.float32)


def _same(actual, expected) -> None:  # type: ignore[no-untyped-def]
    """Equal to float32 precision (the model is handed float32 observations)."""
    assert actual.dtype == np.float32
    np.testing.assert_allclose(actual, expected, rtol=1e-6, atol=1e-7)


def _obs(t: float, base: float) -> np.ndarray:
    return np.array([base, base + 1, base + 2, t], dtype=np.float64)


def test_one_observation_is_normalised_cast_and_handed_on_with_its_state() -> None:
    model, norm = _Model(1), _Norm(DIM)
    policy = TrainedPolicy(model, norm, name="P")
    action, state = policy.predict(_obs(0.5, 3.0), "s0", np.array([True]), deterministic=False)
    np.testing.assert_array_equal(action, [4.0, 6.0, 8.0, -1.0])
    assert action.dtype == np.float32 and state == "next-state"
    [(_, st, start, det)] = model.calls
    assert st == "s0" and start.tolist() == [True] and det is False
    assert norm.seen[0].dtype == np.float32  # normalised as float32, as SB3 does
    plain = TrainedPolicy(_Model(1))
    action, _ = plain.predict(_obs(0.5, 3.0))
    np.testing.assert_array_equal(action, [3.0, 4.0, 5.0, 0.5])
    assert action.dtype == np.float32
    assert plain.model.calls[0][3] is True  # deterministic by default
    assert plain.obs_rms is None and plain.name == "_Model"
    assert policy.obs_rms is norm.obs_rms


def test_a_stack_of_normalised_observations_starts_from_zeros_newest_last() -> None:
    """PPO's order, ``VecFrameStack(VecNormalize(env))``: statistics over one observation."""
    model, norm = _Model(3), _Norm(DIM)
    policy = TrainedPolicy(model, norm)
    n = lambda o: (o - 1.0) * 2.0  # noqa: E731
    first = policy.predict(_obs(0.0, 1.0))[0]
    _same(first, np.concatenate([np.zeros(8), n(_obs(0.0, 1.0))]))
    second = policy.predict(_obs(0.1, 2.0))[0]
    _same(second, np.concatenate([np.zeros(4), n(_obs(0.0, 1.0)), n(_obs(0.1, 2.0))]))
    policy.predict(_obs(0.2, 3.0))
    fourth = policy.predict(_obs(0.3, 4.0))[0]  # the oldest falls out
    _same(fourth, np.concatenate([n(_obs(0.1, 2.0)), n(_obs(0.2, 3.0)), n(_obs(0.3, 4.0))]))
    # time back to 0: a new episode, from zeros again
    again = policy.predict(_obs(0.0, 5.0))[0]
    _same(again, np.concatenate([np.zeros(8), n(_obs(0.0, 5.0))]))
    assert len(norm.seen) == 5 and all(s.shape == (DIM,) for s in norm.seen)
    assert policy.frame_stack(DIM) == 3


def test_a_stack_of_raw_observations_is_normalised_as_a_whole() -> None:
    """Off-policy order, ``VecNormalize(VecFrameStack(env))``: statistics over the stack."""
    model, norm = _Model(2), _Norm(2 * DIM)
    policy = TrainedPolicy(model, norm)
    policy.predict(_obs(0.0, 1.0))
    out = policy.predict(_obs(0.1, 2.0))[0]
    stacked = np.concatenate([_obs(0.0, 1.0), _obs(0.1, 2.0)])
    np.testing.assert_allclose(out, (stacked - 1.0) * 2.0, rtol=1e-6)
    assert [s.shape for s in norm.seen] == [(2 * DIM,), (2 * DIM,)]


def test_a_batch_keeps_one_stack_per_environment_and_episode_start_resets_it() -> None:
    policy = TrainedPolicy(_Model(2))
    batch = np.stack([_obs(0.0, 1.0), _obs(0.0, 10.0)])
    out = policy.predict(batch)[0]
    assert out.shape == (2, 2 * DIM)
    _same(out[1], np.concatenate([np.zeros(4), _obs(0.0, 10.0)]))
    batch = np.stack([_obs(0.1, 2.0), _obs(0.1, 20.0)])
    out = policy.predict(batch, episode_start=np.array([False, True]))[0]
    _same(out[0], np.concatenate([_obs(0.0, 1.0), _obs(0.1, 2.0)]))
    _same(out[1], np.concatenate([np.zeros(4), _obs(0.1, 20.0)]))


def test_a_model_of_another_width_is_refused_naming_both() -> None:
    policy = TrainedPolicy(_Model(1), name="PPO(m)")
    with pytest.raises(ValueError) as err:
        policy.predict(np.zeros(3))
    assert str(err.value) == "PPO(m) takes observations of 4 entries, not a stack of 3"
    assert policy.frame_stack(2) == 2 and policy.frame_stack(1) == 4


def test_names_classes_and_policies_of_the_algorithms() -> None:
    import sb3_contrib
    import stable_baselines3 as sb3

    expected = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3, "a2c": sb3.A2C,
                "recurrentppo": sb3_contrib.RecurrentPPO, "tqc": sb3_contrib.TQC}  # fmt: skip
    for algo, cls in expected.items():
        assert algorithm_class(algo) is cls
    with pytest.raises(ValueError) as err:
        algorithm_class("dqn")
    assert str(err.value) == (
        "unknown algorithm 'dqn'; choose from ppo, sac, td3, a2c, recurrentppo, tqc"
    )
    assert policy_name("recurrentppo") == "MlpLstmPolicy" and policy_name("ppo") == "MlpPolicy"
    assert trained_name("tqc", Path("runs/seed_1/x/seed_12/best/best_model.zip")) == (
        "TQC(seed_12/best_model)"
    )  # the innermost seed folder
    assert trained_name("ppo", Path("m/seed_x/model.zip")) == "PPO(model)"  # not a seed


def test_a_model_loads_with_its_statistics_when_they_were_saved(tmp_path) -> None:
    best = Path(__file__).resolve().parents[1] / "models" / "ppo_rehab_circle" / "best"
    with pytest.raises(ValueError) as err:
        TrainedPolicy.load("ppo", tmp_path / "none.zip")
    assert str(err.value) == f"no model file {tmp_path / 'none.zip'}"
    alone = tmp_path / "seed_3" / "best_model.zip"
    alone.parent.mkdir()
    shutil.copy(best / "best_model.zip", alone)
    policy = TrainedPolicy.load("ppo", alone)
    assert policy.normalization is None and policy.name == "PPO(seed_3/best_model)"
    shutil.copy(
        best / "best_model_vecnormalize.pkl", alone.with_name("best_model_vecnormalize.pkl")
    )
    policy = TrainedPolicy.load("ppo", alone)
    assert type(policy.normalization).__name__ == "VecNormalize"
    assert str(policy.model.device) == "cpu"
