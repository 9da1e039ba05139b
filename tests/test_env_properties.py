"""Property-based: random and extreme action sequences never raise or produce NaN."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rehab_gym.envs.rehab_circle_v0 import OBS_BOUND, OBS_FIELDS, RehabCircleEnv

ENV = RehabCircleEnv(patients="validation", session_s=2.0)
ACTIONS = arrays(
    np.float32, (20, 4), elements=st.sampled_from([-1e6, -1.0, -0.3, 0.0, 0.7, 1.0, 1e6])
)
N_EMG = [name for name, _ in OBS_FIELDS].index("n_emg")


@settings(max_examples=8, deadline=None)
@given(actions=ACTIONS, seed=st.integers(0, 2**31 - 1))
def test_whole_sessions_stay_finite(actions, seed) -> None:
    obs, _ = ENV.reset(seed=seed)
    w = ENV.reward_weights
    last = len(actions) - 1
    for i, a in enumerate(actions):
        obs, reward, terminated, truncated, info = ENV.step(a)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert ENV.observation_space.contains(obs)
        # the interval's own figures, before the observation replaces NaN by 0 and clips
        terms = info["reward_terms"]
        raw = [info["effort_truth"], info["n_emg_mvc"], info["tracking_rmse_mm"], *terms.values()]
        assert np.all(np.isfinite(raw)), info
        # the patient works at every step, and the observation shows its N_EMG as measured
        assert info["n_emg_mvc"] > 0 and info["effort_truth"] > 0
        assert obs[N_EMG] == pytest.approx(min(info["n_emg_mvc"], OBS_BOUND), rel=1e-6)
        # the reward is the step's terms (not a failure's replacement)
        assert reward == pytest.approx(-sum(getattr(w, k) * v for k, v in terms.items()))
        assert not truncated and not info.get("failed", False)
        # the session runs its full length: it terminates at the last step only
        assert terminated == (i == last), info.get("termination_reason")
