"""Property-based: random and extreme action sequences never raise or produce NaN."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

ENV = RehabCircleEnv(patients="validation", session_s=2.0)
ACTIONS = arrays(
    np.float32, (20, 4), elements=st.sampled_from([-1e6, -1.0, -0.3, 0.0, 0.7, 1.0, 1e6])
)


@settings(max_examples=8, deadline=None)
@given(actions=ACTIONS, seed=st.integers(0, 2**31 - 1))
def test_whole_sessions_stay_finite(actions, seed) -> None:
    obs, _ = ENV.reset(seed=seed)
    truncated = False
    for a in actions:
        obs, reward, terminated, truncated, info = ENV.step(a)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert ENV.observation_space.contains(obs)
        assert np.isfinite(info["effort_truth"])
        assert not terminated
    assert truncated
