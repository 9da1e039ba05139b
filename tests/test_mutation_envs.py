"""The environments' checks and bookkeeping against known answers (written against the
mutants mutation testing left alive, see docs/mutation.md). Reach is checked on toy
kinematics whose distances are known; the argument checks build environments only."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.envs.session_env import (
    MASK_FIELDS,
    REACH_SLACK_M,
    observation_fields,
    reach_problem,
)
from rehab_gym.geometry import Box
from rehab_gym.session import UnstableSimulation

#: a unit cube's far corner is sqrt(3) from a shoulder at its near corner
CUBE = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
FAR = float(np.sqrt(3.0))


def _device(reach: float, shoulder=(0.0, 0.0, 0.0)):  # type: ignore[no-untyped-def]
    return SimpleNamespace(shoulder=np.array(shoulder), l1=reach / 2, l2=reach / 2)


def _arm(upper: float, lower: float, shoulder=(0.0, 0.0, 0.0)):  # type: ignore[no-untyped-def]
    return SimpleNamespace(shoulder=shoulder, upper=upper, lower=lower)


def test_the_device_reaches_the_box_with_the_slack_to_spare() -> None:
    assert reach_problem(CUBE, _device(FAR + REACH_SLACK_M + 1e-9), None) is None
    problem = reach_problem(CUBE, _device(FAR + REACH_SLACK_M - 1e-6), None)
    assert problem == (
        "the commandable region reaches 1.732 m from the device's shoulder, beyond its "
        "1.737 m links"
    )
    # the farthest corner counts, wherever the shoulder is
    problem = reach_problem(CUBE, _device(1.8, shoulder=(1.0, 1.0, 1.0)), None)
    assert problem is None
    problem = reach_problem(CUBE, _device(1.7, shoulder=(1.0, 1.0, 1.0)), None)
    assert problem is not None and "1.732 m from the device's shoulder" in problem


def test_the_arm_reaches_the_box_from_outside_it() -> None:
    device = _device(10.0)
    shoulder = (-0.5, 0.5, 0.5)  # 0.5 from the box, its far corners sqrt(2.5) away
    far = float(np.sqrt(1.5**2 + 0.5))
    assert (
        reach_problem(CUBE, device, _arm(1.0, far - 1.0 + REACH_SLACK_M + 1e-9, shoulder)) is None
    )
    problem = reach_problem(CUBE, device, _arm(1.0, far - 1.0 + REACH_SLACK_M - 1e-6, shoulder))
    assert problem == (
        f"the commandable region reaches {far:.3f} m from the patient's shoulder, "
        f"beyond the arm's {far + REACH_SLACK_M - 1e-6:.3f} m"
    )
    # the shell's hole, |upper - lower| + slack, must miss the box (0.5 away)
    assert reach_problem(CUBE, device, _arm(2.0, 1.6, shoulder)) is None  # 0.4 + 0.005
    problem = reach_problem(CUBE, device, _arm(2.0, 1.503, shoulder))  # 0.497 + 0.005
    assert problem == "the commandable region comes within 0.500 m of the patient's shoulder"
    problem = reach_problem(CUBE, device, _arm(2.2, 1.6, shoulder))  # 0.6 + 0.005
    assert problem == "the commandable region comes within 0.500 m of the patient's shoulder"
    # the hole counts whichever segment is the longer
    problem = reach_problem(CUBE, device, _arm(1.6, 2.2, shoulder))
    assert problem == "the commandable region comes within 0.500 m of the patient's shoulder"
    # a device that cannot reach is reported first
    problem = reach_problem(CUBE, _device(1.0), _arm(2.2, 1.6, shoulder))
    assert problem is not None and "device's shoulder" in problem


def test_observation_layout() -> None:
    names = [n for n, _ in observation_fields(("circle_x", "circle_r"))]
    assert names == [
        "tip_x", "tip_y", "tip_z", "tip_vx", "tip_vy", "tip_vz",
        "target_x", "target_y", "target_z", "circle_x", "circle_r",
        *(f"emg_{c}" for c in range(8)), "n_emg", "n_emg_session_mean", "time",
    ]  # fmt: skip
    scales = dict(observation_fields(("circle_x",)))
    assert scales["tip_x"] == scales["target_z"] == 0.1
    assert scales["tip_vy"] == scales["circle_x"] == scales["emg_7"] == scales["time"] == 1.0


@pytest.mark.parametrize(
    "name",
    ["session_s", "decision_s", "omega", "prescribed_radius", "max_center_speed", "ts_samples"],
)
@pytest.mark.parametrize("bad", [0, -0.1, float("nan"), float("inf"), True, "1"])
def test_every_positive_argument_is_checked_by_name(name, bad) -> None:
    with pytest.raises(ValueError, match=f"^{name} must be a positive number, got "):
        RehabCircleV1Env(patients="default", **{name: bad})


@pytest.mark.parametrize("env_class", [RehabCircleV1Env, RehabCircleEnv])
def test_a_kernel_time_constant_too_short_for_floating_point_is_refused(env_class) -> None:
    # 0.002 samples used to pass the check and fail at the first step, dividing by an
    # MVC reference whose squares had underflowed to 0
    for ts in (0.002, 0.0999):
        with pytest.raises(ValueError, match=f"^ts_samples must be at least 0.1 samples, got {ts}"):
            env_class(patients="default", ts_samples=ts)
    env = env_class(patients="default", session_s=0.2, ts_samples=0.1)
    env.reset(seed=0)
    obs, reward, *_, info = env.step(np.zeros(env.action_space.shape))
    assert np.all(np.isfinite(obs)) and math.isfinite(reward)
    assert info["n_emg_mvc"] > 0 and env._mvc_norm > 0  # the EMG is seen, not lost


@pytest.mark.parametrize("name", ["min_radius", "max_radius", "max_radius_rate"])
@pytest.mark.parametrize("bad", [0, -0.1, True])
def test_v0s_radius_arguments_are_checked_by_name(name, bad) -> None:
    with pytest.raises(ValueError, match=f"^{name} must be a positive number, got {bad!r}"):
        RehabCircleEnv(patients="default", **{name: bad})


def test_decision_and_session_lengths() -> None:
    env = RehabCircleV1Env(patients="default", session_s=1.0, decision_s=0.025)
    assert env.ticks_per_decision == 5 and env.max_decisions == 40
    env = RehabCircleV1Env(patients="default", session_s=1.01, decision_s=0.1)
    assert env.max_decisions == 11  # a last, shorter decision
    env = RehabCircleV1Env(patients="default", session_s=0.1, decision_s=0.1)
    assert env.max_decisions == 1  # decision_s may equal session_s
    with pytest.raises(ValueError, match=r"decision_s 0\.2 exceeds session_s 0\.1"):
        RehabCircleV1Env(patients="default", session_s=0.1, decision_s=0.2)
    with pytest.raises(
        ValueError, match=r"decision_s must be a positive multiple of 0\.005 s, got 0\.0125"
    ):
        RehabCircleV1Env(patients="default", decision_s=0.0125)
    RehabCircleV1Env(patients="default", decision_s=0.3)  # 0.3 / 0.005 = 59.99999999999999


def test_the_prescription_must_lie_between_the_radii() -> None:
    RehabCircleEnv(patients="default", min_radius=0.05, prescribed_radius=0.05, max_radius=0.05)
    with pytest.raises(
        ValueError, match=r"must lie in \[min_radius, max_radius\] = \[0.06, 0.07\]"
    ):
        RehabCircleEnv(patients="default", min_radius=0.06)
    with pytest.raises(ValueError, match=r"= \[0.01, 0.04\]"):
        RehabCircleEnv(patients="default", max_radius=0.04)


def test_render_modes() -> None:
    assert RehabCircleV1Env(patients="default", render_mode="rgb_array").render_mode == "rgb_array"
    with pytest.raises(ValueError, match="render_mode must be None or 'rgb_array', got 'human'"):
        RehabCircleV1Env(patients="default", render_mode="human")
    env = RehabCircleV1Env(patients="default")
    env.reset(seed=0)
    assert env.render() is None  # no render mode: no frame


def test_step_before_reset_is_refused() -> None:
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        RehabCircleV1Env(patients="default").step(np.zeros(3, np.float32))


def test_each_observation_entry_is_its_documented_quantity_in_its_unit() -> None:
    """The docstring's table, read against the session itself: positions in units of
    0.1 m, velocities in m/s, N_EMG in MVC fractions (the interval's, and the session's
    running mean of the rewards' own term), time as a fraction of the session."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(session_s=5.0)
    env.reset(seed=2)
    n_emg = []
    for a in ([0.3, -0.5, 0.2], [0.3, -0.5, 0.2], [-0.4, 0.6, 0.0]):
        obs, _, _, _, info = env.step(np.array(a, dtype=np.float32))
        n_emg.append(info["n_emg_mvc"])
    dev = env.session.device
    np.testing.assert_allclose(obs[0:3] * 0.1, dev.tip_position, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(obs[3:6], dev.tip_velocity, rtol=1e-6, atol=1e-7)
    assert obs[20] == pytest.approx(n_emg[-1], rel=1e-6)
    assert obs[21] == pytest.approx(np.mean(n_emg), rel=1e-6)
    assert obs[22] == pytest.approx(info["session_time_s"] / 5.0, rel=1e-6)
    assert info["session_time_s"] == pytest.approx(0.3, abs=1e-9)
    env.close()


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_the_action_map_carries_the_envs_own_settings(version) -> None:
    """Policies read the session's timing and the prescription from ``env.action_map``
    (the baseline's assessment, the dwell schedules): it must hold the env's values, not
    the defaults. The default env runs the compiled loop."""
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    cls = RehabCircleEnv if version == "v0" else RehabCircleV1Env
    kw = {"session_s": 7.0, "decision_s": 0.05, "max_center_speed": 0.015}
    env = cls(patients="default", prescribed_radius=0.045, **kw)
    amap = env.action_map
    assert (amap.session_s, amap.decision_s, amap.max_center_speed) == (7.0, 0.05, 0.015)
    assert amap.prescribed_radius == 0.045
    if version == "v0":
        assert (amap.min_radius, amap.max_radius) == (0.01, 0.07)
    assert cls(patients="default").compiled is True
    env.close()


def test_the_observed_target_lies_on_the_commanded_circle() -> None:
    """Entries 6-8 are the controller's last target in units of 0.1 m: a point of the
    commanded circle (in its x-z plane, at its height), whatever the scale of the
    other entries. Checked against the command, which the observation does not read."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(session_s=5.0)
    env.reset(seed=2)
    for a in ([0.3, -0.5, 0.2], [0.3, -0.5, 0.2], [-0.4, 0.6, 0.0]):
        obs, *_ = env.step(np.array(a, dtype=np.float32))
    target = obs[6:9].astype(float) * 0.1
    center, radius = env.command.center, env.command.radius
    assert abs(np.hypot(*(target - center)[[0, 2]]) - radius) < 1e-4  # within 0.1 mm
    assert abs(target[1] - center[1]) < 1e-4
    env.close()


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_the_faults_argument_reaches_the_session(version) -> None:
    """With faults on, both versions carry the 9-entry validity mask before the last
    three observation entries (the faults' own tests run on v1)."""
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    cls = RehabCircleEnv if version == "v0" else RehabCircleV1Env
    plain, faulty = cls(patients="default"), cls(patients="default", faults="mild")
    assert plain.faults is None and faulty.faults is not None
    assert faulty.observation_space.shape == (plain.observation_space.shape[0] + 9,)
    assert faulty.obs_fields[-12:-3] == MASK_FIELDS


def _raise_in_every_interval(env) -> None:  # type: ignore[no-untyped-def]
    """The session's interval raises as a diverging simulation does (it runs no tick)."""

    def fail(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise UnstableSimulation.near(env.session.time)

    env.session.run_interval = fail


def _quiet_failure(env, kind: str):  # type: ignore[no-untyped-def]
    """The session's own interval, but reporting a failure without raising: a state left
    non-finite, or one of MuJoCo's instability warnings counted (the real session raises
    in both cases; the env must end the episode on the report alone)."""
    import dataclasses

    import mujoco

    run = env.session.run_interval

    def run_interval(*args, **kwargs):  # type: ignore[no-untyped-def]
        summary = run(*args, **kwargs)
        if kind == "non_finite":
            return dataclasses.replace(summary, finite_state=False)
        env.session.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1
        return summary

    env.session.run_interval = run_interval


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("non_finite", "physics diverged (non-finite state)"),
        ("warning", "MuJoCo warning mjWARN_BADQACC: the simulation became unstable"),
    ],
)
def test_a_failure_the_interval_reports_without_raising_ends_the_session(kind, reason) -> None:  # type: ignore[no-untyped-def]
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    action = np.zeros(3, np.float32)
    _, r0, terminated, _, info = env.step(action)
    assert not terminated and not info["failed"]
    _quiet_failure(env, kind)
    _, r, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and info["failed"]
    assert info["termination_reason"] == reason
    assert r <= 9 * r0  # charged for itself and the 8 steps it cut short
    env.close()


def test_one_warning_is_enough_and_it_is_named() -> None:
    """The count that ends the session is any warning (not two), and the warning named
    is the one that fired (not the first of the list)."""
    import mujoco

    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    run = env.session.run_interval

    def one_badctrl(*args, **kwargs):  # type: ignore[no-untyped-def]
        summary = run(*args, **kwargs)
        env.session.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number = 1
        return summary

    env.session.run_interval = one_badctrl
    _, _, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert terminated
    assert (
        info["termination_reason"]
        == "MuJoCo warning mjWARN_BADCTRL: the simulation became unstable"
    )
    env.close()


def test_a_failure_in_the_last_interval_keeps_its_reason() -> None:
    """The session's end does not overwrite why its last interval failed."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    action = np.zeros(3, np.float32)
    for _ in range(9):
        _, _, terminated, _, info = env.step(action)
        assert not terminated
    _quiet_failure(env, "non_finite")
    _, _, terminated, _, info = env.step(action)
    assert info["session_time_s"] == pytest.approx(1.0)
    assert terminated and info["termination_reason"] == "physics diverged (non-finite state)"
    env.close()


def test_the_observed_channels_and_n_emg_are_one_calibration() -> None:
    """Entries 12-19 are the interval's mean channels in fractions of their MVC
    amplitudes, entry 20 its mean N_EMG (the per-sample norm over the MVC amplitudes'
    norm). The channels scaled back by the calibration give the norm of the mean, which
    is at most the mean of the norms (Jensen) and, over one 0.1 s interval, close to it."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.5, -0.3, 0.2], np.float32))
    channels = obs[12:20].astype(float)
    assert channels.min() > 0.0
    mvc = env._mvc  # the armband's MVC amplitudes through the kernel
    norm_of_mean = np.linalg.norm(channels * mvc) / np.linalg.norm(mvc)
    assert 0.98 * obs[20] <= norm_of_mean <= obs[20] * (1 + 1e-6)
    env.close()


def test_a_failure_is_charged_the_worst_step_for_each_step_it_cut_short(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Failing at decision 3 of 10 costs max(worst step, floor) for it and the 7 after
    it: exactly, with a worst step (made costly here) above the floor."""
    import rehab_gym.envs.session_env as module
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
    from rehab_gym.task.reward import FAILURE_TERM_FLOOR, RewardWeights

    real = module.reward_terms
    costly = {"step": 0}

    def reward_terms(*args, **kwargs):  # type: ignore[no-untyped-def]
        reward, terms = real(*args, **kwargs)
        costly["step"] += 1
        return (reward * 100.0 if costly["step"] == 2 else reward), terms

    monkeypatch.setattr(module, "reward_terms", reward_terms)
    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    action = np.zeros(3, np.float32)
    rewards = [env.step(action)[1] for _ in range(2)]
    w = RewardWeights()
    floor = (
        w.n_emg_mvc * FAILURE_TERM_FLOOR["n_emg_mvc"] + w.tracking * FAILURE_TERM_FLOOR["tracking"]
    )
    worst = -min(rewards)
    assert worst > floor  # the costly step is the one charged
    _quiet_failure(env, "non_finite")
    _, r, terminated, _, info = env.step(action)
    assert terminated and info["failed"]
    assert r == pytest.approx(-worst * 8, rel=1e-12)  # decisions 3..10
    env.close()


def test_after_a_failed_interval_the_observed_velocity_is_the_devices() -> None:
    """A failed interval has no summary of its own (it ran no step): the velocity then
    comes from the device, not from the empty summary's zeros."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.array([0.5, 0.2, -0.3], np.float32))

    _raise_in_every_interval(env)
    obs, _, terminated, _, info = env.step(np.zeros(3, np.float32))
    assert terminated and info["failed"]
    velocity = env.session.device.tip_velocity
    assert np.abs(velocity).max() > 0.05  # moving: zeros would be wrong
    np.testing.assert_allclose(obs[3:6], velocity, rtol=1e-6)
    env.close()


def test_with_faults_on_a_failed_interval_lost_nothing_and_steps_past_the_plan_work() -> None:
    """The validity mask tells which readings of the interval were lost; a failed
    interval ran no tick, so none was, whatever the plan had for it. Past the plan's end
    (stepping on after the session's end) nothing fails either."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=1.0, faults="severe")
    env.reset(seed=1)
    assert len(env._fault_plan.tip_ok) == 10
    for _ in range(11):  # the 11th decision lies past the 10-decision plan
        *_, info = env.step(np.zeros(3, np.float32))
    assert info["faults"]["tip_dropout"] is False

    env.reset(seed=1)
    ticks = env.ticks_per_decision
    faulty = [
        k for k in range(10) if not env._fault_plan.interval(ticks * k, ticks).channel_valid().all()
    ]
    assert faulty  # this seed's plan faults a channel in some interval
    for _ in range(faulty[0]):
        env.step(np.zeros(3, np.float32))

    _raise_in_every_interval(env)  # the faulty interval fails: its mask still says valid
    obs, *_, info = env.step(np.zeros(3, np.float32))
    assert info["failed"]
    np.testing.assert_array_equal(obs[-12:-4], np.ones(8, np.float32))
    env.close()


def test_info_names_the_patient_of_the_session() -> None:
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="train", session_s=1.0)
    env.reset(seed=0, options={"patient": "train-003"})
    *_, info = env.step(np.zeros(3, np.float32))
    assert info["patient"] == "train-003"
    env.close()


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_a_session_starts_at_rest_on_the_circle_at_phase_zero(version) -> None:  # type: ignore[no-untyped-def]
    """The circle x = c + r (sin wt, 0, cos wt) at t = 0 is c + (0, 0, r) with c the
    origin: the hand starts there, the target shown is that point, and nothing has been
    measured yet (N_EMG of the interval and of the session 0)."""
    env = (RehabCircleEnv if version == "v0" else RehabCircleV1Env)(patients="default")
    obs, _ = env.reset(seed=0)
    start = np.array([0.0, 0.0, env.prescribed_radius])
    np.testing.assert_allclose(env.session.device.tip_position, start, atol=1e-9)
    np.testing.assert_allclose(obs[0:3], start / 0.1, atol=1e-6)
    np.testing.assert_array_equal(obs[6:9], (start / 0.1).astype(np.float32))
    assert obs[-3] == 0.0 and obs[-2] == 0.0 and obs[-1] == 0.0
    env.close()


def test_the_patient_of_an_episode_is_drawn_from_its_seed_and_only_from_a_choice() -> None:
    """A pool's patient is the seed's first draw over the pool, as gymnasium seeds it (a
    second derivation of the index); a one-patient env draws nothing for it, so its
    generator after reset is the fresh one of its seed."""
    from gymnasium.utils import seeding

    env = RehabCircleV1Env(patients="train", session_s=1.0)
    drawn = []
    for seed in range(12):
        _, info = env.reset(seed=seed)
        expected = int(seeding.np_random(seed)[0].integers(64))
        assert info["patient"] == f"train-{expected:03d}"
        drawn.append(info["patient"])
    assert len(set(drawn)) >= 8  # the seeds choose different patients
    one = RehabCircleV1Env(patients="default", session_s=1.0)
    one.reset(seed=5)
    assert one.np_random.bit_generator.state == seeding.np_random(5)[0].bit_generator.state


@pytest.mark.parametrize(("faults", "streams"), [(None, 2), ("severe", 3)])
def test_an_episode_spawns_one_stream_per_component(faults, streams) -> None:  # type: ignore[no-untyped-def]
    """The motor noise and the armband each get a child stream of the episode's
    generator, and the fault plan (when faults are on) one more: no other stream is
    spawned, so the next unseeded episode's children follow on from these."""
    env = RehabCircleV1Env(patients="default", session_s=1.0, faults=faults)
    env.reset(seed=0)
    assert env.np_random.bit_generator.seed_seq.n_children_spawned == streams
    env.reset()
    assert env.np_random.bit_generator.seed_seq.n_children_spawned == 2 * streams


def test_a_region_exactly_at_a_reach_limit_is_reachable() -> None:
    """Reach "with the slack to spare": a corner exactly at the links' length less the slack,
    or at the arm's outer limit, or a box exactly at the arm's inner limit, is in reach;
    a micrometre more is not."""
    segment = Box((0.0, 0.0, 0.0), (0.25, 0.0, 0.0))  # far corner 0.25 m from the origin
    links = 0.25 + REACH_SLACK_M
    assert links - REACH_SLACK_M == 0.25  # the tie is exact in floating point
    assert reach_problem(segment, _device(links), None) is None
    assert reach_problem(segment, _device(links - 1e-6), None) is not None
    # a segment 0.5 to 0.75 m from the arm's shoulder
    away, device = Box((0.5, 0.0, 0.0), (0.75, 0.0, 0.0)), _device(1e3)
    lower = 0.375
    upper = 0.75 + REACH_SLACK_M - lower
    assert upper + lower - REACH_SLACK_M == 0.75
    assert reach_problem(away, device, _arm(upper, lower)) is None
    assert reach_problem(away, device, _arm(upper - 1e-6, lower)) is not None
    upper, lower = 0.7, 0.205
    assert abs(upper - lower) + REACH_SLACK_M == 0.5
    assert reach_problem(away, device, _arm(upper, lower)) is None
    assert reach_problem(away, device, _arm(upper + 1e-6, lower)) is not None


def test_an_env_whose_region_the_device_cannot_reach_is_refused(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from rehab_gym.device.kinematics import DeviceKinematics
    from rehab_gym.envs import session_env

    monkeypatch.setattr(session_env, "DeviceKinematics", lambda: DeviceKinematics(0.1, 0.1))
    with pytest.raises(RuntimeError) as err:
        RehabCircleV1Env(patients="default")
    message = str(err.value)
    assert message.startswith("the commandable region reaches ")
    assert message.endswith(" m from the device's shoulder, beyond its 0.200 m links")


def test_before_reset_there_is_no_patient_session_or_command() -> None:
    env = RehabCircleV1Env(patients="default")
    assert env.patient is None and env.session is None and env.command is None
    with pytest.raises(RuntimeError) as err:
        env.step(np.zeros(3, np.float32))
    assert str(err.value) == "call reset() before step()"


def test_each_patient_is_checked_for_reach_not_only_the_first() -> None:
    from rehab_gym.physiology.patient import Patient

    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)  # the default patient reaches: cached as such
    far = Patient("far-away", shoulder_m=(0.0, 0.22, 1.5))
    with pytest.raises(ValueError, match=r"^patient far-away: the commandable region reaches "):
        env.reset(seed=0, options={"patient": far})


def test_the_session_gets_the_envs_filter_time_constant_and_loop() -> None:
    env = RehabCircleV1Env(patients="default", session_s=1.0, ts_samples=4.0)
    env.reset(seed=0)
    assert env.session.emg_filter.ts == 4.0 and env.session.compiled is True
    reference = RehabCircleV1Env(patients="default", session_s=1.0, compiled=False)
    reference.reset(seed=0)
    assert reference.session.compiled is False


def test_info_reports_the_intervals_peak_force_and_saturation() -> None:
    """The peak tip force |J^-T tau| of the interval is at least the force applied at its
    end (computed here from MuJoCo's actuator forces); a failed interval reports none."""
    from rehab_gym.device.physics import T_DEVICE_FROM_MJ

    env = RehabCircleV1Env(patients="default", session_s=2.0)
    env.reset(seed=0)
    device = env.session.device
    for _ in range(4):
        *_, info = env.step(np.array([0.5, 0.5, 0.5], np.float32))
        tau = np.linalg.solve(T_DEVICE_FROM_MJ.T, env.session.data.qfrc_actuator[device._dadr])
        end = float(np.linalg.norm(device.kinematics.tip_force(device.q, tau)))
        assert 0.1 < end <= info["peak_force_n"] + 1e-9
        assert 0.0 <= info["saturation_fraction"] <= 1.0
    _quiet_failure(env, "non_finite")
    *_, info = env.step(np.zeros(3, np.float32))
    assert info["failed"] and info["peak_force_n"] == 0.0


def test_after_one_decision_the_session_mean_is_that_decisions_n_emg() -> None:
    env = RehabCircleV1Env(patients="default", session_s=1.0)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(3, np.float32))
    assert obs[-3] > 0 and obs[-2] == obs[-3]


def test_with_faults_on_the_observation_is_float32_and_in_its_space() -> None:
    env = RehabCircleV1Env(patients="default", session_s=1.0, faults="severe")
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, *_ = env.step(np.zeros(3, np.float32))
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)


def test_a_failure_before_any_step_is_charged_the_floor_steps_cost(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """With no step completed there is no worst step: each step cut short costs what a
    step at FAILURE_TERM_FLOOR's values would (computed here by reward_terms itself),
    also when the weights make that less than 1."""
    from rehab_gym.task.reward import FAILURE_TERM_FLOOR, RewardWeights, reward_terms

    weights = RewardWeights(n_emg_mvc=0.01, tracking=0.001)
    env = RehabCircleV1Env(patients="default", session_s=1.0, reward_weights=weights)
    env.reset(seed=0)

    _raise_in_every_interval(env)
    _, r, *_ = env.step(np.zeros(3, np.float32))
    floor, _ = reward_terms(
        weights, n_emg_mvc=FAILURE_TERM_FLOOR["n_emg_mvc"],
        tracking_mm=FAILURE_TERM_FLOOR["tracking"], radius=env.prescribed_radius,
        prescribed_radius=env.prescribed_radius, outside_fraction=0.0,
        terms=env.REWARD_TERMS,
    )  # fmt: skip
    assert -floor < 1.0
    assert r == pytest.approx(floor * 10, rel=1e-12)  # all 10 decisions of the session


def test_v0s_radius_moves_at_its_own_rate_limit() -> None:
    env = RehabCircleEnv(patients="default", max_radius_rate=0.02)
    env.reset(seed=0)
    radii = [env.prescribed_radius]
    for _ in range(3):
        *_, info = env.step(np.array([0.0, 0.0, 0.0, 1.0], np.float32))
        radii.append(info["radius_m"])
    np.testing.assert_allclose(np.diff(radii), 0.02 * env.decision_s, rtol=1e-9)
