"""The visit summary: a session's tally of the centres visited and their N_EMG.

Known answers from hand-made observations, an independent tally of a real session, and
the three ways the summary reaches a policy (the Gymnasium wrapper, SB3's vector
wrapper over the batched env, a trained agent's own ``predict``) against each other.
"""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.envs.rehab_circle_v1 import OBS_FIELDS, RehabCircleV1Env
from rehab_gym.wrappers.visit_summary import (
    VisitMemory,
    VisitSummaryObservation,
    check_cells,
    summary_fields,
)

NAMES = [name for name, _ in OBS_FIELDS]
CX, CY, CZ = (NAMES.index(f"center_{a}") for a in "xyz")
NE, T = NAMES.index("n_emg"), NAMES.index("time")
DIM = len(NAMES)
N_CELLS = 27


def _row(center, n_emg, t):  # type: ignore[no-untyped-def]
    row = np.zeros(DIM)
    row[[CX, CY, CZ]] = center
    row[NE], row[T] = n_emg, t
    return row


def _parts(summary):  # type: ignore[no-untyped-def]
    return summary[:N_CELLS], summary[N_CELLS : 2 * N_CELLS], summary[2 * N_CELLS :]


def test_a_session_of_two_cells_by_hand() -> None:
    """Three decisions in cell (0, 0, 0) at N_EMG 0.1, 0.2, 0.3 and two in (2, 1, 1) at
    0.5, 0.7: the session mean is 1.8 / 5 = 0.36, so the cells' relative means are
    0.2 - 0.36 and 0.6 - 0.36, and their shares 3/5 and 2/5."""
    memory = VisitMemory(OBS_FIELDS, 1, min_visits=3)
    rows = [
        _row([0.3, 0.3, 0.3], 5.0, 0.0),  # a reset's observation: adds nothing
        _row([-0.9, -0.9, -0.9], 0.1, 0.01),
        _row([-0.9, -0.8, -0.7], 0.2, 0.02),
        _row([-0.4, -0.5, -0.6], 0.3, 0.03),
        _row([0.95, 0.1, -0.2], 0.5, 0.04),
        _row([0.7, 0.3, 0.3], 0.7, 0.05),
    ]
    for r in rows:
        out = memory.observe(r[None])[0]
    np.testing.assert_array_equal(out[:DIM], rows[-1].astype(np.float32))
    share, rel, best = _parts(out[DIM:])
    cell = 2 * 9 + 1 * 3 + 1
    expected_share = np.zeros(N_CELLS)
    expected_share[[0, cell]] = [0.6, 0.4]
    expected_rel = np.zeros(N_CELLS)
    expected_rel[[0, cell]] = [0.2 - 0.36, 0.6 - 0.36]
    np.testing.assert_allclose(share, expected_share, rtol=1e-6)
    np.testing.assert_allclose(rel, expected_rel, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(best, [-2 / 3, -2 / 3, -2 / 3, 0.2 - 0.36], rtol=1e-6)
    # with a fourth decision needed, no cell qualifies yet
    strict = VisitMemory(OBS_FIELDS, 1, min_visits=4)
    for r in rows:
        out = strict.observe(r[None])[0]
    np.testing.assert_array_equal(_parts(out[DIM:])[2], np.zeros(4))
    # the best cell is the lowest relative mean, though visited less
    # one decision at a lower N_EMG than any (cell 26) is too few to make it the best
    once = VisitMemory(OBS_FIELDS, 1, min_visits=3)
    for r in [*rows, _row([0.9, 0.9, 0.9], 0.01, 0.06)]:
        out = once.observe(r[None])[0]
    assert _parts(out[DIM:])[1][26] < _parts(out[DIM:])[1][0]
    np.testing.assert_allclose(_parts(out[DIM:])[2][:3], [-2 / 3, -2 / 3, -2 / 3])
    for t in (0.06, 0.07, 0.08):  # cell (2, 0, 1) at N_EMG 0: session mean 1.8 / 8
        memory.add(_row([0.9, -0.9, 0.0], 0.0, t)[None])
    best = _parts(memory.summary()[0])[2]
    np.testing.assert_allclose(best, [2 / 3, -2 / 3, 0.0, -1.8 / 8], rtol=1e-6)


def test_cells_split_the_normalised_region_evenly_and_the_upper_cell_takes_a_boundary() -> None:
    memory = VisitMemory(OBS_FIELDS, 1, cells=(4, 2, 1))
    assert memory.n_cells == 8 and memory.size == 20
    idx = memory.cell_of(
        [
            [-1.0, -1.0, -1.0],
            [-0.5, 0.0, 0.0],
            [0.5, -0.01, 1.0],
            [1.0, 1.0, 0.3],
            [-0.51, 0.2, -0.2],
        ]
    )
    # C order over (4, 2, 1): flat = 2 * ix + iy
    assert idx.tolist() == [0, 2 * 1 + 1, 2 * 3 + 0, 2 * 3 + 1, 2 * 0 + 1]
    np.testing.assert_allclose(memory.cell_centers[[0, 7]], [[-0.75, -0.5, 0.0], [0.75, 0.5, 0.0]])


def test_a_batch_keeps_one_tally_per_session_and_reset_forgets_one() -> None:
    memory = VisitMemory(OBS_FIELDS, 2)
    assert not memory.summary().any()  # nothing visited: every entry 0
    memory.add(np.stack([_row([-0.9] * 3, 0.2, 0.1), _row([0.9] * 3, 0.4, 0.1)]))
    memory.add(np.stack([_row([-0.9] * 3, 0.4, 0.2), _row([0.9] * 3, 0.4, 0.0)]))
    assert memory.counts[0, 0] == 2 and memory.counts[1, 26] == 1
    assert memory.sums[0, 0] == pytest.approx(0.6) and memory.counts.sum() == 3
    memory.reset(0)
    assert memory.counts[0].sum() == 0 and memory.counts[1, 26] == 1
    # a session of one decision: its one cell holds the session's mean, and all its time
    share, rel, _ = _parts(memory.summary()[1])
    assert share[26] == 1.0 and rel[26] == 0.0 and not rel[:26].any()
    memory.add(np.stack([_row([0.0] * 3, 0.3, 0.3), _row([-0.9] * 3, 0.1, 0.2)]))
    # session 1's last observation: 1 decision at 0.4 in cell 26, 1 at 0.1 in cell 0, and
    # this one at 0.7 in cell 0 (time 1: the session's end)
    last = memory.finish(1, _row([-0.9] * 3, 0.7, 1.0))
    assert last.dtype == np.float32 and last.shape == (DIM + 58,)
    share, rel, _ = _parts(last[DIM:])
    assert share[0] == pytest.approx(2 / 3) and share[26] == pytest.approx(1 / 3)
    assert rel[0] == pytest.approx(0.4 - 0.4) and rel[26] == pytest.approx(0.4 - 1.2 / 3)
    assert rel[0] == pytest.approx(0.0, abs=1e-7)
    assert memory.counts[1].sum() == 0  # finished: forgotten
    assert memory.counts[0, 13] == 1 and memory.sums[0, 13] == pytest.approx(0.3)  # kept
    # a reset's observation (time 0) finishes an episode without adding to it
    memory.add(np.stack([_row([0.0] * 3, 0.3, 0.4), _row([0.9] * 3, 0.5, 0.1)]))
    first = memory.finish(1, _row([-0.9] * 3, 0.7, 0.0))
    assert _parts(first[DIM:])[0][26] == 1.0
    # the best cell is chosen per session: one with a cell visited long enough, one not
    memory = VisitMemory(OBS_FIELDS, 2, min_visits=2)
    for t in (0.1, 0.2):
        memory.add(np.stack([_row([0.0] * 3, 0.0, 0.0), _row([0.9] * 3, 0.5, t)]))
    best = memory.summary()[:, 2 * N_CELLS :]
    assert not best[0].any()
    np.testing.assert_allclose(best[1], [2 / 3, 2 / 3, 2 / 3, 0.0], atol=1e-7)


def test_centres_outside_the_region_or_exact_go_to_the_nearest_cell() -> None:
    from fractions import Fraction

    memory = VisitMemory(OBS_FIELDS)
    assert memory.n_envs == 1 and memory.min_visits == 5  # the defaults
    assert memory.cell_of([[-1.5, -3.0, -1.0], [1.5, 3.0, 1.0]]).tolist() == [0, 26]
    third = Fraction(1, 3)
    # exactly on the boundaries: the upper cell (1/3 of the way is 2 cells of 3 up)
    assert int(memory.cell_of([third, -third, Fraction(0)])) == 9 * 2 + 3 * 1 + 1


def test_names_sizes_and_refusals() -> None:
    names = summary_fields()
    assert len(names) == VisitMemory(OBS_FIELDS).size == 58
    assert names[0] == "visits_000" and names[26] == "visits_222"
    assert names[27] == "n_emg_rel_000" and names[-4:] == (
        "best_x",
        "best_y",
        "best_z",
        "best_n_emg_rel",
    )
    assert check_cells([2, 3, 4]) == (2, 3, 4)
    for bad in ((3, 3), (3, 0, 3), (3, 3.0, 3), (True, 3, 3), "333", 3):
        with pytest.raises(ValueError, match="three positive integers"):
            check_cells(bad)
    with pytest.raises(ValueError) as err:
        VisitMemory([("a", 1.0), ("n_emg", 1.0), ("time", 1.0)])
    assert str(err.value) == (
        "the visit summary reads the observation entries center_x, center_y, center_z, "
        "n_emg, time; these observations lack center_x, center_y, center_z"
    )
    for bad in (0, True, 2.0):
        with pytest.raises(ValueError, match=f"min_visits must be a positive integer, got {bad}"):
            VisitMemory(OBS_FIELDS, min_visits=bad)
        with pytest.raises(ValueError, match=f"n_envs must be a positive integer, got {bad}"):
            VisitMemory(OBS_FIELDS, n_envs=bad)
    assert VisitMemory(OBS_FIELDS, 1, min_visits=1).min_visits == 1
    with pytest.raises(ValueError, match=r"an observation of 23 entries, got \(22,\)"):
        VisitMemory(OBS_FIELDS).finish(0, np.zeros(DIM - 1))
    with pytest.raises(ValueError, match=r"shape \(2, 23\), got \(1, 23\)"):
        VisitMemory(OBS_FIELDS, 2).add(np.zeros((1, DIM)))


def _independent_tally(rows):  # type: ignore[no-untyped-def]
    """Counts and sums per cell (3 x 3 x 3) written out with plain loops."""
    counts, sums = {}, {}
    for r in rows:
        if r[T] == 0:
            continue
        key = tuple(min(2, max(0, int((r[c] + 1.0) / 2.0 * 3))) for c in (CX, CY, CZ))
        counts[key] = counts.get(key, 0) + 1
        sums[key] = sums.get(key, 0.0) + float(r[NE])
    return counts, sums


def test_the_wrapper_on_a_session_holds_the_tally_of_its_own_observations() -> None:
    """The wrapped env's observations equal the plain env's, and the summary equals a
    tally of those observations made by hand; reset starts a new one."""
    plain = RehabCircleV1Env(patients="validation-002", session_s=3.0)
    wrapped = VisitSummaryObservation(RehabCircleV1Env(patients="validation-002", session_s=3.0))
    assert wrapped.observation_space.shape == (DIM + 58,)
    assert [n for n, _ in wrapped.obs_fields] == NAMES + list(summary_fields())
    assert all(scale == 1.0 for _, scale in wrapped.obs_fields[DIM:])
    space = wrapped.observation_space
    assert space.dtype == np.float32
    assert (space.low[DIM:] == -10).all() and (space.high[DIM:] == 10).all()
    np.testing.assert_array_equal(space.low[:DIM], plain.observation_space.low)
    for episode, a in enumerate(np.array([[1, -1, 1], [-1, 1, -1]], np.float32)):
        rows = [plain.reset(seed=7 + episode)[0]]
        out, _ = wrapped.reset(seed=7 + episode)
        assert np.array_equal(out[DIM:], np.zeros(58, np.float32))
        for _ in range(30):  # toward a corner of the region, through several cells
            rows.append(plain.step(a)[0])
            out = wrapped.step(a)[0]
            assert wrapped.observation_space.contains(out)
            np.testing.assert_array_equal(out[:DIM], rows[-1])
        counts, sums = _independent_tally(rows)
        total, grand = sum(counts.values()), sum(sums.values())
        assert total == 30 and len(counts) >= 3
        share, rel, best = _parts(out[DIM:])
        for i, j, k in np.ndindex(3, 3, 3):
            flat = 9 * i + 3 * j + k
            n = counts.get((i, j, k), 0)
            assert share[flat] == pytest.approx(n / total, rel=1e-6)
            want = sums[(i, j, k)] / n - grand / total if n else 0.0
            assert rel[flat] == pytest.approx(want, rel=1e-5, abs=1e-7)
        lowest = min(
            (key for key in counts if counts[key] >= 5), key=lambda key: sums[key] / counts[key]
        )
        np.testing.assert_allclose(best[:3], [-2 / 3 + 2 / 3 * c for c in lowest], atol=1e-6)


def test_the_wrapper_reads_the_entries_by_name_with_sensor_faults_and_its_own_threshold() -> None:
    """With faults on, a validity mask moves N_EMG and the time; the wrapper still reads
    them by name (index 20, N_EMG's without faults, is then a mask entry), and its
    ``min_visits`` reaches the memory."""
    env = RehabCircleV1Env(patients="validation-002", session_s=1.0, faults="mild")
    wrapped = VisitSummaryObservation(env, min_visits=7)
    assert wrapped.memory.min_visits == 7
    names = [n for n, _ in env.obs_fields]
    assert len(names) == DIM + 9 and names.index("n_emg") != NE
    wrapped.reset(seed=1)
    outs = [wrapped.step(np.ones(3, np.float32))[0] for _ in range(4)]
    assert wrapped.memory.counts.sum() == 4
    n_emg = [out[names.index("n_emg")] for out in outs]
    assert min(n_emg) > 0 and wrapped.memory.sums.sum() == pytest.approx(sum(n_emg), rel=1e-6)


def test_sb3s_vector_wrapper_over_the_batched_env_gives_the_gymnasium_wrappers_observations() -> (
    None
):
    """``VecVisitSummary(BatchedVecEnv)`` against ``DummyVecEnv`` of the Gymnasium
    wrapper, over two episode ends: the same observations, the ending episode's summary
    in ``terminal_observation``, and a fresh summary after it."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.vec_env import BatchedVecEnv, VecVisitSummary

    kw = {"patients": "train", "session_s": 2.0}
    batched = VecVisitSummary(BatchedVecEnv.make(RehabCircleV1Env, 2, **kw))
    gym_wrapped = DummyVecEnv([lambda: VisitSummaryObservation(RehabCircleV1Env(**kw))] * 2)
    assert batched.observation_space == gym_wrapped.observation_space
    batched.seed(3)
    gym_wrapped.seed(3)
    np.testing.assert_array_equal(batched.reset(), gym_wrapped.reset())
    ends = 0
    for step in range(45):  # toward opposite corners, turning at each session's end
        sign = 1.0 if (step // 20) % 2 == 0 else -1.0
        a = np.array([[sign, -sign, sign], [-sign, sign, -sign]], np.float32)
        ob, rb, db, ib = batched.step(a)
        og, rg, dg, ig = gym_wrapped.step(a)
        np.testing.assert_array_equal(ob, og)
        np.testing.assert_array_equal(db, dg)
        np.testing.assert_array_equal(rb, rg)
        for i in np.flatnonzero(db):
            ends += 1
            last = ib[i]["terminal_observation"]
            np.testing.assert_array_equal(last, ig[i]["terminal_observation"])
            share = last[DIM : DIM + N_CELLS]
            assert share.sum() == pytest.approx(1.0) and (share > 0).sum() >= 2
            assert not ob[i, DIM:].any()  # the next episode starts with nothing
    assert ends == 4


def test_an_episode_ending_without_its_last_observation_still_starts_afresh() -> None:
    """A vector env that reports an episode's end without ``terminal_observation``
    (SB3's own always give it; another may not): the next episode's summary starts
    from nothing all the same."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

    from rehab_gym.agents.vec_env import VecVisitSummary

    class DropLast(VecEnvWrapper):  # type: ignore[misc]
        def reset(self):  # type: ignore[no-untyped-def]
            return self.venv.reset()

        def step_wait(self):  # type: ignore[no-untyped-def]
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                info.pop("terminal_observation", None)
            return obs, rewards, dones, infos

    kw = {"patients": "validation-000", "session_s": 0.5}
    vec = VecVisitSummary(DropLast(DummyVecEnv([lambda: RehabCircleV1Env(**kw)])))
    vec.reset()
    for step in range(5):
        obs, _, dones, infos = vec.step(np.ones((1, 3), np.float32))
        assert "terminal_observation" not in infos[0]
        assert dones[0] == (step == 4) and (obs[0, DIM:].any() != dones[0])
    obs, *_ = vec.step(np.ones((1, 3), np.float32))
    assert obs[0, DIM : DIM + N_CELLS].sum() == pytest.approx(1.0)
    assert vec.memory.counts.sum() == 1  # the new episode's first decision only
    # beside a longer session, only the ending one starts afresh: the other's tally
    # goes on (5 decisions of one, 10 of the other)
    long = {**kw, "session_s": 1.0}
    two = VecVisitSummary(
        DropLast(DummyVecEnv([lambda: RehabCircleV1Env(**kw), lambda: RehabCircleV1Env(**long)]))
    )
    two.reset()
    for _ in range(6):
        two.step(np.ones((2, 3), np.float32))
    assert two.memory.counts[0].sum() == 1 and two.memory.counts[1].sum() == 6


def test_sb3s_vector_wrapper_reads_the_entries_of_each_env_with_sensor_faults() -> None:
    """With sensor faults the observation has 32 entries, not the class's 23: the SB3
    wrapper reads the env's own names, and gives the Gymnasium wrapper's observations."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.vec_env import VecVisitSummary

    kw = {"patients": "validation-001", "session_s": 1.0, "faults": "moderate"}
    assert len(RehabCircleV1Env(**kw).obs_fields) == 32
    mine = VecVisitSummary(DummyVecEnv([lambda: RehabCircleV1Env(**kw)]), min_visits=2)
    theirs = DummyVecEnv([lambda: VisitSummaryObservation(RehabCircleV1Env(**kw), min_visits=2)])
    mine.seed(5)
    theirs.seed(5)
    np.testing.assert_array_equal(mine.reset(), theirs.reset())
    for step in range(12):
        a = np.full((1, 3), 1.0 if step < 6 else -1.0, np.float32)
        ours, *_ = mine.step(a)
        want, *_ = theirs.step(a)
        np.testing.assert_array_equal(ours, want)
    assert ours[0, 32:].any()


def test_a_trained_agent_rebuilds_the_summary_the_model_was_trained_on() -> None:
    """A model saved with ``visit_summary_cells`` is handed, by ``TrainedPolicy`` on
    plain observations, exactly what ``VecVisitSummary`` gives over the same sessions,
    across an episode's end (found from ``episode_start`` or from the time)."""
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.agents.vec_env import VecVisitSummary

    class Model:
        visit_summary_cells = (3, 3, 3)  # as SB3 restores it: a list or a tuple
        visit_summary_min_visits = 2
        observation_space = spaces.Box(-10, 10, (DIM + 58,), np.float32)

        def __init__(self) -> None:
            self.seen: list = []

        def predict(self, obs, state=None, episode_start=None, deterministic=True):  # type: ignore[no-untyped-def]
            self.seen.append(np.array(obs))
            return np.tanh(obs[..., [CX + 3, NE, T]] * 50.0 - 0.5).astype(np.float32), state

    kw = {"patients": "validation-003", "session_s": 1.5}
    for with_start in (True, False):
        policy = TrainedPolicy(Model())
        assert policy.visit_cells == (3, 3, 3) and policy.frame_stack(DIM) == 1
        assert policy.visit_min_visits == 2
        env = RehabCircleV1Env(**kw)
        vec = VecVisitSummary(DummyVecEnv([lambda: RehabCircleV1Env(**kw)]), min_visits=2)
        vec.seed(5)
        expected = vec.reset()
        obs, _ = env.reset(seed=5)
        start = True
        for step in range(25):
            action, _ = policy.predict(obs, None, np.array([start]) if with_start else None)
            np.testing.assert_array_equal(policy.model.seen[-1], expected[0])
            expected, *_ = vec.step(action[None])
            obs, _, terminated, truncated, _ = env.step(action)
            start = terminated or truncated
            if start:
                assert step == 14
                obs, _ = env.reset()
        assert policy.model.seen[-1][DIM : DIM + N_CELLS].sum() == pytest.approx(1.0)
        # an episode start at any time starts a fresh tally, holding that observation only
        policy.predict(obs, None, np.array([True]))
        assert policy._visits.states[0].counts.sum() == 1


class _Recorder:
    """A model that records what it is handed and answers with a counter."""

    def __init__(self, dim: int, decision_s: float | None, constant: bool = False) -> None:
        from gymnasium import spaces

        self.constant = constant
        self.observation_space = spaces.Box(-10, 10, (dim,), np.float32)
        self.env_decision_s = decision_s
        self.seen: list = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):  # type: ignore[no-untyped-def]
        self.seen.append(np.array(obs))
        value = 1.0 if self.constant else 0.1 * len(self.seen) - 0.5
        return np.full((*np.shape(obs)[:-1], 3), value, np.float32), state


def test_a_model_of_longer_decisions_decides_every_hold_and_sees_the_means_by_hand() -> None:
    """At 1 s in an env of 0.1 s decisions: the model decides at the reset and every 10th
    decision after, its action held between; it sees the EMG channels and N_EMG averaged
    over the 10 intervals, every other entry as of the last."""
    from rehab_gym.agents.trained import TrainedPolicy

    env = RehabCircleV1Env(patients="validation-000", session_s=3.0)
    policy = TrainedPolicy(_Recorder(DIM, 1.0)).for_env(env)
    assert policy.hold == 10
    averaged = [i for i, n in enumerate(NAMES) if n == "n_emg" or n[4:].isdigit()]
    assert len(averaged) == 9
    rng = np.random.default_rng(2)
    rows = rng.uniform(0, 1, (21, DIM))
    rows[:, T] = np.arange(21) / 30.0
    actions = [policy.predict(r)[0] for r in rows]
    model = policy.model
    assert len(model.seen) == 3
    np.testing.assert_array_equal(model.seen[0], rows[0].astype(np.float32))
    for j, seen in enumerate(model.seen[1:], start=1):
        window = rows[10 * j - 9 : 10 * j + 1]
        want = window[-1].copy()
        want[averaged] = window[:, averaged].mean(axis=0)
        np.testing.assert_allclose(seen, want.astype(np.float32), rtol=1e-6)
    held = [a[0] for a in actions]
    assert held == pytest.approx([-0.4] * 10 + [-0.3] * 10 + [-0.2])
    # a new episode (time 0) decides at once and starts its own count
    again = policy.predict(rows[0])[0]
    assert again[0] == pytest.approx(-0.1) and len(model.seen) == 4


def test_coarse_play_sees_what_the_env_at_the_models_decisions_shows() -> None:
    """The same session played at 0.1 s decisions through ``for_env`` and at 1 s
    directly: the model is handed what the 1 s env observes. The target is the far
    corner, which the rate-limited centre does not reach in the session, so both
    move it at full speed along one path (a target reached within an interval is
    approached at one rate over the interval at 1 s, at full speed then held at 0.1 s,
    and the two paths differ by a few tenths of a millimetre). The centre and the time
    agree exactly; the arm's state and its EMG within 1e-3 (a session cut into 0.1 s
    intervals and one cut into 1 s intervals differ by that little: 0.3 mm/s of tip
    velocity, 2e-4 MVC, measured), where N_EMG of a decision (about 0.1) less its
    averaging would be off by several times that."""
    from rehab_gym.agents.trained import TrainedPolicy

    fine = RehabCircleV1Env(patients="validation-001", session_s=4.0)
    coarse = RehabCircleV1Env(patients="validation-001", session_s=4.0, decision_s=1.0)
    policy = TrainedPolicy(_Recorder(DIM, 1.0, constant=True)).for_env(fine)
    obs, _ = fine.reset(seed=3)
    decided = []
    for _ in range(31):
        n = len(policy.model.seen)
        action, _ = policy.predict(obs)
        if len(policy.model.seen) > n:
            decided.append(action)
        obs, *_ = fine.step(action)
    expected = [coarse.reset(seed=3)[0], *(coarse.step(a)[0] for a in decided[:-1])]
    assert len(policy.model.seen) == 4 == len(expected)
    for seen, want in zip(policy.model.seen, expected, strict=True):
        np.testing.assert_array_equal(seen[[CX, CY, CZ, T]], want[[CX, CY, CZ, T]])
        np.testing.assert_allclose(seen, want, atol=1e-3)


def test_coarse_play_refusals() -> None:
    from rehab_gym.agents.trained import TrainedPolicy

    env = RehabCircleV1Env(patients="validation-000", session_s=3.0)
    for decision in (0.15, 0.05):
        with pytest.raises(ValueError, match=f"decisions of {decision} s, which is not a whole"):
            TrainedPolicy(_Recorder(DIM, decision), name="M").for_env(env)
    # trained at the env's own decisions (or unrecorded: the default 0.1 s): plays every
    # decision
    assert TrainedPolicy(_Recorder(DIM, 0.1)).for_env(env).hold == 1
    assert TrainedPolicy(_Recorder(DIM, None)).for_env(env.action_map).hold == 1
    # a model saved before its decision was recorded trained at 0.1 s: refused in an env
    # of 0.3 s, and holds its action for two of an env's 0.05 s (it played every one)
    with pytest.raises(ValueError, match=r"^M records no decision length \(env_decision_s\), so it "
                       r"counts as trained at decisions of 0\.1 s \(if it was not, set model\."
                       r"env_decision_s and save it again\), which is not a whole"):  # fmt: skip
        TrainedPolicy(_Recorder(DIM, None), name="M").for_env(
            RehabCircleV1Env(patients="validation-000", session_s=3.0, decision_s=0.3)
        )
    fine = RehabCircleV1Env(patients="validation-000", session_s=3.0, decision_s=0.05)
    assert TrainedPolicy(_Recorder(DIM, None)).for_env(fine).hold == 2
    with pytest.raises(TypeError, match="names its observation entries; got CenterActionMap"):
        TrainedPolicy(_Recorder(DIM, 1.0)).for_env(env.action_map)
    policy = TrainedPolicy(_Recorder(DIM, 0.2), name="M").for_env(env)
    rows = np.zeros((2, DIM))
    rows[1, T] = 0.5  # one session starting, one half-way: not in step
    policy.predict(rows[:1].repeat(2, axis=0))
    with pytest.raises(ValueError) as err:
        policy.predict(rows, None, np.array([True, False]))
    assert str(err.value) == (
        "M decides every 2 decisions of this environment, and the environments of this "
        "batch are not in step; play them one by one"
    )


def test_coarse_play_in_pairs_over_a_batch_and_from_episode_start() -> None:
    """A model of 0.2 s in an env of 0.1 s (hold 2): a batch of two sessions in step
    gets both held actions; ``episode_start`` starts an episode at any time (a new
    decision at once, from that observation alone)."""
    from rehab_gym.agents.trained import TrainedPolicy

    env = RehabCircleV1Env(patients="validation-000", session_s=3.0)
    policy = TrainedPolicy(_Recorder(DIM, 0.2)).for_env(env)
    assert policy.hold == 2
    rows = np.random.default_rng(4).uniform(0, 1, (5, 2, DIM))
    rows[:, :, T] = (np.arange(5) / 30.0)[:, None]
    actions = [policy.predict(r)[0] for r in rows]
    assert all(a.shape == (2, 3) for a in actions)
    assert [a[0, 0] for a in actions] == pytest.approx([-0.4, -0.4, -0.3, -0.3, -0.2])
    model = policy.model
    averaged = [i for i, n in enumerate(NAMES) if n == "n_emg" or n[4:].isdigit()]
    want = rows[2].copy()
    want[:, averaged] = rows[1:3, :, averaged].mean(axis=0)
    np.testing.assert_allclose(model.seen[1], want.astype(np.float32), rtol=1e-6)
    # an episode start mid-session (not at time 0): decided at once, on that row alone
    row = rows[3].copy()
    row[:, T] = 5 / 30.0  # later than the last: only episode_start can mark the start
    policy.predict(row, None, np.array([True, True]))
    assert len(model.seen) == 4
    np.testing.assert_array_equal(model.seen[-1], row.astype(np.float32))


def test_coarse_play_averages_the_channels_by_name_in_any_wrapping() -> None:
    """The entries averaged are the 8 EMG channels and N_EMG, found by name: with
    sensor faults too (not the validity flags ``emg_valid_*``), through Gymnasium's
    wrappers and through a vector env."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rehab_gym.agents.trained import TrainedPolicy

    faulty = RehabCircleV1Env(patients="validation-000", session_s=3.0, faults="mild")
    names = [n for n, _ in faulty.obs_fields]
    want = [names.index(f"emg_{c}") for c in range(8)] + [names.index("n_emg")]
    assert names.index("emg_valid_0") not in want
    model = _Recorder(len(names), 1.0)
    assert TrainedPolicy(model).for_env(faulty)._averaged.tolist() == want
    faulty_vec = DummyVecEnv([lambda: RehabCircleV1Env(session_s=3.0, faults="mild")])
    assert TrainedPolicy(model).for_env(faulty_vec)._averaged.tolist() == want
    plain = [NAMES.index(f"emg_{c}") for c in range(8)] + [NE]
    made = gym.make("RehabCircle-v1", session_s=3.0)
    vec = DummyVecEnv([lambda: RehabCircleV1Env(session_s=3.0)])
    for env in (made, vec):
        policy = TrainedPolicy(_Recorder(DIM, 1.0)).for_env(env)
        assert policy.hold == 10 and policy._averaged.tolist() == plain
