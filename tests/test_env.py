"""RehabCircle-v0: API conformance, spec docstring, determinism, vector envs, rendering."""

from __future__ import annotations

import dataclasses
import inspect
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rehab_gym
from rehab_gym.envs.rehab_circle_v0 import OBS_FIELDS, RehabCircleEnv
from rehab_gym.physiology.patient import get_patient
from rehab_gym.task.action_map import REACH_MARGIN_M
from rehab_gym.task.reward import RewardWeights

SHORT = {"patients": "default", "session_s": 2.0}
N_EMG = [name for name, _ in OBS_FIELDS].index("n_emg")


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
    smaller = env.action_map.circle_to_action((0.0, 0.0, 0.0), 0.03)
    obs, _, terminated, truncated, info = env.step(smaller)
    terms = info["reward_terms"]
    assert set(terms) == {"n_emg_mvc", "tracking", "range_shortfall", "outside_box"}
    # effort: the interval's N_EMG as a fraction of MVC, as observed; a patient works
    assert terms["n_emg_mvc"] == info["n_emg_mvc"] > 0.01
    assert obs[N_EMG] == pytest.approx(terms["n_emg_mvc"], rel=1e-6)
    # tracking: the RMS tip error in mm, whose square is the sum of the axes' squares
    assert terms["tracking"] == info["tracking_rmse_mm"] > 0
    assert terms["tracking"] == pytest.approx(np.linalg.norm(info["tracking_rmse_xyz_mm"]))
    # range: toward r = 0.03 the radius moved by the rate limit, 1 mm, to 0.049
    assert info["radius_m"] == pytest.approx(0.049, abs=1e-12)
    assert terms["range_shortfall"] == pytest.approx(0.001 / 0.05)
    assert terms["outside_box"] == 0.0  # a 0.049 m circle at the origin lies in the box
    assert 0 < info["effort_truth"] < 1
    assert not terminated and not truncated


#: the largest radius a circle at x = 0.05 m may have: it reaches REACH_MARGIN_M past the box
RADIUS = 0.07 + REACH_MARGIN_M - 0.05


def test_each_weight_scales_its_own_independently_measured_term() -> None:
    """Raising one weight by 1 lowers each step's reward by that term's value, measured
    from ``info`` (N_EMG, tracking error, commanded radius, time outside the box)."""
    defaults = RewardWeights()

    def episode(weights: RewardWeights) -> tuple[list[float], list[dict]]:
        env = RehabCircleEnv(patients="default", session_s=3.0, reward_weights=weights)
        env.reset(seed=4)
        # toward a circle at x = 0.05 as large as the reach allows (0.07 + the margin -
        # 0.05): the radius shrinks at once (a shortfall), and the circle leaves the box
        # (x > 0.07) once the centre is near x = 0.05
        action = env.action_map.circle_to_action((0.05, 0.0, 0.0), RADIUS)
        steps = [env.step(action) for _ in range(30)]
        return [s[1] for s in steps], [s[4] for s in steps]

    base, infos = episode(defaults)
    measured = {
        "n_emg_mvc": [i["n_emg_mvc"] for i in infos],
        "tracking": [i["tracking_rmse_mm"] for i in infos],
        "range_shortfall": [max(0.0, 0.05 - i["radius_m"]) / 0.05 for i in infos],
        "outside_box": [i["outside_box_fraction"] for i in infos],
    }
    for term, values in measured.items():
        assert min(values) >= 0 and max(values) > 0, term  # the check is not vacuous
        raised = dataclasses.replace(defaults, **{term: getattr(defaults, term) + 1.0})
        rewards, _ = episode(raised)
        np.testing.assert_allclose(np.subtract(base, rewards), values, rtol=1e-9, atol=1e-12)
    # the guided point x = c + r sin(w t) leaves the box (x > 0.07 m) only once c + r > 0.07;
    # from step 25 (c = 0.05, r = RADIUS) a step's fraction outside is that of its 1 kHz steps
    outside = measured["outside_box"]
    assert outside[:20] == [0.0] * 20
    for k in range(25, 30):
        t = 0.1 * k + 0.001 * np.arange(1, 101)  # the interval's 1 kHz steps
        expected = np.mean(0.05 + RADIUS * np.sin(10.0 * t) > 0.07)
        assert outside[k] == pytest.approx(expected, abs=0.02), k


def test_session_ends_by_termination() -> None:
    """The session's end is part of the task (the observation carries its time): a
    termination, so that no learner bootstraps a value past it; never a truncation."""
    env = RehabCircleEnv(patients="default", session_s=0.5)
    env.reset(seed=0)
    steps = 0
    for _ in range(6):  # bounded: a session that never ends fails, not hangs
        _, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        steps += 1
        assert not truncated
        if terminated:
            break
    assert terminated and steps == 5 and info["termination_reason"] == "session_end"


@pytest.mark.parametrize("bad", [np.array([np.nan, 0, 0, 0]), np.array([0, np.inf, 0, 0])])
def test_non_finite_actions_are_refused(bad) -> None:
    env = RehabCircleEnv(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(bad.astype(np.float32))


def test_out_of_range_actions_map_as_their_clipped_actions() -> None:
    amap = RehabCircleEnv(**SHORT).action_map
    rng = np.random.default_rng(0)
    wild = rng.uniform(-1.5, 1.5, (200, 4)) * rng.choice([1.0, 1e6], (200, 4), p=[0.8, 0.2])
    clipped = np.clip(wild, -1, 1)
    assert np.any(wild != clipped, axis=1).mean() > 0.8  # most actions are out of range
    for a, c in zip(wild, clipped, strict=True):  # one action (env.step's branch)
        (center, radius), (center_c, radius_c) = amap.to_circle(a), amap.to_circle(c)
        assert np.array_equal(center, center_c) and radius == radius_c, a
    centers, radii = amap.to_circle(wild)  # a batch
    centers_c, radii_c = amap.to_circle(clipped)
    np.testing.assert_array_equal(centers, centers_c)
    np.testing.assert_array_equal(radii, radii_c)
    # the batch maps as one action at a time, and every target is admissible
    np.testing.assert_allclose(centers, [amap.to_circle(c)[0] for c in clipped], atol=1e-15)
    np.testing.assert_allclose(radii, [amap.to_circle(c)[1] for c in clipped], atol=1e-15)
    assert np.all(amap.box.contains(centers))
    assert np.all((amap.min_radius - 1e-12 <= radii) & (radii <= amap.max_radius))


def test_out_of_range_actions_give_the_clipped_actions_session() -> None:
    def episode(actions: np.ndarray) -> tuple[np.ndarray, list[float], list[float]]:
        env = RehabCircleEnv(patients="default", session_s=3.0)
        env.reset(seed=2)
        steps = [env.step(a) for a in actions]
        return (
            np.array([s[0] for s in steps]),
            [s[1] for s in steps],
            [s[4]["radius_m"] for s in steps],
        )

    rng = np.random.default_rng(1)
    wild = rng.uniform(-1.5, 1.5, (30, 4)) * rng.choice([1.0, 1e6], (30, 4), p=[0.8, 0.2])
    wild = wild.astype(np.float32)
    obs, rewards, _ = episode(wild)
    obs_c, rewards_c, _ = episode(np.clip(wild, -1, 1))
    np.testing.assert_array_equal(obs, obs_c)
    assert rewards == rewards_c
    # 3 s of "largest radius" (1 mm per step from 0.05 m): the radius stops at the maximum
    *_, radius = episode(np.tile(np.array([0, 0, 0, 5], np.float32), (30, 1)))
    assert radius[9] == pytest.approx(0.06) and radius[-1] == pytest.approx(0.07, abs=1e-12)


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


def test_unstable_physics_terminates_with_the_reason() -> None:
    env = RehabCircleEnv(**SHORT)
    env.reset(seed=0)
    env.session.data.qvel[:] = 1e12  # blow the simulation up
    obs, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
    assert terminated and not truncated
    assert "unstable" in info["termination_reason"]
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)


def test_the_scene_cache_is_bounded_and_a_rebuilt_scene_gives_the_same_episode(
    monkeypatch,
) -> None:
    import rehab_gym.envs.session_env as module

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
    assert get_patient("train-000").fingerprint not in env._sessions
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
