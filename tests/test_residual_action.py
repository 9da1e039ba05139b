"""Residual actions: the map by hand, the wrappers against each other, and a trained
residual agent played as it was trained."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.wrappers.residual_action import ResidualAction, ResidualMap
from tests.conftest import acts_as_the_model_on

POPULATION = [-0.01, 0.005, 0.015]


def test_the_map_by_hand() -> None:
    m = ResidualMap([0.5, 0.0, -1.0], scale=2.0)
    assert np.array_equal(m([0.0, 0.0, 0.0]), np.float32([0.5, 0.0, -1.0]))
    assert np.allclose(m([-0.25, 0.1, 0.3]), [0.0, 0.2, -0.4])
    # the sum is clipped to the action space, and so is the policy's action first:
    # 5 acts as 1, so 0.5 + 2 * 1 is clipped to 1, and -1 + 2 * (-1) to -1
    assert np.array_equal(m([5.0, 1.0, -3.0]), np.float32([1.0, 1.0, -1.0]))
    # a residual of scale 0.5 about 0.5 reaches only [0, 1]: its clip of the action first
    # keeps -3 at -1, which gives 0 (without it, -3 would give -1)
    assert m.__class__([0.5], 0.5)([-3.0]).tolist() == [0.0]
    # and at the top: about -0.5 at scale 0.5, 3 acts as 1 and gives 0 (not 1, nor 0.5)
    assert m.__class__([-0.5], 0.5)([3.0]).tolist() == [0.0]
    batch = m(np.array([[0.0, 0.0, 0.0], [-0.25, 0.1, 0.3]]))
    assert batch.shape == (2, 3) and batch.dtype == np.float32
    assert np.allclose(batch[1], [0.0, 0.2, -0.4])


def test_the_map_is_computed_in_double_precision() -> None:
    """Each entry is the float32 nearest the map's exact value, computed here in exact
    rational arithmetic (float32 actions at a scale float32 cannot hold)."""
    from fractions import Fraction

    m = ResidualMap([0.1, -0.3, 0.7], 0.3)
    actions = np.random.default_rng(0).uniform(-1, 1, (200, 3)).astype(np.float32)
    got = m(actions)
    for row, out in zip(actions, got, strict=True):
        for r, a, y in zip(m.reference, row, out, strict=True):
            exact = Fraction(float(r)) + Fraction(0.3) * Fraction(float(a))
            assert y == np.float32(float(exact))


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (([0.0, 1.5], 1.0), "entries in [-1, 1]"),
        (([], 1.0), "entries in [-1, 1]"),
        (([[0.0]], 1.0), "entries in [-1, 1]"),
        (([0.0], 0.0), "positive number, got 0.0"),
        (([0.0], -1), "positive number, got -1"),
        (([0.0], True), "positive number, got True"),
        (([0.0], "2"), "positive number, got '2'"),
        (([0.0], float("inf")), "finite"),
    ],
)
def test_a_bad_map_is_refused(args, needle) -> None:
    with pytest.raises(ValueError) as err:
        ResidualMap(*args)
    assert needle in str(err.value)


def test_actions_of_another_length_are_refused() -> None:
    with pytest.raises(ValueError, match="actions of 3 entries expected, got shape"):
        ResidualMap([0.0, 0.0, 0.0])([0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("cls", [RehabCircleV1Env, RehabCircleEnv])
def test_a_zero_action_commands_the_reference_circle(cls) -> None:
    """The reference is the env's own action of the circle: the env's inverse map
    (``to_circle``) gives back the centre named, in metres, and the prescribed radius."""
    env = cls(patients="validation-000", session_s=1.0)
    m = ResidualMap.of_circle(env, POPULATION)
    center, radius = env.action_map.to_circle(m(np.zeros(env.action_space.shape)))
    assert np.allclose(center, POPULATION, atol=1e-7)
    assert radius == pytest.approx(env.action_map.prescribed_radius, abs=1e-7)


def test_a_reference_outside_the_region_or_malformed_is_refused() -> None:
    env = RehabCircleV1Env(patients="validation-000", session_s=1.0)
    hi = env.action_map.region.hi
    with pytest.raises(ValueError, match="outside the region of commandable centres"):
        ResidualMap.of_circle(env, [hi[0] + 0.001, 0.0, 0.0])
    lo = env.action_map.region.lo
    with pytest.raises(ValueError, match="outside the region of commandable centres"):
        ResidualMap.of_circle(env, [0.0, lo[1] - 0.001, 0.0])
    # the corners are commandable, and so is a centre within 1e-12 m of one (rounding)
    for corner in (hi, lo):
        ResidualMap.of_circle(env, corner.tolist())
    ResidualMap.of_circle(env, (hi + 1e-12).tolist())
    ResidualMap.of_circle(env, (lo - 1e-12).tolist())
    with pytest.raises(ValueError, match="three finite numbers"):
        ResidualMap.of_circle(env, [0.0, 0.0])
    with pytest.raises(ValueError, match="three finite numbers"):
        ResidualMap.of_circle(env, [0.0, np.nan, 0.0])
    with pytest.raises(TypeError, match="RehabCircle environment"):
        ResidualMap.of_circle(object(), POPULATION)


def test_the_refusal_names_the_centre_and_the_region_in_rounded_metres() -> None:
    """At a prescribed radius of 43.21 mm the region is Table 4's box (x in +-70 mm,
    y from -60 to +70, z from -70 to +65) shrunk by the radius in x and z."""
    env = RehabCircleV1Env(patients="validation-000", session_s=1.0, prescribed_radius=0.04321)
    with pytest.raises(ValueError) as err:
        ResidualMap.of_circle(env, [0.02999, 0.0, 0.0])
    assert str(err.value) == (
        "the reference centre [0.03, 0.0, 0.0] m lies outside the region of commandable "
        "centres, [-0.0268, -0.06, -0.0268] to [0.0268, 0.07, 0.0218] m"
    )


def test_the_wrapped_env_holds_the_reference_circle_for_zero_actions() -> None:
    """With zero actions the commanded centre moves from the origin to the reference at
    the centre's rate limit and stays there (read from the session's own observation)."""
    env = ResidualAction(RehabCircleV1Env(patients="validation-000", session_s=3.0), POPULATION)
    amap = env.unwrapped.action_map
    names = [name for name, _ in env.unwrapped.obs_fields]
    at = [names.index(f"center_{a}") for a in "xyz"]
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.zeros(3, np.float32))
    center, _ = amap.to_circle(obs[at])
    assert np.allclose(center, POPULATION, atol=1e-6)
    # the 18.7 mm from the origin take 0.94 s at 0.02 m/s: well before 3 s


def test_sb3s_wrapper_gives_the_transitions_of_the_gymnasium_wrapper() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.vec_env import VecResidualAction

    def make(wrapped: bool):  # type: ignore[no-untyped-def]
        def thunk():  # type: ignore[no-untyped-def]
            env = RehabCircleV1Env(patients="validation-002", session_s=1.0)
            return ResidualAction(env, POPULATION, 1.5) if wrapped else env

        return thunk

    bare = DummyVecEnv([make(False)])
    mine = VecResidualAction(bare, ResidualMap.of_circle(bare, POPULATION, 1.5))
    theirs = DummyVecEnv([make(True)])
    mine.seed(3)
    theirs.seed(3)
    a, b = mine.reset(), theirs.reset()
    rng = np.random.default_rng(0)
    for _ in range(15):  # across the end of the 10-decision session
        assert np.array_equal(a, b)
        act = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        a, ra, da, _ = mine.step(act)
        b, rb, db, _ = theirs.step(act)
        assert np.array_equal(ra, rb) and np.array_equal(da, db)
    with pytest.raises(ValueError, match="actions have shape"):
        VecResidualAction(bare, ResidualMap([0.0, 0.0]))


def test_a_residual_agent_trains_and_plays_as_it_was_trained(tmp_path) -> None:
    """``residual_center: population`` trains (batched) on ``VecResidualAction``; the
    untrained policy is evaluated first (``eval_at_start``); the loaded model keeps the
    map, and on the bare env the policy acts as the model's actions through the
    Gymnasium wrapper, step for step."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from rehab_gym.agents.config import TrainConfig
    from rehab_gym.agents.policies import load_population
    from rehab_gym.agents.train import train
    from rehab_gym.agents.trained import TrainedPolicy

    data = {"name": "tiny", "algo": "ppo", "total_timesteps": 64, "n_envs": 2,
            "env_id": "RehabCircle-v1", "eval_freq": 64, "checkpoint_freq": 64,
            "eval_at_start": True, "residual_center": "population", "residual_scale": 1.5,
            "env": {"session_s": 1.0},
            "hyperparameters": {"n_steps": 32, "batch_size": 32, "n_epochs": 1}}  # fmt: skip
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(data))
    train(TrainConfig.load(path), tmp_path / "run", progress_bar=False, verbose=0)
    evaluations = np.load(tmp_path / "run" / "eval" / "evaluations.npz")
    assert evaluations["timesteps"].tolist() == [0, 64]
    policy = TrainedPolicy.load("ppo", tmp_path / "run" / "model.zip")
    env = RehabCircleV1Env(patients="validation-001", session_s=1.0)
    center, _ = env.action_map.to_circle(policy.residual.reference)
    assert np.allclose(center, load_population()["center_m"], atol=1e-7)
    assert policy.residual.scale == 1.5

    def make():  # type: ignore[no-untyped-def]
        inner = RehabCircleV1Env(patients="validation-001", session_s=1.0)
        return ResidualAction(inner, load_population()["center_m"], 1.5)

    theirs = VecNormalize.load(
        str(tmp_path / "run" / "model_vecnormalize.pkl"), DummyVecEnv([make])
    )
    theirs.training, theirs.norm_reward = False, False
    acts_as_the_model_on(policy, env, theirs, through=theirs.venv.envs[0].action)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"residual_center": "pop"},
            "config key 'residual_center' must be 'population', 'probe', a centre",
        ),
        ({"residual_center": [0.0, 0.0]}, "config key 'residual_center' must be"),
        ({"residual_center": [0.0, True, 0.0]}, "config key 'residual_center' must be"),
        ({"residual_scale": 0}, "config key 'residual_scale' must be a positive number, got 0"),
        ({"residual_scale": ".5"}, "config key 'residual_scale' must be a positive number"),
        ({"residual_scale": float("inf")}, "config key 'residual_scale' must be a positive number"),
        ({"eval_at_start": "yes"}, "config key 'eval_at_start' must be true or false, got 'yes'"),
    ],
)
def test_bad_residual_keys_are_refused(tmp_path, change, message) -> None:
    from rehab_gym.agents.config import TrainConfig

    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump({"name": "t", "algo": "ppo", "total_timesteps": 8, **change}))
    with pytest.raises(ValueError) as err:
        TrainConfig.load(path)
    assert str(err.value).startswith(message)


@pytest.mark.parametrize(
    ("spec", "cells", "least"),
    [
        ({"min_visits": 3}, (3, 3, 3), 3),
        ({"cells": [2, 2, 2]}, (2, 2, 2), 5),
        ({"cells": [2, 1, 3], "min_visits": 1}, (2, 1, 3), 1),
    ],
)
def test_a_visit_summary_mapping_may_leave_either_key_out(tmp_path, spec, cells, least) -> None:
    from rehab_gym.agents.config import TrainConfig

    path = tmp_path / "cfg.yaml"
    path.write_text(
        yaml.safe_dump({"name": "t", "algo": "ppo", "total_timesteps": 8, "visit_summary": spec})
    )
    cfg = TrainConfig.load(path)
    assert cfg.visit_cells == cells and cfg.visit_min_visits == least


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"cells": [0, 2, 2]}, "config key 'visit_summary' must be true, false, three"),
        ({"min_visits": 2.5}, "config key 'visit_summary.min_visits' must be a positive integer"),
        ({"min_visits": 0}, "config key 'visit_summary.min_visits' must be a positive integer"),
        ({"min_visits": True}, "config key 'visit_summary.min_visits' must be a positive integer"),
    ],
)
def test_a_bad_visit_summary_mapping_is_refused(tmp_path, spec, needle) -> None:
    from rehab_gym.agents.config import TrainConfig

    path = tmp_path / "cfg.yaml"
    path.write_text(
        yaml.safe_dump({"name": "t", "algo": "ppo", "total_timesteps": 8, "visit_summary": spec})
    )
    with pytest.raises(ValueError) as err:
        TrainConfig.load(path)
    assert str(err.value).startswith(needle)


def test_a_config_centre_is_used_as_given(tmp_path) -> None:
    from rehab_gym.agents.config import TrainConfig

    path = tmp_path / "cfg.yaml"
    base = {"name": "t", "algo": "ppo", "total_timesteps": 8}
    path.write_text(yaml.safe_dump({**base, "residual_center": [0.01, 0, -0.01]}))
    assert TrainConfig.load(path).residual_center_m() == [0.01, 0.0, -0.01]
    path.write_text(yaml.safe_dump({**base, "residual_scale": 0.5}))
    assert TrainConfig.load(path).residual_scale == 0.5  # below 1 is a finer residual
    path.write_text(yaml.safe_dump(base))
    assert TrainConfig.load(path).residual_center_m() is None
