"""The compiled decision interval gives what its reference (the full log) gives."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym import paper
from rehab_gym.compiled import interval
from rehab_gym.device.kinematics import SHOULDER_M, UnreachableError
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.interval import IntervalSummary
from rehab_gym.physiology.emg import Armband, armband_counts
from rehab_gym.physiology.patient import DEFAULT_PATIENT, get_patient
from rehab_gym.session import CoupledSession, UnstableSimulation
from rehab_gym.task.circle_command import MovingCircle
from rehab_gym.trajectories import Circle, HorizontalSpiral

BOX = paper.admissible_box()


def _assert_same(fast: IntervalSummary, ref: IntervalSummary, tol: float = 1e-9) -> None:
    for name in IntervalSummary.__dataclass_fields__:
        a, b = np.asarray(getattr(fast, name), float), np.asarray(getattr(ref, name), float)
        np.testing.assert_allclose(a, b, rtol=tol, atol=tol * 1e-3, err_msg=name)


def _paths(start_time: float, k: int) -> MovingCircle:
    """A circle whose centre and radius move, as the environment commands it."""
    return MovingCircle(
        (0.002 * (k % 7), 0.001 * (k % 3), -0.003 * (k % 5)),
        (0.02 * np.cos(k), 0.01 * np.sin(k), -0.015),
        0.03 + 0.0005 * k,
        0.01 * (-1) ** k,
        start_time,
        10.0,
    )


@pytest.mark.parametrize("patient", ["test-002", "default", None])
def test_compiled_intervals_are_the_reference_intervals(patient) -> None:
    p = (
        None
        if patient is None
        else DEFAULT_PATIENT
        if patient == "default"
        else get_patient(patient)
    )
    fast = CoupledSession(p, np.random.default_rng(5), compiled=True)
    ref = CoupledSession(p, np.random.default_rng(5), compiled=False)
    for s in (fast, ref):
        s.reset(np.array([0.0, 0.0, 0.03]), rng=np.random.default_rng(7))
    for k, ticks in enumerate([20] * 25 + [7, 1, 33]):
        a = fast.run_interval(_paths(fast.time, k), ticks, BOX)
        b = ref.run_interval(_paths(ref.time, k), ticks, BOX)
        assert (a.steps, a.ticks) == (b.steps, b.ticks) == (5 * ticks, ticks if p else 0)
        _assert_same(a, b)
    np.testing.assert_allclose(fast.data.qpos, ref.data.qpos, atol=1e-10)
    np.testing.assert_allclose(fast.data.act, ref.data.act, atol=1e-10)
    np.testing.assert_allclose(fast.emg_filter.state, ref.emg_filter.state, rtol=1e-10)


def test_a_trajectory_without_compiled_sampling_runs_compiled_too() -> None:
    """Any trajectory works: one without ``sample_into`` is sampled by NumPy."""
    fast = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(1), compiled=True)
    ref = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(1), compiled=False)
    for traj in (HorizontalSpiral(), Circle(radius=0.04)):
        assert not hasattr(traj, "sample_into")
        for _ in range(5):
            _assert_same(fast.run_interval(traj, 20, BOX), ref.run_interval(traj, 20, BOX))


def test_the_summary_counts_the_time_outside_the_box() -> None:
    """A circle poking out of the box: the outside fraction is the reference's, and not 0."""
    path = MovingCircle((0.06, 0.0, 0.0), (0.0, 0.0, 0.0), 0.05, 0.0, 0.0, 10.0)
    fast = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(2), compiled=True)
    ref = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(2), compiled=False)
    for s in (fast, ref):
        s.reset(path(0.0).position, rng=np.random.default_rng(3))
    a, b = fast.run_interval(path, 40, BOX), ref.run_interval(path, 40, BOX)
    assert 0.1 < a.outside_fraction < 0.9
    _assert_same(a, b)


def test_moving_circle_compiled_sampling_is_its_call(rng) -> None:
    path = MovingCircle((0.01, -0.02, 0.03), (0.004, 0.002, -0.01), 0.04, -0.003, 1.5, 9.0)
    t = 1.5 + rng.uniform(0.0, 0.2, 300)
    pos, vel = np.empty((300, 3)), np.empty((300, 3))
    path.sample_into(t, pos, vel)
    ref = path(t)
    np.testing.assert_allclose(pos, ref.position, rtol=0, atol=1e-15)
    np.testing.assert_allclose(vel, ref.velocity, rtol=0, atol=1e-14)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_target_out_of_reach_raises_before_anything_runs(compiled) -> None:
    s = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(0), compiled=compiled)
    far = MovingCircle((0.0, 0.0, 0.0), (3.0, 0.0, 0.0), 0.05, 0.0, 0.0, 10.0)  # leaves in 0.1 s
    qpos, t = s.data.qpos.copy(), s.time
    with pytest.raises(UnreachableError, match="out of the device's reach"):
        s.run_interval(far, 20, BOX)
    assert s.time == t and np.array_equal(s.data.qpos, qpos)


def test_the_arms_reach_is_checked_in_the_compiled_preparation() -> None:
    """A hand target beyond the arm's reach is reported with its row (the session then
    raises the reference's ArmReachError)."""
    n, ticks = 5, 1
    pos = np.zeros((n + 6 * ticks, 3))
    pos[:, 2] = 0.05
    pos[n + 4] = (0.0, -2.0, 0.0)  # two metres below the shoulder
    vel = np.zeros_like(pos)
    kin = (0.135, 0.135, *SHOULDER_M)
    prepare = ((0.0, 0.4, 0.2, 0.3, 0.35), 0.002, np.empty((ticks, 5, 3)))
    which, row = interval.prepare_interval(
        pos, vel, n, kin, np.ones(3), np.ones(3), np.arange(3), np.zeros((n, 11)),
        np.empty((n, 3)), np.empty((n, 3)), True, prepare,
    )  # fmt: skip
    assert (which, row) == (interval.ARM_OUT_OF_REACH, 4)


def test_the_armbands_counts_compiled_are_its_numpy_counts(rng) -> None:
    band = Armband(get_patient("test-004"), np.random.default_rng(0))
    act = rng.uniform(0.0, 1.0, (50, 8))
    carrier, noise = band.draw(50)
    ref = armband_counts(act, carrier, noise, band.gain, band.mixing_t, band.offset)
    fast = interval._armband_counts(act, carrier, noise, band.gain, band.mixing_t, band.offset)
    assert fast.dtype == ref.dtype == np.int8
    assert np.array_equal(fast, ref) and ref.min() >= -128


def test_draw_then_counts_is_samples() -> None:
    a, b = (Armband(get_patient("test-001"), np.random.default_rng(4)) for _ in range(2))
    act = np.full((30, 8), 0.3)
    carrier, noise = b.draw(30)
    np.testing.assert_array_equal(
        a.samples(act), armband_counts(act, carrier, noise, b.gain, b.mixing_t, b.offset)
    )


def test_the_compiled_environment_is_the_reference_environment() -> None:
    """Observations, rewards and every number of ``info`` over a 3 s episode."""
    envs = [RehabCircleEnv(patients="test", session_s=3.0, compiled=c) for c in (True, False)]
    results = []
    for env in envs:
        obs, _ = env.reset(seed=11)
        steps = [(obs, 0.0, {})]
        actions = np.random.default_rng(0).uniform(-1, 1, (30, 4)).astype(np.float32)
        for a in actions:
            obs, reward, terminated, _, info = env.step(a)
            steps.append((obs, reward, info))
        assert terminated
        results.append(steps)
    for (o1, r1, i1), (o2, r2, i2) in zip(*results, strict=True):
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-12)
        assert set(i1) == set(i2)
        for key, value in i1.items():
            if isinstance(value, dict):
                for k, v in value.items():
                    assert v == pytest.approx(i2[key][k], rel=1e-9, abs=1e-12), (key, k)
            elif not isinstance(value, str) and value is not None:
                np.testing.assert_allclose(value, i2[key], rtol=1e-9, atol=1e-12, err_msg=key)
            else:
                assert value == i2[key], key


class _Hold:
    """A fixed point; from ``t_jump`` on, ``jump`` changes its position or velocity."""

    name, duration = "hold", np.inf

    def __init__(self, t_jump: float, position=None, velocity=None) -> None:
        self.t_jump, self.position, self.velocity = t_jump, position, velocity

    def __call__(self, t):
        from rehab_gym.trajectories import TrajectorySample

        t = np.asarray(t, dtype=float)
        pos = np.zeros((*t.shape, 3))
        pos[..., 2] = 0.03
        vel = np.zeros_like(pos)
        late = t >= self.t_jump
        if self.position is not None:
            pos[late] = self.position
        if self.velocity is not None:
            vel[late] = self.velocity
        return TrajectorySample(pos, vel, vel)


def _streams(s: CoupledSession) -> list:
    band = s.armband
    return [
        g.bit_generator.state
        for g in (s.controller.rng, band._carrier_rng, band._sensor_rng)  # type: ignore[union-attr]
    ]


def _started_session(compiled: bool) -> CoupledSession:
    s = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(0), compiled=compiled)
    s.reset(np.array([0.0, 0.0, 0.03]), rng=np.random.default_rng(1))
    s.run_interval(_Hold(np.inf), 4, BOX)
    return s


@pytest.mark.parametrize("compiled", [True, False])
def test_a_target_beyond_the_arm_raises_before_anything_runs(compiled) -> None:
    """The arm looks 12 ms ahead of the steps: a hand target reachable by the device
    during the steps but beyond the arm after them is found before anything runs."""
    from rehab_gym.physiology.arm import ArmReachError

    s = _started_session(compiled)
    far = (0.0, -0.012, -0.385)  # the device reaches it, the arm does not
    s.device.kinematics.inverse(np.array(far))
    t, qpos, streams = s.time, s.data.qpos.copy(), _streams(s)
    last_step = t + (20 * 5 - 1) * s.dt
    with pytest.raises(ArmReachError, match=r"hand position \[0\.0, -0\.012, -0\.385\] m"):
        s.run_interval(_Hold(last_step + 1e-6, position=far), 20, BOX)
    assert s.time == t and np.array_equal(s.data.qpos, qpos)
    assert _streams(s) == streams  # no random number was drawn


def test_an_unreachable_device_target_draws_no_random_numbers() -> None:
    s = _started_session(True)
    streams = _streams(s)
    with pytest.raises(UnreachableError):
        s.run_interval(_Hold(s.time + 0.05, position=(0.5, 0.0, 0.0)), 20, BOX)
    assert _streams(s) == streams


def test_a_circle_out_of_reach_is_found_in_the_compiled_call_after_the_draws() -> None:
    """A ``MovingCircle`` is planned inside the interval's one compiled call, so the
    interval's draws are made before its reach is known: the streams move (they are the
    session's own, spawned again at every reset), MuJoCo's state does not, and the error
    is the reference's."""
    s = _started_session(True)
    streams, t, qpos = _streams(s), s.time, s.data.qpos.copy()
    far = MovingCircle((0.0, 0.0, 0.03), (3.0, 0.0, 0.0), 0.05, 0.0, s.time, 10.0)
    with pytest.raises(UnreachableError, match="out of the device's reach"):
        s.run_interval(far, 20, BOX)
    assert s.time == t and np.array_equal(s.data.qpos, qpos)
    assert _streams(s) != streams


def test_a_diverging_control_is_reported_alike_in_both_forms() -> None:
    """A desired velocity of 1e13 m/s from 72 ms on: MuJoCo refuses the servos' control;
    both forms raise UnstableSimulation naming the same time."""
    messages = []
    for compiled in (True, False):
        s = _started_session(compiled)
        with pytest.raises(UnstableSimulation) as err:
            s.run_interval(_Hold(s.time + 0.0723, velocity=(1e13, 0.0, 0.0)), 20, BOX)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    t_reported = float(messages[0].split("near t = ")[1].split(" s")[0])
    assert 0.0923 - 0.035 <= t_reported <= 0.0923  # the start of the stretch it happened in


def test_target_times_are_the_numpy_formula() -> None:
    """``interval_times`` serves both forms, so it is checked against the formula itself."""
    c = CoupledSession(get_patient("test-007"), np.random.default_rng(0)).controller
    assert c is not None
    t, n = 12.345, 33
    t_ticks = t + c.period * np.arange(n)
    plan, past = t_ticks + c.lead, t_ticks - c.delay_ticks * c.period
    h = 0.002
    expected = np.stack([plan - h, plan, plan + h, past - h, past, past + h], axis=1)
    assert np.array_equal(c.target_times(t, n), expected)
