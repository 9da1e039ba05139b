"""The ground-truth training reward (``reward: ground_truth``): its units are the patient's
own gap, checked against a session run by the oracle's own function and a trilinear
interpolation by hand; the Gymnasium and SB3 forms agree; a failure never pays; the
test set and unknown patients are refused."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from rehab_gym.agents.config import TrainConfig
from rehab_gym.agents.ground_truth_reward import (
    GAP_FLOOR,
    GroundTruthReward,
    PatientGap,
    VecGroundTruthReward,
    patient_gaps,
)
from rehab_gym.agents.registry import DEFAULT_ORACLE_CACHE, effort_map_table
from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
from rehab_gym.oracle import SESSION_ORACLE_GRID, session_effort
from rehab_gym.physiology.patient import resolve_patients
from tests.test_failures import _fail_at

PATIENT = "validation-003"
W_TRACKING = 0.05  # the env's default tracking weight


@pytest.fixture(scope="module")
def gaps():  # type: ignore[no-untyped-def]
    return patient_gaps("validation")


@pytest.fixture(scope="module")
def entry():  # type: ignore[no-untyped-def]
    """The patient's map as the committed table holds it."""
    (patient,) = resolve_patients(PATIENT)
    table = effort_map_table(
        [patient], DEFAULT_ORACLE_CACHE, grid=SESSION_ORACLE_GRID, refine=False
    )
    return table[PATIENT]


def _by_hand_at(entry, point) -> float:  # type: ignore[no-untyped-def]
    """Trilinear interpolation of the map at ``point``, written out: the weights of the
    8 corners of the grid cell that holds it."""
    axes = [np.asarray(a) for a in entry["grid_axes_m"]]
    grid = np.asarray(entry["grid_effort"])
    lo = [int(np.searchsorted(a, p, side="right") - 1) for a, p in zip(axes, point, strict=True)]
    t = [(p - a[i]) / (a[i + 1] - a[i]) for a, p, i in zip(axes, point, lo, strict=True)]
    total = 0.0
    for corner in itertools.product((0, 1), repeat=3):
        w = np.prod([tk if c else 1 - tk for tk, c in zip(t, corner, strict=True)])
        total += w * grid[tuple(i + c for i, c in zip(lo, corner, strict=True))]
    return float(total)


def _hold(env, center, seed: int = 0):  # type: ignore[no-untyped-def]
    """Rewards and tracking errors of a session asking for ``center`` throughout."""
    action = env.unwrapped.action_map.circle_to_action(center)
    env.reset(seed=seed)
    rewards, tracking, centers = [], [], []
    for _ in range(env.unwrapped.max_decisions):
        _, r, terminated, truncated, info = env.step(action)
        rewards.append(r)
        tracking.append(info["tracking_rmse_mm"])
        centers.append(info["center_m"])
        if terminated or truncated:
            break
    return np.array(rewards), np.array(tracking), np.array(centers), info


def test_the_gap_is_the_fixed_circles_effort_above_the_maps_least(entry, gaps) -> None:
    grid = np.asarray(entry["grid_effort"])
    origin = _by_hand_at(entry, (0.0, 0.0, 0.0))
    g = gaps[PATIENT]
    assert g.least == grid.min() and g.worst == grid.max()
    assert origin - grid.min() > GAP_FLOOR * origin  # this patient is above the floor
    assert g.gap == pytest.approx(origin - grid.min(), rel=1e-12)
    point = (0.013, -0.031, 0.004)  # inside a cell, off every grid line
    assert g.at(point, *[(-1, -1, -1), (1, 1, 1)]) == pytest.approx(
        _by_hand_at(entry, point), rel=1e-12
    )
    lo, hi = [a[0] for a in entry["grid_axes_m"]], [a[-1] for a in entry["grid_axes_m"]]
    for outside, edge in (
        ((-1.0, 0.0, 0.0), (lo[0], 0.0, 0.0)),
        ((0.0, 1.0, 0.0), (0.0, hi[1], 0.0)),
    ):
        assert g.at(outside, lo, hi) == g.at(edge, lo, hi)  # clipped to the region


def test_a_session_scored_by_its_own_effort_sums_to_its_gap_closed_complement(entry, gaps) -> None:
    """``source="session"``: a session's mean cost less its tracking is the session's
    effort (run by the oracle's own ``session_effort``) above the map's least, in gaps."""
    env = GroundTruthReward(RehabCircleV1Env(patients=PATIENT, session_s=3.0), gaps, "session")
    center = np.array([-0.01, 0.02, 0.01])
    rewards, tracking, _, _ = _hold(env, center)
    effort, _ = session_effort(RehabCircleV1Env(patients=PATIENT, session_s=3.0), center, 0)
    origin = _by_hand_at(entry, (0.0, 0.0, 0.0))
    least = float(np.min(entry["grid_effort"]))
    assert len(rewards) == 30
    assert np.mean(rewards + W_TRACKING * tracking) == pytest.approx(
        -(effort - least) / (origin - least), rel=1e-9
    )


def test_the_map_charges_the_fixed_circle_one_gap_and_its_least_point_nothing(entry, gaps) -> None:
    env = GroundTruthReward(RehabCircleV1Env(patients=PATIENT, session_s=3.0), gaps, "map")
    rewards, tracking, _, _ = _hold(env, np.zeros(3))
    # the centre the action maps the origin to is within 1e-10 m of it
    np.testing.assert_allclose(rewards + W_TRACKING * tracking, -1.0, rtol=0, atol=1e-7)
    grid = np.asarray(entry["grid_effort"])
    idx = np.unravel_index(grid.argmin(), grid.shape)
    least = np.array([entry["grid_axes_m"][k][idx[k]] for k in range(3)])
    rewards, tracking, centers, _ = _hold(env, least)
    there = np.all(np.isclose(centers, least, atol=1e-12), axis=1)
    assert there.sum() >= 10  # the rate-limited centre arrives within the session
    np.testing.assert_allclose((rewards + W_TRACKING * tracking)[there], 0.0, atol=1e-7)
    assert np.all((rewards + W_TRACKING * tracking)[~there] < 0)


def test_the_floor_bounds_the_gap_of_a_patient_with_almost_nothing_to_gain() -> None:
    axes = [[-1.0, 1.0]] * 3
    grid = np.ones((2, 2, 2))
    grid[0, 0, 0] = 0.99  # the origin (the cell's centre) sits at 1 - 0.01 / 8
    g = PatientGap.of_entry({"grid_axes_m": axes, "grid_effort": grid.tolist()})
    origin = 1 - 0.01 / 8
    assert g.gap == pytest.approx(GAP_FLOOR * origin, rel=1e-12)
    assert g.regret(origin) == pytest.approx((origin - 0.99) / (GAP_FLOOR * origin), rel=1e-12)


@pytest.mark.parametrize("source", ["map", "session"])
def test_the_vector_form_gives_the_wrappers_rewards_and_monitors_return(gaps, source) -> None:
    def make(wrapped: bool):  # type: ignore[no-untyped-def]
        def thunk():  # type: ignore[no-untyped-def]
            env = RehabCircleV1Env(patients=PATIENT, session_s=1.0)
            return Monitor(GroundTruthReward(env, gaps, source) if wrapped else env)

        return thunk

    single = DummyVecEnv([make(True)])
    vec = VecGroundTruthReward(DummyVecEnv([make(False)]), gaps, source)
    rng = np.random.default_rng(1)
    for venv in (single, vec):
        venv.seed(5)
    obs_a, obs_b = single.reset(), vec.reset()
    ends, observed = 0, []
    for _ in range(25):  # 2 sessions of 10 decisions, and part of a third
        action = rng.uniform(-1, 1, (1, 3)).astype(np.float32)
        obs_a, r_a, d_a, i_a = single.step(action)
        obs_b, r_b, d_b, i_b = vec.step(action)
        np.testing.assert_array_equal(d_a, d_b)
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(r_a, r_b)
        # the vector env's rewards are float32 (DummyVecEnv's), the wrapper's float
        assert i_b[0]["observed_reward"] == pytest.approx(i_a[0]["observed_reward"], rel=1e-6)
        assert i_b[0]["observed_reward"] != pytest.approx(float(r_b[0]), rel=1e-3)
        observed.append(i_a[0]["observed_reward"])
        if d_a[0]:
            ends += 1
            # both sum the float64 rewards and round them as Monitor does
            assert i_b[0]["episode"]["r"] == i_a[0]["episode"]["r"]
            assert i_b[0]["episode"]["observed_r"] == round(sum(observed), 6)
            observed = []
    assert ends == 2
    assert VecGroundTruthReward(DummyVecEnv([make(False)]), gaps).scorers[0].source == "map"


def test_a_failure_costs_at_least_the_worst_decision_for_every_decision_left(
    monkeypatch, entry, gaps
) -> None:
    env = GroundTruthReward(RehabCircleV1Env(patients=PATIENT, session_s=3.0), gaps, "map")
    center = np.array([0.02, -0.06, -0.02])  # a costly corner: the worst step is large
    full, _, _, _ = _hold(env, center)
    _fail_at(monkeypatch, 11)
    rewards, _, _, info = _hold(env, center)
    assert info["failed"] and len(rewards) == 11
    grid = np.asarray(entry["grid_effort"])
    origin = _by_hand_at(entry, (0.0, 0.0, 0.0))
    floor = (grid.max() - grid.min()) / (origin - grid.min()) + W_TRACKING * 10.0
    worst = -rewards[:10].min()
    assert rewards[-1] == pytest.approx(-max(worst, floor) * 20, rel=1e-12)
    assert rewards.sum() < full.sum()  # breaking the session pays less than finishing it


def test_a_failure_after_a_costlier_decision_than_the_floor_is_charged_that_decision(
    monkeypatch, gaps
) -> None:
    """The other branch of the charge: with a map whose worst point is its least (a floor
    of 10 mm of tracking alone), the worst completed decision, a costly corner's, is
    above the floor, and the failure is charged it for each decision left."""
    real = gaps[PATIENT]
    flat = {PATIENT: PatientGap(real.effort, real.least, real.gap, worst=real.least)}
    env = GroundTruthReward(RehabCircleV1Env(patients=PATIENT, session_s=3.0), flat, "map")
    _fail_at(monkeypatch, 11)
    rewards, _, _, info = _hold(env, np.array([0.02, -0.06, -0.02]))
    assert info["failed"] and len(rewards) == 11
    worst = -rewards[:10].min()
    assert worst > W_TRACKING * 10.0  # the worst decision, not the floor, is charged
    assert rewards[-1] == pytest.approx(-worst * 20, rel=1e-12)
    _fail_at(monkeypatch, 1)  # nothing completed: the floor, for all 30 decisions
    rewards, _, _, info = _hold(env, np.array([0.02, -0.06, -0.02]))
    assert info["failed"] and len(rewards) == 1
    assert rewards[0] == pytest.approx(-W_TRACKING * 10.0 * 30, rel=1e-12)
    _fail_at(monkeypatch, 30)  # the last decision: charged for itself alone
    rewards, _, _, info = _hold(env, np.array([0.02, -0.06, -0.02]))
    assert info["failed"] and len(rewards) == 30
    assert rewards[-1] == pytest.approx(min(rewards[:-1]), rel=1e-12)


def test_unknown_patients_and_the_test_set_are_refused(gaps) -> None:
    env = GroundTruthReward(RehabCircleV1Env(patients="train-000", session_s=1.0), gaps)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no ground-truth effort map for patient 'train-000'"):
        env.step(np.zeros(3, np.float32))
    for held_out in ("test", "test-003", resolve_patients("test-003")):
        with pytest.raises(ValueError, match=r"^the test set is held out: no ground-truth "
                           r"reward is built for a test patient$"):  # fmt: skip
            patient_gaps(held_out)
    with pytest.raises(ValueError, match=r"^source must be one of map, session, got 'maps'$"):
        GroundTruthReward(RehabCircleV1Env(patients=PATIENT, session_s=1.0), gaps, "maps")


def test_the_maps_come_from_the_table_named_at_the_radius_and_speed_asked(
    monkeypatch, tmp_path
) -> None:
    """``patient_gaps`` reads the given table (the committed one by default) with the
    session oracle's grid at the caller's radius and angular speed."""
    import rehab_gym.agents.registry as registry

    seen = []
    real = registry.effort_map_table

    def spy(patients, cache, **kw):  # type: ignore[no-untyped-def]
        seen.append((cache, kw))
        return real(patients, DEFAULT_ORACLE_CACHE, grid=kw["grid"], refine=kw["refine"])

    monkeypatch.setattr(registry, "effort_map_table", spy)
    patient_gaps(PATIENT, tmp_path / "t.json", radius=0.04, omega=8.0)
    patient_gaps(PATIENT)
    assert seen == [
        (tmp_path / "t.json", {"grid": SESSION_ORACLE_GRID, "refine": False, "radius": 0.04,
                               "omega": 8.0}),
        (DEFAULT_ORACLE_CACHE, {"grid": SESSION_ORACLE_GRID, "refine": False, "radius": 0.05,
                                "omega": 10.0}),
    ]  # fmt: skip


def _gt_config(**kw):  # type: ignore[no-untyped-def]
    return TrainConfig(
        name="gt", algo="ppo", total_timesteps=10, env_id="RehabCircle-v1", n_envs=2,
        normalize=False, reward="ground_truth", env={"session_s": 1.0}, **kw,
    )  # fmt: skip


def test_training_learns_from_the_map_and_validation_ranks_by_the_sessions_effort() -> None:
    """``reward: ground_truth`` wires the map into the training sessions (batched, the
    default) and the sessions' own effort into the validation sessions, whose Monitor
    record (what EvalCallback ranks by) is the ground-truth return; each is held
    against the Gymnasium wrapper on single environments."""
    from rehab_gym.agents.train import _vec_env, eval_env

    cfg = _gt_config()
    train_gaps, val_gaps = patient_gaps("train"), patient_gaps("validation")
    venv = _vec_env(cfg, "train", 2, 7, True, "batched")

    def single():  # type: ignore[no-untyped-def]
        env = RehabCircleV1Env(patients="train", session_s=1.0)
        return GroundTruthReward(env, train_gaps, "map")

    ref = DummyVecEnv([single, single])
    ref.seed(7)
    ref.reset()
    rng = np.random.default_rng(3)
    for _ in range(25):  # 2 sessions of 10 decisions each, and part of a third
        action = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        _, r, d, info = venv.step(action)
        _, r_ref, d_ref, info_ref = ref.step(action)
        np.testing.assert_array_equal(d, d_ref)
        np.testing.assert_array_equal(r, r_ref)
        assert [i["patient"] for i in info] == [i["patient"] for i in info_ref]
    evaluation = eval_env(cfg)
    evaluation.seed(10_000)
    evaluation.reset()
    n = evaluation.num_envs
    for _ in range(10):
        _, _, dones, infos = evaluation.step(np.zeros((n, 3), np.float32))
    assert dones.all()
    for i, pid in enumerate(p.patient_id for p in resolve_patients("validation")):
        env = RehabCircleV1Env(patients=pid, session_s=1.0)
        single = GroundTruthReward(env, val_gaps, "session")
        single.reset(seed=10_000 + i)
        total = sum(single.step(np.zeros(3, np.float32))[1] for _ in range(10))
        assert infos[i]["episode"]["r"] == pytest.approx(total, abs=1e-6)
        assert infos[i]["episode"]["observed_r"] != pytest.approx(total, rel=1e-3)


def test_the_config_key_is_checked() -> None:
    base = {"name": "x", "algo": "ppo", "total_timesteps": 10, "env_id": "RehabCircle-v1"}
    assert TrainConfig(**base).reward == "observed"
    assert TrainConfig(**base, reward="ground_truth").reward == "ground_truth"
    with pytest.raises(ValueError, match="config key 'reward': 'truth' is not one of"):
        TrainConfig(**base, reward="truth")
    with pytest.raises(ValueError, match="'ground_truth' needs env_id RehabCircle-v1"):
        TrainConfig(**{**base, "env_id": "RehabCircle-v0"}, reward="ground_truth")
