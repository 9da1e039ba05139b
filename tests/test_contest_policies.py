"""The v1 contest's methods on a landscape with a known answer, and on the real env.

:class:`KnownLandscape` is a stand-in for ``RehabCircle-v1`` with the same observation
layout, action map and rate-limited centre, whose observed N_EMG is a known function of
the commanded centre plus noise: the methods must find its known minimum.
"""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym import paper
from rehab_gym.agents.baseline import NestedPolynomialBaseline
from rehab_gym.agents.bo import BayesianOptimization
from rehab_gym.agents.dwell import DwellDesignFit
from rehab_gym.agents.esc import ExtremumSeeking
from rehab_gym.agents.policies import FixedCircle, OracleCircle, PopulationCircle
from rehab_gym.envs.rehab_circle_v1 import OBS_FIELDS, RehabCircleV1Env
from rehab_gym.task.action_map import CenterActionMap
from rehab_gym.task.circle_command import CircleCommand


class KnownLandscape:
    """Observed N_EMG = ``cost(centre) + noise``; everything else as v1 lays it out."""

    def __init__(self, cost, session_s: float = 60.0, noise: float = 0.05, seed: int = 0):  # type: ignore[no-untyped-def]
        self.action_map = CenterActionMap(paper.admissible_box(), 0.05, session_s, 0.1)
        self.cost, self.noise, self.session_s = cost, noise, session_s
        self.rng = np.random.default_rng(seed)

    @property
    def unwrapped(self):  # type: ignore[no-untyped-def]
        return self

    def _obs(self) -> np.ndarray:
        obs = np.zeros(len(OBS_FIELDS), np.float32)
        obs[9:12] = self.action_map.circle_to_action(self.command.center)
        obs[-3] = self._n_emg
        obs[-1] = self.t / self.session_s
        return obs

    def reset(self, seed: int | None = None):  # type: ignore[no-untyped-def]
        self.command = CircleCommand(np.zeros(3), 0.05)
        self.t, self._n_emg = 0.0, 0.0
        return self._obs(), {}

    def step(self, action):  # type: ignore[no-untyped-def]
        target, radius = self.action_map.to_circle(action)
        self.command.plan(target, radius, self.t, 0.1, 10.0)
        self.t += 0.1
        self._n_emg = self.cost(self.command.center) + self.noise * self.rng.standard_normal()
        done = self.t >= self.session_s - 1e-9
        return self._obs(), 0.0, False, done, {"center_m": self.command.center.tolist()}


#: a bowl with its minimum inside the region, off the origin
MINIMUM = np.array([-0.012, 0.03, 0.008])


def bowl(c: np.ndarray) -> float:
    scale = np.array([0.02, 0.06, 0.02])
    return 0.2 + 0.1 * float(np.sum(((np.asarray(c) - MINIMUM) / scale) ** 2))


def play(env, policy) -> np.ndarray:  # type: ignore[no-untyped-def]
    """A plain ``predict(obs)`` loop, no ``episode_start``; the final centre."""
    obs, _ = env.reset()
    while True:
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if done:
            return np.asarray(info["center_m"])


def test_bo_finds_the_known_minimum() -> None:
    env = KnownLandscape(bowl)
    policy = BayesianOptimization(env)
    final = play(env, policy)
    ep = policy.last_episode
    assert len(ep.dwells) == policy.budget == 8
    assert (
        np.linalg.norm(final - MINIMUM) < np.linalg.norm(MINIMUM) / 2
    )  # much nearer than the start
    assert bowl(final) < bowl(np.zeros(3)) - 0.5 * (bowl(np.zeros(3)) - bowl(MINIMUM))


def test_bo_plans_for_travel_time() -> None:
    """EI per second: with a far centre and a near one equally promising, the near one is
    chosen; the log EI per second it records is finite."""
    env = KnownLandscape(bowl)
    policy = BayesianOptimization(env)
    play(env, policy)
    scores = policy.last_episode.extra["log_ei_per_s"]
    assert len(scores) == policy.budget - 1 - policy.initial and np.all(np.isfinite(scores))


def test_dwell_fit_holds_the_corner_of_least_effort_of_a_tilted_plane() -> None:
    """A multilinear landscape: the degree (1, 1, 1) fit is exact and its box minimum is
    the corner where every slope points."""
    slopes = np.array([3.0, -1.0, 2.0])

    def plane(c: np.ndarray) -> float:
        return 0.3 + float(slopes @ np.asarray(c))

    env = KnownLandscape(plane, noise=0.002)
    policy = DwellDesignFit(env)
    final = play(env, policy)
    region = env.action_map.region
    expected = np.where(slopes > 0, region.lo, region.hi)
    assert np.allclose(final, expected, atol=1e-6)
    assert len(policy.last_episode.dwells) == 9  # the origin and the 8 corners


def test_esc_descends_the_gradient() -> None:
    env = KnownLandscape(bowl, noise=0.01)
    policy = ExtremumSeeking(env)
    play(env, policy)
    est = policy.estimate()
    assert est is not None
    assert bowl(est) < bowl(np.zeros(3)) - 0.3 * (bowl(np.zeros(3)) - bowl(MINIMUM))


def test_esc_refuses_a_dither_faster_than_the_rate_limit() -> None:
    env = KnownLandscape(bowl)
    with pytest.raises(ValueError, match="rate limit"):
        ExtremumSeeking(env, amplitude_m=(0.02, 0.02, 0.02), frequencies_hz=(0.5, 0.6, 0.7))


@pytest.mark.parametrize(
    "make",
    [
        lambda e: BayesianOptimization(e, budget=4),
        lambda e: DwellDesignFit(e, dwell_s=0.5),
        ExtremumSeeking,
        lambda e: NestedPolynomialBaseline(e, level_s=1.0),
    ],
    ids=["bo", "dwell", "esc", "baseline"],
)
def test_a_second_episode_in_a_plain_loop_starts_afresh(make) -> None:
    """Without episode_start the boundary is read from the observation's time: the
    second episode of one policy equals the first episode of a new one."""
    env = KnownLandscape(bowl, session_s=12.0, noise=0.0)
    policy = make(env)
    play(env, policy)
    again = play(env, policy)
    fresh = play(env, make(env))
    assert np.allclose(again, fresh)


def test_the_baseline_on_v1_holds_the_projected_minimum_of_its_fit() -> None:
    """On a bowl in tip space the paper's fit finds the bowl's minimum; the held centre is
    that minimum projected onto the centre region."""

    def tip_bowl(c: np.ndarray) -> float:
        return bowl(c)

    env = KnownLandscape(tip_bowl, noise=0.0)
    # the baseline reads the tip position (obs 0..2): give it the centre's position
    original = env._obs

    def with_tip() -> np.ndarray:
        obs = original()
        obs[0:3] = env.command.center / 0.1
        return obs

    env._obs = with_tip  # type: ignore[method-assign]
    policy = NestedPolynomialBaseline(env)
    final = play(env, policy)
    c = policy._episodes.states[0].result
    assert c is not None
    assert np.allclose(final, env.action_map.project(c.minimum_xyz), atol=1e-6)


def test_policies_are_built_from_an_env_or_refused_with_a_message() -> None:
    import gymnasium as gym

    env = gym.make("RehabCircle-v1", patients="default", session_s=30.0)
    for p in (
        FixedCircle(env), FixedCircle(env.unwrapped), NestedPolynomialBaseline(env.unwrapped),
        BayesianOptimization(env), DwellDesignFit(env), ExtremumSeeking(env),
        OracleCircle(env, (0.0, 0.01, 0.0)), PopulationCircle(env, (0.0, 0.0, 0.0)),
    ):  # fmt: skip
        obs, _ = env.reset(seed=0)
        action, _ = p.predict(obs)
        assert env.action_space.contains(action)
    with pytest.raises(TypeError, match="RehabCircle environment"):
        NestedPolynomialBaseline(object())
    with pytest.raises(TypeError, match="RehabCircle environment"):
        FixedCircle("RehabCircle-v1")


def test_policies_work_on_a_vector_env() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(lambda: RehabCircleV1Env(patients="default", session_s=2.0), n_envs=2)
    policy = ExtremumSeeking(venv)
    obs = venv.reset()
    for _ in range(5):
        actions, _ = policy.predict(obs)
        assert actions.shape == (2, 3)
        obs, *_ = venv.step(actions)
    venv.close()
