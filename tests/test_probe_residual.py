"""The probe policy's opening as a residual agent's reference (``residual_center: probe``)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

from rehab_gym.agents.config import TrainConfig
from rehab_gym.agents.probe import ProbeAndVerify
from rehab_gym.agents.probe_residual import N_EXTRA, ProbeLeadIn, VecProbeLeadIn
from rehab_gym.agents.train import train
from rehab_gym.agents.trained import TrainedPolicy
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

PATIENTS = ("train-000", "train-003")
SESSION_S = 15.0  # the probe policy holds its centre after 9-12 s


def _venv():
    return DummyVecEnv(
        [lambda p=p: RehabCircleV1Env(patients=p, session_s=SESSION_S) for p in PATIENTS]
    )


def test_with_no_offset_the_sessions_are_the_probe_policys() -> None:
    """An agent whose actions are all 0 plays, session for session, what the probe
    policy plays on its own; the appended entries are the hold flag, 0 until the probe
    policy holds its final centre and 1 from then, and its action. After the hold an
    action of 1 moves by the scale from that centre (clipped to the range)."""
    venv = VecProbeLeadIn(_venv(), scale=0.5)
    venv.seed(3)
    obs = venv.reset()
    assert venv.observation_space.shape == (23 + N_EXTRA,) == obs.shape[1:]
    singles = [RehabCircleV1Env(patients=p, session_s=SESSION_S) for p in PATIENTS]
    probes = [ProbeAndVerify(e) for e in singles]
    own = [e.reset(seed=3 + i)[0] for i, e in enumerate(singles)]
    held_at = [None, None]
    for k in range(125):
        expected = [probes[i].predict(own[i])[0] for i in range(2)]
        np.testing.assert_array_equal(obs[:, -3:], np.stack(expected))
        for i in range(2):
            assert obs[i, -4] == float(probes[i].last_episode.phase == "hold")
            if obs[i, -4] and held_at[i] is None:
                held_at[i] = k
        np.testing.assert_array_equal(venv.lead_in.act(np.zeros((2, 3))), np.stack(expected))
        venv.step_async(np.zeros((2, 3), np.float32))
        obs, _, _, _ = venv.step_wait()
        own = [singles[i].step(expected[i])[0] for i in range(2)]
        np.testing.assert_array_equal(obs[:, :-N_EXTRA], np.stack(own))
    assert all(h is not None and 60 < h < 125 for h in held_at), held_at
    lead = obs[:, -3:]
    moved = venv.lead_in.act(np.array([[1.0, 0.0, -3.0], [0.2, 0.0, 0.0]]))
    np.testing.assert_allclose(moved[:, 0], np.clip(lead[:, 0] + [0.5, 0.1], -1, 1), atol=1e-6)
    np.testing.assert_allclose(moved[:, 1], lead[:, 1], atol=1e-6)
    np.testing.assert_allclose(moved[0, 2], np.clip(lead[0, 2] - 0.5, -1, 1), atol=1e-6)
    venv.close()


def test_before_the_hold_the_agents_action_is_not_used_and_bad_calls_are_refused() -> None:
    env = RehabCircleV1Env(patients="train-000", session_s=SESSION_S)
    lead = ProbeLeadIn(env)
    obs, _ = env.reset(seed=0)
    out = lead.observe(obs)
    assert out.shape == (23 + N_EXTRA,) and out[-4] == 0.0
    np.testing.assert_array_equal(lead.act(np.ones(3)), out[-3:])
    with pytest.raises(ValueError, match=r"actions of shape \(1, 3\) expected"):
        lead.act(np.ones((2, 3)))
    with pytest.raises(ValueError, match="residual scale must be a positive number"):
        ProbeLeadIn(env, scale=0.0)


def test_the_config_key_and_what_it_refuses(tmp_path) -> None:
    base = {"name": "p", "algo": "ppo", "total_timesteps": 64, "env_id": "RehabCircle-v1",
            "residual_center": "probe"}  # fmt: skip
    assert TrainConfig(**base).probe_lead_in and TrainConfig(**base).residual_center_m() is None
    with pytest.raises(ValueError, match="'probe' needs env_id RehabCircle-v1"):
        TrainConfig(**{**base, "env_id": "RehabCircle-v0"})
    with pytest.raises(ValueError, match="'probe' does not combine with a visit_summary"):
        TrainConfig(**{**base, "visit_summary": True})
    with pytest.raises(ValueError, match="'population', 'probe', a centre"):
        TrainConfig(**{**base, "residual_center": "oracle"})


def test_a_trained_agent_replays_the_opening_and_acts_as_its_model_on_the_wrappers(
    tmp_path,
) -> None:
    """Trained with ``residual_center: probe`` (and a stack of 2), the loaded agent on a
    bare env takes, step for step across an episode's end, the env actions its model
    takes through ``VecFrameStack(VecNormalize(VecProbeLeadIn(...)))``; before
    ``for_env`` it refuses to play."""
    data = {"name": "lead", "algo": "ppo", "env_id": "RehabCircle-v1", "total_timesteps": 64,
            "n_envs": 1, "eval_freq": 10_000, "checkpoint_freq": 64, "frame_stack": 2,
            "residual_center": "probe", "residual_scale": 0.5, "env": {"session_s": SESSION_S},
            "hyperparameters": {"n_steps": 32, "batch_size": 32, "n_epochs": 1}}  # fmt: skip
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(data))
    train(TrainConfig.load(path), tmp_path / "run", progress_bar=False, verbose=0)
    policy = TrainedPolicy.load("ppo", tmp_path / "run" / "model.zip")
    mine = RehabCircleV1Env(patients="validation-001", session_s=SESSION_S)
    obs, _ = mine.reset(seed=4)
    with pytest.raises(ValueError, match="opens each session with the probe policy"):
        policy.predict(obs)
    policy.for_env(mine)
    assert policy.frame_stack(23) == 2
    inner = VecProbeLeadIn(
        DummyVecEnv([lambda: RehabCircleV1Env(patients="validation-001", session_s=SESSION_S)]),
        scale=0.5,
    )
    theirs = VecNormalize.load(str(tmp_path / "run" / "model_vecnormalize.pkl"), inner)
    theirs.training, theirs.norm_reward = False, False
    theirs = VecFrameStack(theirs, 2)
    theirs.seed(4)
    stacked = theirs.reset()
    start, differ = True, 0
    for _ in range(160):  # past the hold, and into the second session
        a_mine, _ = policy.predict(obs, None, np.array([start]))
        a_model, _ = policy.model.predict(stacked, deterministic=True)
        a_env = inner.lead_in.act(a_model)
        np.testing.assert_array_equal(a_mine, a_env[0])
        differ += int(not np.allclose(a_env[0], inner.lead_in._lead[0]))
        obs, _, terminated, truncated, _ = mine.step(a_mine)
        stacked, _, _, _ = theirs.step(a_model)
        start = terminated or truncated
        if start:
            obs, _ = mine.reset()
    assert differ > 0  # after the hold the model's offsets are applied


def test_the_observation_space_the_probe_model_and_the_clip_of_large_actions() -> None:
    """The 4 entries' bounds are the flag's [0, 1] and the action's [-1, 1], and every
    observation lies in the space; a probe model passed in is the one played (here the
    committed model with another population centre, where the probe then starts); an
    agent's action beyond 1 moves by the scale only, as 1 does."""
    import copy

    from rehab_gym.agents.probe import load_probe_model

    venv = VecProbeLeadIn(_venv(), scale=0.5)
    space = venv.observation_space
    np.testing.assert_array_equal(space.low[-4:], [0, -1, -1, -1])
    np.testing.assert_array_equal(space.high[-4:], [1, 1, 1, 1])
    assert space.dtype == np.float32 and space.shape == (27,)
    venv.seed(1)
    obs = venv.reset()
    assert all(space.contains(row) for row in obs)
    for _ in range(140):
        venv.step_async(np.zeros((2, 3), np.float32))
        obs, _, _, _ = venv.step_wait()
    assert all(space.contains(row) for row in obs) and obs[:, -4].all()
    lead = obs[:, -3:]
    j = int(np.argmin(lead[0]))
    assert lead[0, j] < 0.5  # so that an unclipped 3 would move farther
    big = np.zeros((2, 3))
    big[0, j] = 3.0
    np.testing.assert_allclose(venv.lead_in.act(big)[0, j], lead[0, j] + 0.5, atol=1e-6)
    venv.close()

    model = copy.deepcopy(load_probe_model())
    model["population_center_m"] = [0.01, -0.02, 0.0]
    other = VecProbeLeadIn(_venv(), model=model)
    start = other.reset()
    amap = RehabCircleV1Env(patients="train-000", session_s=SESSION_S).action_map
    for row in start:
        np.testing.assert_allclose(amap.to_circle(row[-3:])[0], [0.01, -0.02, 0.0], atol=1e-7)
    other.close()


def test_before_any_observation_no_action_is_mapped_and_an_episode_end_keeps_its_own() -> None:
    """``act`` before ``observe`` is refused (no lead yet); a session's end hands SB3 the
    ending episode's last observation with that episode's entries (float32, as every
    observation), and the next session starts the probe afresh."""
    env = RehabCircleV1Env(patients="train-000", session_s=2.0)
    with pytest.raises(ValueError, match=r"actions of shape \(0, 0\) expected after the last"):
        ProbeLeadIn(env).act(np.zeros(3))
    venv = VecProbeLeadIn(
        DummyVecEnv([lambda: RehabCircleV1Env(patients="train-000", session_s=2.0)])
    )
    obs, steps, dones = venv.reset(), 0, [False]
    while not dones[0] and steps < 25:
        before = obs[0, -4:].copy()
        venv.step_async(np.zeros((1, 3), np.float32))
        obs, _, dones, infos = venv.step_wait()
        steps += 1
    assert steps == 20 and dones[0]
    last = infos[0]["terminal_observation"]
    assert last.dtype == np.float32 and last.shape == (27,)
    assert last[-4] == 0.0  # a 2 s session ends before the probe does
    np.testing.assert_array_equal(last[-3:], before[-3:])  # the probe's own centre
    assert obs[0, 22] == 0.0 and obs.dtype == np.float32  # the next session, at time 0
    venv.close()


def test_the_map_after_the_hold_clips_at_both_ends_of_the_range() -> None:
    """``clip(lead + scale * clip(a, -1, 1), -1, 1)`` once held, ``lead`` before, in
    float32, on a lead set by hand: with scale 2 an offset leaves the range either way."""
    env = RehabCircleV1Env(patients="train-000", session_s=2.0)
    lead = ProbeLeadIn(env, scale=2.0)
    lead._lead = np.array([[0.5, -0.5, 0.0], [0.5, -0.5, 0.0]], np.float32)
    lead._held = np.array([True, False])
    out = lead.act(np.array([[-1.0, 1.0, 0.25], [-1.0, 1.0, 0.25]]))
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, [[-1.0, 1.0, 0.5], [0.5, -0.5, 0.0]])
