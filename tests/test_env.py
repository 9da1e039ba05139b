"""RehabCircle-v0: API conformance, spec docstring, determinism, vector envs, rendering."""

from __future__ import annotations

import inspect
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rehab_gym
from rehab_gym.envs.rehab_circle_v0 import OBS_FIELDS, RehabCircleEnv

SHORT = {"patients": "default", "session_s": 2.0}


def test_registered_on_import_and_by_module_prefix() -> None:
    env = gym.make("RehabCircle-v0", **SHORT)
    assert isinstance(env.unwrapped, RehabCircleEnv)
    env2 = gym.make("rehab_gym:RehabCircle-v0", **SHORT)
    assert env2.spec.id == rehab_gym.ENV_ID
    env.close()
    env2.close()


def test_gymnasium_check_env_without_warnings() -> None:
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(RehabCircleEnv(**SHORT), skip_render_check=True)


def test_sb3_check_env_without_warnings() -> None:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(RehabCircleEnv(**SHORT), warn=True)


def test_spaces() -> None:
    env = RehabCircleEnv(**SHORT)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert env.observation_space.shape == (len(OBS_FIELDS),) == (24,)
    assert np.all(np.isfinite(env.observation_space.high))


def test_docstring_arguments_table_matches_the_signature() -> None:
    doc = inspect.getdoc(RehabCircleEnv) or ""
    section = doc.split("## Arguments", 1)[1].split("##", 1)[0]
    table = dict(re.findall(r"^\| ``(\w+)`` \| ``(.+?)`` \|", section, flags=re.M))
    params = inspect.signature(RehabCircleEnv.__init__).parameters
    names = [n for n in params if n != "self"]
    assert sorted(table) == sorted(names)
    for name in names:
        assert table[name] == repr(params[name].default).replace("'", '"'), name


def test_same_seed_bit_identical_episodes_and_distinct_seeds_differ() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = RehabCircleEnv(patients="train", session_s=1.0)
        obs, info = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(0)
        for _ in range(10):
            obs, *_ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            out.append(obs)
        return np.array(out), info["patient"]

    (a, pa), (b, pb), (c, _) = rollout(5), rollout(5), rollout(6)
    assert pa == pb and np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_info_reports_every_reward_term_and_the_ground_truth() -> None:
    env = RehabCircleEnv(**SHORT)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
    w = env.reward_weights
    terms = info["reward_terms"]
    assert set(terms) == {"effort", "tracking", "range_shortfall", "outside_box"}
    expected = -(
        w.effort * terms["effort"]
        + w.tracking * terms["tracking"]
        + w.range_shortfall * terms["range_shortfall"]
        + w.outside_box * terms["outside_box"]
    )
    assert reward == pytest.approx(expected)
    assert 0 < info["effort_truth"] < 1
    assert not terminated and not truncated


def test_session_ends_by_truncation() -> None:
    env = RehabCircleEnv(patients="default", session_s=0.5)
    env.reset(seed=0)
    steps = 0
    truncated = False
    while not truncated:
        *_, truncated, _ = env.step(np.zeros(4, np.float32))
        steps += 1
    assert steps == 5


@pytest.mark.parametrize("bad", [np.array([np.nan, 0, 0, 0]), np.array([0, np.inf, 0, 0])])
def test_non_finite_actions_are_refused(bad) -> None:
    env = RehabCircleEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(bad.astype(np.float32))


def test_out_of_range_actions_are_clipped() -> None:
    env = RehabCircleEnv(**SHORT)
    env.reset(seed=0)
    env.step(np.array([5, 5, 5, 5], np.float32))
    assert env.command is not None
    # the target was clipped to the box corner / max radius; the circle moves toward it
    assert env.command.radius <= env.max_radius


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"patients": "nobody"}, "unknown patients"),
        ({"session_s": -1.0}, "session_s"),
        ({"decision_s": 0.013}, "multiple of 0.005"),
        ({"prescribed_radius": 0.09}, "prescribed_radius"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_arguments_are_named(kwargs, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        RehabCircleEnv(**kwargs)


def test_works_in_vector_envs() -> None:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    envs = gym.vector.SyncVectorEnv([lambda: RehabCircleEnv(**SHORT) for _ in range(2)])
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 24)
    obs, *_ = envs.step(np.zeros((2, 4), np.float32))
    envs.close()
    venv = SubprocVecEnv([lambda: RehabCircleEnv(**SHORT) for _ in range(2)])
    venv.seed(3)
    obs = venv.reset()
    obs, rewards, _, _ = venv.step(np.zeros((2, 4), np.float32))
    assert obs.shape == (2, 24) and np.all(np.isfinite(rewards))
    venv.close()


def test_renders_offscreen() -> None:
    env = RehabCircleEnv(render_mode="rgb_array", **SHORT)
    env.reset(seed=0)
    env.step(np.zeros(4, np.float32))
    frame = env.render()
    assert frame is not None and frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    env.close()


def test_unstable_physics_truncates_with_the_reason() -> None:
    env = RehabCircleEnv(**SHORT)
    env.reset(seed=0)
    env.session.data.qvel[:] = 1e12  # blow the simulation up
    obs, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
    assert truncated and not terminated
    assert "unstable" in info["truncation_reason"]
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)


def test_the_scene_cache_is_bounded_and_a_rebuilt_scene_gives_the_same_episode(
    monkeypatch,
) -> None:
    import rehab_gym.envs.rehab_circle_v0 as module

    monkeypatch.setattr(module, "MAX_CACHED_SESSIONS", 4)  # the rule, on a small cache
    MAX_CACHED_SESSIONS = module.MAX_CACHED_SESSIONS

    def episode(env: RehabCircleEnv, pid: str) -> list[float]:
        env.reset(seed=3, options={"patient": pid})
        return [env.step(np.full(4, 0.3, np.float32))[1] for _ in range(3)]

    env = RehabCircleEnv(**SHORT)
    first = episode(env, "train-000")
    for k in range(1, MAX_CACHED_SESSIONS + 2):  # push train-000 out of the cache
        env.reset(seed=k, options={"patient": f"train-{k:03d}"})
    assert len(env._sessions) == MAX_CACHED_SESSIONS
    assert "train-000" not in env._sessions
    assert episode(env, "train-000") == first


def test_a_new_and_a_kept_scene_give_the_same_episode() -> None:
    def steps(env: RehabCircleEnv) -> list[float]:
        return [env.step(np.full(4, -0.2, np.float32))[1] for _ in range(3)]

    fresh = RehabCircleEnv(**SHORT)
    fresh.reset(seed=3)
    first = steps(fresh)
    kept = RehabCircleEnv(**SHORT)
    kept.reset(seed=11)  # builds and uses the scene
    steps(kept)
    kept.reset(seed=3)
    assert steps(kept) == first
