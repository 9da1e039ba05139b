"""RehabCircle-v1: the contest at the prescribed radius (spaces, spec, reward, episodes)."""

from __future__ import annotations

import inspect
import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rehab_gym
from rehab_gym.envs.rehab_circle_v1 import OBS_FIELDS, RehabCircleV1Env
from tests.conftest import steps_to_the_end

SHORT = {"patients": "default", "session_s": 2.0}
NAMES = [name for name, _ in OBS_FIELDS]


def test_registered_without_a_time_limit_the_session_ending_itself() -> None:
    env = gym.make("RehabCircle-v1", **SHORT)
    assert isinstance(env.unwrapped, RehabCircleV1Env)
    assert env.spec.max_episode_steps is None
    assert "TimeLimit" not in str(env)
    # 600 decisions of 0.1 s is the default session of 60 s
    default = RehabCircleV1Env(patients="default")
    assert default.max_decisions == rehab_gym.MAX_EPISODE_STEPS == 600
    assert gym.make("rehab_gym:RehabCircle-v1", **SHORT).spec.id == "RehabCircle-v1"


@pytest.mark.parametrize("env_id", ["RehabCircle-v0", "RehabCircle-v1"])
def test_a_session_longer_than_a_minute_made_by_id_runs_whole(env_id) -> None:
    """``gym.make`` of a 60.3 s session plays its 603 decisions and ends with the
    session's own reason (a termination). A registration limit of 600 decisions cut
    it at 600, truncated, with no reason."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", ".*RehabCircle-v0 is out of date")
        env = gym.make(env_id, patients="default", session_s=60.3)
    n, info = steps_to_the_end(env)
    assert (n, info["termination_reason"]) == (603, "session_end")


def test_a_time_limit_given_to_make_still_truncates_there() -> None:
    """A user's own ``max_episode_steps`` is gymnasium's ``TimeLimit``, as for any id."""
    env = gym.make("RehabCircle-v1", max_episode_steps=3, **SHORT)
    assert env.spec.max_episode_steps == 3
    env.reset(seed=0)
    ends = [env.step(np.zeros(3, np.float32))[2:] for _ in range(3)]
    assert [(term, trunc) for term, trunc, _ in ends] == [(False, False)] * 2 + [(False, True)]
    assert "termination_reason" not in ends[-1][2]


def test_both_check_envs_pass_without_warnings() -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(RehabCircleV1Env(**SHORT), skip_render_check=True)
        sb3_check_env(RehabCircleV1Env(**SHORT), warn=True)


def test_docstring_arguments_table_matches_the_signature() -> None:
    doc = inspect.getdoc(RehabCircleV1Env) or ""
    section = doc.split("## Arguments", 1)[1].split("##", 1)[0]
    table = dict(re.findall(r"^\| ``(\w+)`` \| ``(.+?)`` \|", section, flags=re.M))
    params = inspect.signature(RehabCircleV1Env.__init__).parameters
    names = [n for n in params if n != "self"]
    assert list(table) == names
    for name in names:
        assert table[name] == repr(params[name].default).replace("'", '"'), name


def test_docstring_observation_table_matches_the_layout() -> None:
    doc = inspect.getdoc(RehabCircleV1Env) or ""
    assert f"Box(-10, 10, ({len(OBS_FIELDS)},), float32)" in doc
    assert f"| {NAMES.index('n_emg')} | N_EMG" in doc
    assert f"| {NAMES.index('time')} | session time" in doc
    assert NAMES[9:12] == ["center_x", "center_y", "center_z"]


def test_the_radius_is_the_prescription_and_the_target_never_leaves_the_box() -> None:
    env = RehabCircleV1Env(patients="default", session_s=4.0)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    steps = 0
    for _ in range(41):  # 40 decisions: bounded, so a session that never ends fails
        steps += 1
        # extreme and out-of-range actions, switching often: the worst case for the box
        action = rng.choice([-3.0, -1.0, 1.0, 3.0], size=3).astype(np.float32)
        _, _, terminated, _, info = env.step(action)
        assert info["radius_m"] == 0.05
        assert info["outside_box_fraction"] == 0.0
        c = np.asarray(info["center_m"])
        assert np.all(c >= [-0.02 - 1e-12, -0.06 - 1e-12, -0.02 - 1e-12])
        assert np.all(c <= [0.02 + 1e-12, 0.07 + 1e-12, 0.015 + 1e-12])
        if terminated:
            assert info["termination_reason"] == "session_end"
            break
    assert terminated and steps == 40


def test_the_reward_never_uses_the_ground_truth(monkeypatch) -> None:
    """Scaling the ground-truth effort a thousandfold leaves every reward unchanged, and
    the effort term is the observation's N_EMG entry (what a real system sees)."""
    import rehab_gym.interval as interval

    def episode() -> tuple[list[float], list[float], list[float]]:
        env = RehabCircleV1Env(**SHORT)
        obs, _ = env.reset(seed=4)
        rewards, truths, obs_n_emg = [], [], []
        for k in range(12):
            obs, r, _, _, info = env.step(np.array([0.5, -0.5, 0.2 * k % 1], np.float32))
            rewards.append(r)
            truths.append(info["effort_truth"])
            obs_n_emg.append(float(obs[NAMES.index("n_emg")]))
            assert info["reward_terms"]["n_emg_mvc"] == pytest.approx(obs_n_emg[-1], rel=1e-6)
            assert set(info["reward_terms"]) == {"n_emg_mvc", "tracking"}
        return rewards, truths, obs_n_emg

    rewards, truths, n_emg = episode()
    assert min(n_emg) > 0  # a patient's muscles always show on the armband
    original = interval.IntervalSummary.from_sums.__func__

    def scaled(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
        s = original(cls, *args, **kwargs)
        return interval.IntervalSummary(**{**s.__dict__, "effort_truth": 1000 * s.effort_truth})

    monkeypatch.setattr(interval.IntervalSummary, "from_sums", classmethod(scaled))
    rewards2, truths2, _ = episode()
    assert np.allclose(truths2, 1000 * np.asarray(truths))
    assert rewards2 == rewards


def test_reward_weights_from_a_spec_json_round_trip_take_effect() -> None:
    base = gym.make("RehabCircle-v1", **SHORT)
    spec = gym.spec("RehabCircle-v1")
    spec_json = gym.make(spec, **SHORT, reward_weights={"n_emg_mvc": 20.0}).spec.to_json()
    env = gym.make(gym.envs.registration.EnvSpec.from_json(spec_json))
    assert env.unwrapped.reward_weights.n_emg_mvc == 20.0
    a = np.zeros(3, np.float32)
    base.reset(seed=2)
    env.reset(seed=2)
    _, r0, *_, i0 = base.step(a)
    _, r1, *_, i1 = env.step(a)
    # the same session, the effort term counted twice as much
    assert i1["reward_terms"] == i0["reward_terms"]
    assert r1 - r0 == pytest.approx(-10.0 * i0["reward_terms"]["n_emg_mvc"], rel=1e-9)


@pytest.mark.parametrize(
    ("weights", "error"),
    [
        ({"range_shortfall": 1.0}, ValueError),  # v1 has no range term
        ({"n_emg_mvc": -1.0}, ValueError),
        ({"n_emg_mvc": "high"}, ValueError),
        ([("n_emg_mvc", 1.0)], TypeError),
        (3.0, TypeError),
    ],
)
def test_bad_reward_weights_are_refused_at_construction(weights, error) -> None:
    with pytest.raises(error, match="reward"):
        RehabCircleV1Env(patients="default", reward_weights=weights)


def test_a_radius_that_fits_no_circle_is_refused() -> None:
    with pytest.raises(ValueError, match="prescribed_radius"):
        RehabCircleV1Env(patients="default", prescribed_radius=0.08)


def test_action_shape_and_finiteness_are_checked() -> None:
    env = RehabCircleV1Env(**SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        env.step(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0, 0], np.float32))


@pytest.mark.parametrize("batched", [False, True])
def test_sb3_bootstraps_past_a_users_time_limit_only(batched) -> None:
    """SB3 adds an estimated future value where ``info["TimeLimit.truncated"]`` is True.
    The session's own end (its length is part of the task) and a failure must not get
    one; a ``max_episode_steps`` the user gives, shorter than the session, must. Read off
    SB3's own ``DummyVecEnv`` of ``gym.make`` environments and off the batch's adapter."""
    from stable_baselines3.common.env_util import make_vec_env

    from rehab_gym.agents.vec_env import BatchedVecEnv

    def flag_at_the_end(limit: int | None) -> tuple[int, bool]:
        kw = {"patients": "default", "session_s": 0.5}
        if batched:
            venv = BatchedVecEnv.make(RehabCircleV1Env, 1, max_episode_steps=limit, **kw)
        else:
            extra = {} if limit is None else {"max_episode_steps": limit}
            venv = make_vec_env("RehabCircle-v1", n_envs=1, env_kwargs={**kw, **extra})
        venv.reset()
        for n in range(1, 20):
            _, _, dones, infos = venv.step(np.zeros((1, 3), np.float32))
            if dones[0]:
                venv.close()
                return n, infos[0]["TimeLimit.truncated"]
        raise AssertionError("the session did not end")

    assert flag_at_the_end(None) == (5, False)  # the session's end: nothing to bootstrap
    assert flag_at_the_end(3) == (3, True)  # the user's time limit: a truncation
