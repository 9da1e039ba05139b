"""Sensor faults (rehab_gym.faults): what each does to the readings, checked against the
paper's filter run on the reference session's own raw counts, and what the policy sees."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rehab_gym  # noqa: F401
from rehab_gym import paper
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.faults import PRESETS, FaultKind, FaultPlan, IntervalFaults, SensorFaults
from rehab_gym.physiology.emg import Armband, armband_counts
from rehab_gym.physiology.emg_filter import kernel_filter_streaming
from rehab_gym.physiology.patient import get_patient
from rehab_gym.session import CoupledSession, SessionLog
from rehab_gym.task.circle_command import MovingCircle

BOX = paper.admissible_box()
TICKS = 20
MASK = slice(20, 29)  # v1 with faults: the mask between the channels and N_EMG


def _circle(t0: float) -> MovingCircle:
    return MovingCircle((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.05, 0.0, t0, 10.0)


def _first_interval(faults: IntervalFaults | None):  # type: ignore[no-untyped-def]
    """The first 20 ticks of a session, compiled with ``faults``, and the reference
    session's log of the same ticks without them (same seeds)."""
    p = get_patient("test-004")
    fast = CoupledSession(p, np.random.default_rng(1), compiled=True)
    ref = CoupledSession(p, np.random.default_rng(1), compiled=False)
    for s in (fast, ref):
        s.reset(_circle(0.0)(0.0).position, rng=np.random.default_rng(2))
    summary = fast.run_interval(_circle(0.0), TICKS, BOX, faults)
    log = SessionLog()
    ref.run(_circle(0.0), TICKS, log)
    return summary, log.arrays()


def _none(n: int = TICKS) -> IntervalFaults:
    return IntervalFaults(np.ones(n, np.bool_), np.ones((n, 8)), np.ones((n, 8)), np.zeros((n, 8)))


def test_an_interval_with_no_fault_is_the_interval_without_faults() -> None:
    with_none, _ = _first_interval(_none())
    without, _ = _first_interval(None)
    for name in type(without).__dataclass_fields__:
        assert np.array_equal(
            np.asarray(getattr(with_none, name)), np.asarray(getattr(without, name))
        )
    assert without.emg_samples == TICKS


def test_lost_packets_are_skipped_by_the_filter_and_the_means() -> None:
    """Ticks 3-7 and 15 lost: the filtered channels' mean is the paper's filter run on
    the packets that arrived (the reference's raw counts), over those packets only."""
    f = _none()
    lost = [3, 4, 5, 6, 7, 15]
    f.received[lost] = False
    summary, log = _first_interval(f)
    kept = np.delete(np.abs(log["emg_raw"].astype(float)), lost, axis=0)
    filtered = kernel_filter_streaming(kept)
    assert summary.emg_samples == TICKS - len(lost)
    np.testing.assert_allclose(summary.emg_mean, filtered.mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(
        summary.n_emg_mean, np.linalg.norm(filtered, axis=1).mean(), rtol=1e-9
    )
    # the ground truth is the patient's, not the sensor's
    without, _ = _first_interval(None)
    assert summary.effort_truth == without.effort_truth


def test_a_saturated_channel_reads_its_rail() -> None:
    f = _none()
    f.stuck[5:, 2] = -127.0
    summary, log = _first_interval(f)
    raw = np.abs(log["emg_raw"].astype(float))
    raw[5:, 2] = 127.0
    np.testing.assert_allclose(
        summary.emg_mean, kernel_filter_streaming(raw).mean(axis=0), rtol=1e-9
    )


def test_an_interval_with_every_packet_lost_has_no_emg_means() -> None:
    f = _none()
    f.received[:] = False
    summary, _ = _first_interval(f)
    assert summary.emg_samples == 0 and math.isnan(summary.n_emg_mean)
    assert (
        not IntervalFaults(f.received, f.gain_scale, f.noise_scale, f.stuck).channel_valid().any()
    )


def _plan_env(plan_edit, **kw):  # type: ignore[no-untyped-def]
    """A 2 s v1 session with faults on whose plan ``plan_edit`` writes (no random faults)."""
    env = RehabCircleV1Env(patients="test-004", session_s=2.0, faults=SensorFaults(), **kw)
    env.reset(seed=3)
    plan = env._fault_plan
    assert plan is not None and plan.received.all() and plan.tip_ok.all()
    plan_edit(plan)
    return env


def test_faults_off_and_a_fault_free_plan_give_the_same_session() -> None:
    """``faults=SensorFaults()`` (every probability 0): the same observations (then an
    all-valid mask), rewards and ground truth as no faults at all."""
    plain = RehabCircleV1Env(patients="test-004", session_s=2.0)
    assert plain.observation_space.shape == (23,)
    on = _plan_env(lambda plan: None)
    assert on.observation_space.shape == (32,)
    names = [n for n, _ in on.obs_fields]
    assert names[20:29] == [*(f"emg_valid_{c}" for c in range(8)), "tip_valid"]
    assert names[:20] + names[29:] == [n for n, _ in plain.obs_fields]
    plain.reset(seed=3)
    a = np.array([0.3, -0.2, 0.5], np.float32)
    for _ in range(20):
        o1, r1, *_, i1 = plain.step(a)
        o2, r2, *_, i2 = on.step(a)
        assert np.array_equal(o1, np.r_[o2[:20], o2[29:]]) and r1 == r2 and np.all(o2[MASK] == 1.0)
        assert i2["faults"] == {
            "tip_dropout": False, "lost_emg_packets": 0, "lifted_channel_ticks": 0,
            "saturated_channel_ticks": 0,
        }  # fmt: skip
        assert "faults" not in i1


def test_a_decision_whose_packets_all_vanished_keeps_the_last_readings() -> None:
    def lose(plan: FaultPlan) -> None:
        plan.received[100:120] = False  # decision 5

    env = _plan_env(lose)
    a = np.zeros(3, np.float32)
    for _ in range(5):
        before, *_ = env.step(a)
    obs, reward, terminated, _, info = env.step(a)
    emg = np.r_[12:20, 29]  # the 8 channels and N_EMG
    assert np.array_equal(obs[emg], before[emg])
    assert np.all(obs[MASK][:8] == 0.0) and obs[MASK][8] == 1.0
    assert info["faults"]["lost_emg_packets"] == 20
    assert math.isfinite(reward) and not terminated
    after, *_ = env.step(a)
    assert np.all(after[MASK] == 1.0) and not np.array_equal(after[emg], obs[emg])


def test_a_tip_dropout_keeps_the_last_tip_reading_and_says_so() -> None:
    def drop(plan: FaultPlan) -> None:
        plan.tip_ok[4:6] = False

    env = _plan_env(drop)
    a = np.full(3, 0.8, np.float32)  # the circle moves, so the tip's reading changes
    for _ in range(4):
        before, *_ = env.step(a)
    for _ in range(2):
        obs, *_, info = env.step(a)
        assert np.array_equal(obs[0:6], before[0:6]) and obs[MASK][8] == 0.0
        assert info["faults"]["tip_dropout"]
    after, *_ = env.step(a)
    assert after[MASK][8] == 1.0 and not np.array_equal(after[0:3], before[0:3])


def test_a_lifted_electrode_is_its_gain_and_noise_in_the_armbands_counts() -> None:
    """Channel 4 lifted for ticks 6-19: the compiled interval equals the armband's own
    counts (``armband_counts``, from the same draws as the session's armband and the
    reference's activations) with that channel's gain and noise scaled, through the
    paper's filter."""
    f = _none()
    f.gain_scale[6:, 4] = 0.2
    f.noise_scale[6:, 4] = 5.0
    summary, log = _first_interval(f)
    p = get_patient("test-004")
    band = Armband(p)
    band.reset(np.random.default_rng(2).spawn(2)[1])  # the session's armband stream
    carrier, noise = band.draw(TICKS)
    plain = armband_counts(log["activation"], carrier, noise, band.gain, band.mixing_t, band.offset)
    assert np.array_equal(plain, log["emg_raw"])  # the stream and the counts are the session's
    lifted = armband_counts(
        log["activation"], carrier, noise * f.noise_scale, band.gain * f.gain_scale,
        band.mixing_t, band.offset,
    )  # fmt: skip
    assert not np.array_equal(lifted[:, 4], plain[:, 4])
    expected = kernel_filter_streaming(np.abs(lifted.astype(float))).mean(axis=0)
    np.testing.assert_allclose(summary.emg_mean, expected, rtol=1e-9)
    assert list(f.channel_valid()) == [True] * 4 + [False] + [True] * 3
    assert f.counts()["lifted_channel_ticks"] == 14


def test_presets_fault_every_kind_and_never_leak_a_nan(report) -> None:
    """The severe preset over whole sessions of two patients: every kind occurs, every
    fault is counted, nothing non-finite reaches an observation or a reward, and the
    ground truth equals the session's without faults (the faults have their own stream)."""
    totals = dict.fromkeys(("tip_dropout", "lost_emg_packets", "lifted_channel_ticks",
                            "saturated_channel_ticks"), 0)  # fmt: skip
    for patient, seed in (("test-001", 0), ("test-009", 4)):
        env = RehabCircleV1Env(patients=patient, session_s=20.0, faults="severe")
        plain = RehabCircleV1Env(patients=patient, session_s=20.0)
        env.reset(seed=seed)
        plain.reset(seed=seed)
        rng = np.random.default_rng(seed)
        done = False
        for _ in range(200):  # 200 decisions; bounded, so a session that never ends fails
            a = rng.uniform(-1, 1, 3).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(a)
            done = terminated or truncated
            *_, plain_info = plain.step(a)
            assert np.isfinite(obs).all() and math.isfinite(reward) and not info["failed"]
            assert info["effort_truth"] == plain_info["effort_truth"]
            for k, v in info["faults"].items():
                totals[k] += int(v)
            if done:
                break
        assert done
    report(f"severe faults over 2 x 20 s: {totals}")
    assert all(v > 0 for v in totals.values()), totals


def test_the_plan_follows_its_probabilities_and_durations() -> None:
    kind = FaultKind(0.4, (0.1, 0.3), per_minute=10.0)
    rng = np.random.default_rng(0)
    sessions = [kind.episodes(rng, 60.0) for _ in range(2000)]
    share = np.mean([bool(e) for e in sessions])
    occurring = [len(e) for e in sessions if e]
    lengths = [t1 - t0 for e in sessions for t0, t1 in e]
    assert abs(share - 0.4 * (1 - math.exp(-10))) < 0.04  # Poisson(10) gives none rarely
    assert abs(np.mean(occurring) - 10.0) < 0.4
    assert min(lengths) >= 0.1 and max(lengths) <= 0.3 and abs(np.mean(lengths) - 0.2) < 0.005
    one = FaultKind(1.0, (2.0, 2.0))
    assert all(len(one.episodes(rng, 60.0)) == 1 for _ in range(50))
    plan = SensorFaults(saturated_channel=FaultKind(1.0, (1.0, 1.0))).plan(rng, 10.0, 0.005, 0.1)
    assert (plan.stuck != 0).sum() == 200 and set(np.unique(plan.stuck)) <= {-127.0, 0.0, 127.0}


def test_the_faults_argument_is_checked_and_survives_a_spec_round_trip() -> None:
    assert SensorFaults.coerce("off") is None and SensorFaults.coerce(None) is None
    assert SensorFaults.coerce("moderate") == PRESETS["moderate"]
    assert SensorFaults.coerce(PRESETS["mild"].to_dict()) == PRESETS["mild"]
    with pytest.raises(ValueError, match="no preset 'heavy'"):
        RehabCircleV1Env(faults="heavy")
    with pytest.raises(ValueError, match="unknown keys"):
        RehabCircleV1Env(faults={"packet_losses": {}})
    with pytest.raises(ValueError, match="probability"):
        SensorFaults.coerce({"packet_loss": {"probability": 2.0}})
    env = gym.make("RehabCircle-v1", faults=PRESETS["moderate"].to_dict(), session_s=1.0)
    spec = gym.spec("RehabCircle-v1")
    again = gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json()))
    assert again.unwrapped.faults == PRESETS["moderate"] == env.unwrapped.faults
    assert spec.max_episode_steps is None  # a session ends itself


@pytest.mark.parametrize("name", ["baseline", "dwell", "bo", "esc"])
def test_every_contest_policy_reads_an_observation_with_the_mask(name) -> None:
    """With faults on but none drawn (every probability 0), each method plays exactly
    the session it plays without faults: it finds its entries in the longer observation."""
    from rehab_gym.agents.compare import make_env
    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.registry import make_policy

    p = get_patient("validation-001")
    runs = []
    for faults in (None, SensorFaults()):
        env = make_env("RehabCircle-v1", p, {"session_s": 25.0, "faults": faults})
        m, _ = run_episode(env, make_policy(name, env, [0.0, 0.0, 0.0]), 1)
        runs.append(m)
    assert runs[0].final_center_m == runs[1].final_center_m
    assert runs[0].episode_return == runs[1].episode_return
    assert runs[1].faults == {
        "tip_dropout": 0, "lost_emg_packets": 0, "lifted_channel_ticks": 0,
        "saturated_channel_ticks": 0,
    }  # fmt: skip


def _every_kind(plan: FaultPlan) -> None:
    plan.received[40:80] = False  # 200 ms of lost packets
    plan.gain_scale[100:300, 3], plan.noise_scale[100:300, 3] = 0.2, 5.0  # lifted
    plan.stuck[200:260, 6] = 127.0  # saturated, overlapping the lifted one
    plan.tip_ok[10:14] = False


def test_the_reference_session_with_faults_is_the_compiled_one() -> None:
    """Every kind of fault applied by the logged (reference) session and by the compiled
    interval, two implementations: the same observations (masks included), rewards and
    fault counts over a 4 s v1 session."""
    runs = []
    for compiled in (True, False):
        env = _plan_env(_every_kind, compiled=compiled)
        steps = []
        for a in np.random.default_rng(0).uniform(-1, 1, (20, 3)).astype(np.float32):
            obs, reward, terminated, _, info = env.step(a)
            steps.append((obs, reward, info["faults"]))
        assert terminated
        runs.append(steps)
    for (o1, r1, f1), (o2, r2, f2) in zip(*runs, strict=True):
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)
        assert np.array_equal(o1[MASK], o2[MASK])
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-12)
        assert f1 == f2
    masks = np.array([o[MASK] for o, _, _ in runs[0]])
    assert (masks[:, 3] == 0).any() and (masks[:, 6] == 0).any() and (masks[:, 8] == 0).any()
    assert sum(f["lost_emg_packets"] for _, _, f in runs[0]) == 40
