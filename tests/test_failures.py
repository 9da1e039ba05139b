"""Failures never pay: unreachable circles cannot be commanded, a failed step costs at
least the worst completed step for every step left, and ``terminated`` says so (the
cost already charges the future, so nothing is bootstrapped past it)."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.session import CoupledSession, UnstableSimulation
from rehab_gym.task.reward import FAILURE_TERM_FLOOR, RewardWeights


def session_return(env, action, seed: int = 0) -> tuple[float, int, dict]:  # type: ignore[no-untyped-def]
    env.reset(seed=seed)
    total, steps = 0.0, 0
    for _ in range(round(env.session_s / env.decision_s) + 1):  # a session that never ends fails
        _, r, terminated, truncated, info = env.step(np.asarray(action, np.float32))
        total += r
        steps += 1
        if terminated or truncated:
            return total, steps, info
    raise AssertionError(f"the session did not end after {steps} steps")


def test_the_constant_corner_probe_returns_no_more_than_a_session_at_the_origin(report) -> None:
    """(1, -1, 1, 1) asked for a circle beyond the device's reach; the failed step cost
    nothing and the episode ended, which paid better than any therapy."""
    env = RehabCircleEnv(patients="default")
    probe, n_probe, info = session_return(env, (1, -1, 1, 1))
    origin, n_origin, _ = session_return(env, env.action_map.circle_to_action((0, 0, 0), 0.05))
    report(f"probe (1,-1,1,1): {probe:.1f} over {n_probe} steps; origin {origin:.1f}")
    assert not info["failed"] and n_probe == n_origin == 600
    assert probe <= origin


def _fail_at(monkeypatch, step: int) -> None:  # type: ignore[no-untyped-def]
    """Make the session's ``step``-th interval (1-based) fail like a diverging physics."""
    original = CoupledSession.run_interval
    calls = {"n": 0}

    def run_interval(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == step:
            raise UnstableSimulation.near(self.time)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(CoupledSession, "run_interval", run_interval)


@pytest.mark.parametrize("env_cls", [RehabCircleEnv, RehabCircleV1Env])
def test_a_failure_costs_at_least_the_worst_step_for_every_step_left(monkeypatch, env_cls) -> None:
    env = env_cls(patients="default", session_s=3.0)
    action = np.zeros(env.action_space.shape, np.float32)
    full, _, _ = session_return(env, action)
    _fail_at(monkeypatch, 11)
    env.reset(seed=0)
    rewards = []
    for _ in range(30):  # bounded: the session has 30 decisions
        _, r, terminated, truncated, info = env.step(action)
        rewards.append(r)
        if terminated or truncated:
            break
    assert len(rewards) == 11 and terminated and not truncated
    assert info["failed"] and "UnstableSimulation" in info["termination_reason"]
    worst = -min(rewards[:10])
    left = 30 - 10  # the failed step and the 19 it cut short
    assert rewards[-1] <= -worst * left
    assert sum(rewards) <= full  # breaking the session never beats finishing it


def test_a_failure_at_the_first_step_costs_at_least_the_floor(monkeypatch) -> None:
    env = RehabCircleV1Env(patients="default", session_s=3.0)
    _fail_at(monkeypatch, 1)
    env.reset(seed=0)
    _, r, terminated, _, info = env.step(np.zeros(3, np.float32))
    w = RewardWeights()
    floor = (
        w.n_emg_mvc * FAILURE_TERM_FLOOR["n_emg_mvc"] + w.tracking * FAILURE_TERM_FLOOR["tracking"]
    )
    assert terminated and info["failed"]
    assert r <= -floor * 30
    assert np.isfinite(r)


def test_terminated_whenever_info_has_a_reason(monkeypatch) -> None:
    """A non-finite reward (here forced) ends the episode: terminated, with the reason."""
    import rehab_gym.envs.session_env as session_env

    def nan_terms(*args, **kwargs):  # type: ignore[no-untyped-def]
        return float("nan"), {"n_emg_mvc": float("nan"), "tracking": 0.0}

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    _, r, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert not terminated and "termination_reason" not in info
    monkeypatch.setattr(session_env, "reward_terms", nan_terms)
    _, r, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    assert terminated and not truncated and info["termination_reason"] == "non-finite reward"
    assert np.isfinite(r) and r < 0


def test_a_normal_end_says_session_end_and_only_the_last_step_terminates() -> None:
    env = RehabCircleEnv(patients="default", session_s=1.0)
    env.reset(seed=0)
    flags = []
    for _ in range(10):
        _, _, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        flags.append((terminated, truncated, info.get("termination_reason")))
    assert flags[:-1] == [(False, False, None)] * 9
    assert flags[-1] == (True, False, "session_end")


def test_a_patient_who_cannot_reach_the_commandable_region_is_refused() -> None:
    from dataclasses import replace

    from rehab_gym.physiology.patient import get_patient

    p = get_patient("default")
    far = replace(p, patient_id="far-away", shoulder_m=(0.0, 0.3, 0.9))
    env = RehabCircleV1Env(patients=far, session_s=1.0)
    with pytest.raises(ValueError, match="far-away: the commandable region reaches"):
        env.reset(seed=0)
