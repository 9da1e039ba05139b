"""The evaluator's arithmetic on a scripted environment, where every metric is known.

A fake environment hands out chosen ``info`` values decision by decision; the metrics
of :func:`run_episode` are then the plain means, sums and maxima of those values, worked
out here from the script, and :func:`paired_differences` is checked at its edges.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from rehab_gym.agents.evaluate import paired_differences, run_episode

DT = 0.25
#: per decision: effort, N_EMG, tracking RMSE, radius, outside fraction, peak force,
#: saturated fraction, reward, centre, per-axis RMSE
SCRIPT = [
    (0.02, 0.10, 3.0, 0.05, 0.0, 4.0, 0.0, -1.0, (0.0, 0.0, 0.0), (1.0, 2.0, 2.0)),
    (0.04, 0.30, 4.0, 0.04, 0.5, 7.5, 1.0, -2.5, (0.01, 0.0, 0.0), (3.0, 0.0, 4.0)),
    (0.03, 0.20, 0.0, 0.03, 1.0, 6.0, 0.5, -0.5, (0.01, -0.02, 0.005), (0.0, 1.0, 0.0)),
]


class _ScriptedEnv:
    """Three decisions of scripted ``info``; records the seed and the actions."""

    def __init__(self, extra=None, last=None) -> None:  # type: ignore[no-untyped-def]
        self.unwrapped = SimpleNamespace(decision_s=DT)
        self.extra, self.last = extra or [{}, {}, {}], last or {}
        self.seeds: list = []
        self.actions: list = []

    def reset(self, seed=None):  # type: ignore[no-untyped-def]
        self.seeds.append(seed)
        self.k = 0
        return np.array([0.0]), {}

    def step(self, action):  # type: ignore[no-untyped-def]
        self.actions.append(action)
        e, n, rmse, r, out, f, sat, rew, c, xyz = SCRIPT[self.k]
        self.k += 1
        info = {
            "session_time_s": self.k * DT, "effort_truth": e, "n_emg_mvc": n,
            "tracking_rmse_mm": rmse, "radius_m": r, "outside_box_fraction": out,
            "peak_force_n": f, "saturation_fraction": sat, "center_m": c,
            "tracking_rmse_xyz_mm": xyz, "patient": "p-7", **self.extra[self.k - 1],
        }  # fmt: skip
        done = self.k == len(SCRIPT)
        if done:
            info.update(self.last)
        return np.array([float(self.k)]), rew, False, done, info


class _Recorder:
    """A policy that records what ``predict`` is handed and answers with the step."""

    def __init__(self) -> None:
        self.calls: list = []

    def predict(self, obs, state=None, episode_start=None, deterministic=False):  # type: ignore[no-untyped-def]
        self.calls.append((obs.copy(), state, episode_start.copy(), deterministic))
        return np.array([10.0 + float(obs[0])]), f"state-{len(self.calls)}"


def test_the_metrics_are_the_scripts_means_sums_and_maxima() -> None:
    env, policy = _ScriptedEnv(last={"termination_reason": "session_end"}), _Recorder()
    m, series = run_episode(env, policy, seed=11, name="scripted", series=True)
    assert env.seeds == [11]
    assert (m.policy, m.patient, m.seed) == ("scripted", "p-7", 11)
    assert m.effort_truth == pytest.approx(0.03, rel=1e-12)
    assert m.n_emg_mvc == pytest.approx(0.2, rel=1e-12)
    assert m.tracking_rmse_mm == pytest.approx(math.sqrt(25.0 / 3), rel=1e-12)  # (9+16+0)/3
    np.testing.assert_allclose(
        m.tracking_rmse_xyz_mm, np.sqrt([10.0 / 3, 5.0 / 3, 20.0 / 3]), rtol=1e-12
    )
    assert m.radius_m == pytest.approx(0.04, rel=1e-12) and m.final_radius_m == 0.03
    assert m.final_center_m == (0.01, -0.02, 0.005)
    assert m.time_outside_box_s == pytest.approx(1.5 * DT, rel=1e-12)
    assert m.peak_force_n == 7.5
    assert m.saturation_s == pytest.approx(1.5 * DT, rel=1e-12)
    assert m.episode_return == pytest.approx(-4.0, rel=1e-12)
    assert m.session_s == pytest.approx(3 * DT)
    assert m.failed is False and m.termination_reason == "session_end" and m.faults is None
    assert isinstance(m.tracking_rmse_xyz_mm, tuple) and isinstance(m.final_center_m, tuple)
    # the series: one row per decision, in order
    np.testing.assert_array_equal(series["effort_truth"], [0.02, 0.04, 0.03])
    np.testing.assert_array_equal(series["time"], [0.25, 0.5, 0.75])
    np.testing.assert_array_equal(series["reward"], [-1.0, -2.5, -0.5])
    assert series["center"].shape == (3, 3) and series["tracking_xyz"].shape == (3, 3)
    for key in ("n_emg", "tracking", "radius", "outside", "force", "sat"):
        assert len(series[key]) == 3, key
    d = m.to_dict()
    assert d["final_center_m"] == [0.01, -0.02, 0.005]
    assert d["tracking_rmse_xyz_mm"] == list(m.tracking_rmse_xyz_mm)
    assert d["effort_truth"] == m.effort_truth and d["policy"] == "scripted"


def test_the_policy_gets_each_observation_with_its_state_and_one_episode_start() -> None:
    env, policy = _ScriptedEnv(), _Recorder()
    _, series = run_episode(env, policy, seed=0)
    assert series == {}  # no series unless asked
    assert [float(c[0][0]) for c in policy.calls] == [0.0, 1.0, 2.0]
    assert [c[1] for c in policy.calls] == [None, "state-1", "state-2"]
    assert [c[2].tolist() for c in policy.calls] == [[True], [False], [False]]
    assert all(c[3] is True for c in policy.calls)  # deterministic
    assert [float(a[0]) for a in env.actions] == [10.0, 11.0, 12.0]


def test_a_policy_is_named_by_its_name_or_its_class() -> None:
    assert run_episode(_ScriptedEnv(), _Recorder(), 0)[0].policy == "_Recorder"
    named = _Recorder()
    named.name = "Named"  # type: ignore[attr-defined]
    assert run_episode(_ScriptedEnv(), named, 0)[0].policy == "Named"
    assert run_episode(_ScriptedEnv(), named, 0, name="given")[0].policy == "given"


def test_faults_are_summed_over_the_session_and_a_failure_is_kept() -> None:
    extra = [
        {"faults": {"packets_lost": 2, "stuck": 1}},
        {},
        {"faults": {"packets_lost": 3, "dropouts": np.int64(4)}},
    ]
    env = _ScriptedEnv(extra=extra, last={"failed": True, "termination_reason": "physics"})
    m, _ = run_episode(env, _Recorder(), 0)
    assert m.faults == {"packets_lost": 5, "stuck": 1, "dropouts": 4}
    assert all(type(v) is int for v in m.faults.values())
    assert m.failed is True and m.termination_reason == "physics"
    m, _ = run_episode(_ScriptedEnv(), _Recorder(), 0)
    assert m.termination_reason == "" and m.failed is False
    m, _ = run_episode(_ScriptedEnv(extra=[{"faults": {}}, {}, {}]), _Recorder(), 0)
    assert m.faults == {}  # faults on, none drawn: an empty count, not None


def test_a_paired_difference_needs_two_pairs_for_an_interval_and_skips_missing_values() -> None:
    ref = [{"patient": "a", "seed": 0, "x": 1.0}, {"patient": "b", "seed": 1, "x": None}]
    one = paired_differences([{"patient": "a", "seed": 0, "x": 3.0}], ref, "x")
    assert (one.metric, one.mean, one.n) == ("x", 2.0, 1)
    assert math.isnan(one.ci_low) and math.isnan(one.ci_high)
    none = paired_differences([{"patient": "a", "seed": 1, "x": 3.0}], ref, "x")  # other seed
    assert none.n == 0 and math.isnan(none.mean) and math.isnan(none.ci_low)
    # a missing value on either side is not a pair
    rows = [{"patient": "a", "seed": 0, "x": None}, {"patient": "b", "seed": 1, "x": 5.0}]
    assert paired_differences(rows, ref, "x").n == 0
    two = paired_differences(
        [{"patient": "a", "seed": 0, "x": 3.0}, {"patient": "c", "seed": 2, "x": 2.0}],
        [*ref, {"patient": "c", "seed": 2, "x": 2.0}],
        "x",
    )
    # differences 2 and 0: mean 1, sd sqrt(2), t(0.975, 1) = 12.706 (tables)
    half = 12.7062047 * math.sqrt(2.0) / math.sqrt(2.0)
    assert two.n == 2 and two.mean == 1.0
    assert (two.ci_low, two.ci_high) == pytest.approx((1.0 - half, 1.0 + half), rel=1e-7)


def test_no_numpy_warning_when_too_few_pairs_for_an_interval() -> None:
    import warnings

    ref = [{"patient": "a", "seed": 0, "x": 1.0}]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paired_differences([{"patient": "a", "seed": 0, "x": 3.0}], ref, "x")  # one pair
        paired_differences([{"patient": "b", "seed": 0, "x": 3.0}], ref, "x")  # none
