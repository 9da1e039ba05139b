"""Boundary values of the environments' and policies' tolerances: inputs built to land
exactly on a tolerance, a tie or a budget, each against the behaviour documented at that
edge (written against the "margin" mutants mutation testing left alive, see
docs/mutation.md)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from rehab_gym.envs.rehab_circle_v1 import OBS_FIELDS, RehabCircleV1Env
from tests.conftest import steps_to_the_end


def test_a_session_ends_after_exactly_its_max_episode_steps_even_at_a_tie_of_the_clock() -> None:
    """A session of ``session_s`` lasts ``ceil(session_s / decision_s - 1e-9)`` decisions
    (``max_decisions``), and the environment
    ends it there itself. The hard case: a session 1e-9 s longer than two decisions'
    physics clock (MuJoCo's accumulated ``data.time``), where a clock-based end with a
    1e-9 s tolerance stopped after 2 decisions while ``max_decisions`` said 3
    (`_finish_step` 13, `>` for `>=`, now gone with the clock)."""
    env = RehabCircleV1Env(session_s=0.2)
    n, info = steps_to_the_end(env)
    assert (n, env.max_decisions, info["termination_reason"]) == (2, 2, "session_end")
    clock = env.session.time
    session_s = clock + 1e-9
    for _ in range(1000):  # land exactly on the old tolerance's edge
        if session_s - 1e-9 == clock:
            break
        session_s = math.nextafter(session_s, math.inf if session_s - 1e-9 < clock else 0.0)
    assert session_s - 1e-9 == clock, "no session length lands on the old tolerance's edge"
    tied = RehabCircleV1Env(session_s=session_s)
    assert tied.max_decisions == math.ceil(session_s / 0.1 - 1e-9) == 3
    n, info = steps_to_the_end(tied)
    assert (n, info["termination_reason"]) == (3, "session_end")
    for length, decisions in ((0.25, 3), (0.3, 3), (0.1, 1)):
        env = RehabCircleV1Env(session_s=length)
        assert steps_to_the_end(env)[0] == env.max_decisions == decisions


@functools.cache
def _clock_lag_of_a_600_s_session() -> float:
    """How far MuJoCo's accumulated clock (``data.time += timestep``) falls behind in a
    600 s session: 600 000 steps of 1 ms add up to 600 s - 7.3e-9 s, past the old end's
    1e-9 s tolerance."""
    total = 0.0
    for _ in range(600_000):
        total += 0.001
    return 600.0 - total


def _lagging_session(lag_s: float) -> RehabCircleV1Env:
    """A 0.3 s session, reset, with its physics clock ``lag_s`` behind its decisions."""
    env = RehabCircleV1Env(session_s=0.3)
    env.reset(seed=0)
    env.session.data.time -= lag_s
    return env


def test_a_long_session_ends_on_its_count_of_decisions_whatever_the_clock_says() -> None:
    """With the physics clock behind by the lag a 600 s session accumulates, a session
    still ends after exactly ``max_decisions`` decisions. The old end, read off the clock
    with a 1e-9 s tolerance, ran one decision more: 6001 of a 600 s session's 6000
    (``max_decisions``)."""
    assert _clock_lag_of_a_600_s_session() > 7e-9
    env = _lagging_session(_clock_lag_of_a_600_s_session())
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    ends = []
    for _ in range(5):  # bounded: the session has 3 decisions
        _, _, terminated, _, info = env.step(action)
        ends.append(terminated)
        if terminated:
            break
    assert ends == [False, False, True] and info["termination_reason"] == "session_end"


def test_a_failure_is_charged_the_decisions_left_by_count_whatever_the_clock_says(
    monkeypatch,
) -> None:  # type: ignore[no-untyped-def]
    """A failure in the last decision of a session cuts short only that decision, so its
    charge is the same whether or not the physics clock lags (by the lag of a 600 s
    session). The old count of the decisions left, read off the clock, charged two."""
    from tests.test_failures import _fail_at

    def last_failed(lag_s: float) -> tuple[float, dict]:
        _fail_at(monkeypatch, 3)
        env = _lagging_session(lag_s)
        action = np.zeros(env.action_space.shape, dtype=np.float32)
        for _ in range(3):
            _, reward, *_, info = env.step(action)
        monkeypatch.undo()
        return reward, info

    on_time, info = last_failed(0.0)
    assert info["failed"]
    lagging, info = last_failed(_clock_lag_of_a_600_s_session())
    assert info["failed"] and "UnstableSimulation" in info["termination_reason"]
    assert lagging == pytest.approx(on_time, rel=1e-6)


@pytest.mark.parametrize("decision_s", [1e-12, 4.9e-12, 0.002, 0.0049])
def test_a_decision_shorter_than_one_control_tick_is_refused(decision_s: float) -> None:
    """A decision is a whole number of 5 ms ticks, at least one: 1e-12 s is within 1e-9
    of zero ticks and was accepted, giving decisions that run no physics and a session
    that never ends. Once zero ticks are refused, the tolerance's own edge (`_init_common`
    31, `>=` for `>`) is out of reach: a tick count of at least 0.5 differs from its
    nearest integer by a multiple of 2**-53, and 1e-9 is not one."""
    with pytest.raises(ValueError, match=r"multiple of 0\.005 s"):
        RehabCircleV1Env(decision_s=decision_s)
    assert not ((1e-9) / 2.0**-53).is_integer()
    assert RehabCircleV1Env(decision_s=0.005, session_s=0.01).ticks_per_decision == 1


# -- episodes, the dwelling cycle, the paper's baseline, BO ------------------------------


def _landing(start: float, expression, target: float) -> float:  # type: ignore[no-untyped-def]
    """The float nearest ``start`` for which ``expression(x) == target`` exactly: a setting
    that lands a tolerance test on its edge."""
    up = down = start
    for _ in range(100_000):
        for x in (up, down):
            if expression(x) == target:
                return x
        up, down = math.nextafter(up, math.inf), math.nextafter(down, -math.inf)
    raise AssertionError(f"no float near {start} gives {target}")


def test_episode_states_at_their_two_tolerances() -> None:
    """An observation at a time of at most 1e-9 s is an episode's first; so is one earlier
    than the last by more than 1e-9 s. At the edges, with decisions of 1e-9 s (so the
    snapped times are exact multiples): a second observation at exactly 1e-9 s starts
    another episode (`step` 40, `<` for `<=`), one exactly 1e-9 s before the last does
    not (`step` 42, `<=` for `<`)."""
    from rehab_gym.agents.episodes import EpisodeStates

    def row(t: float) -> np.ndarray:
        obs = np.zeros(len(OBS_FIELDS), np.float32)
        obs[-1] = t  # a session of 1 s: the time fraction is the time
        return obs

    states = EpisodeStates(dict, 1.0, 1e-9)
    _, [(first, t)], _ = states.step(row(1e-9))
    assert t == 1e-9
    _, [(second, t)], _ = states.step(row(1e-9))
    assert t == 1e-9 and second is not first  # at 1e-9 s: a new episode again
    # k decisions, then k - 1: exactly 1e-9 s earlier in floats for some k
    k = next(k for k in range(3, 100) if k * 1e-9 - 1e-9 == (k - 1) * 1e-9)
    _, [(third, _)], _ = states.step(row(k * 1e-9))
    assert third is second
    _, [(fourth, t)], _ = states.step(row((k - 1) * 1e-9))
    assert t == (k - 1) * 1e-9
    assert fourth is third  # not earlier by more than 1e-9 s: the same episode
    _, [(fifth, _)], _ = states.step(row((k - 3) * 1e-9))
    assert fifth is not fourth  # 2e-9 s earlier: a new one


def test_a_settle_and_a_dwell_at_their_tolerance_last_their_whole_decisions() -> None:
    """A phase of ``settle_s`` (or ``dwell_s``) ends at the first decision no earlier than
    its start plus its length less 1e-9 s. Settings that land exactly on that edge: a
    settle of two decisions (0.25 s) plus 1e-9 s still dwells from 0.25 s (`act` 35, `>`
    for `>=`); a dwell of ten decisions plus 1e-9 s still measures ten intervals
    (`act` 47)."""
    from tests.test_mutation_agents import EXACT_DT, _drive, _ExactMap, _Scripted

    env = _ExactMap()
    settle = _landing(0.25 + 1e-9, lambda s: 0.0 + s - 1e-9, 2 * EXACT_DT)
    policy = _Scripted(env, [], np.zeros(3), settle_s=settle, dwell_s=1.25)
    _drive(policy, lambda c, k: 0.1, 20, env.action_map)
    [dwell] = policy.last_episode.dwells
    assert dwell.started_s == 2 * EXACT_DT and dwell.samples == 10
    dwell_s = _landing(1.25 + 1e-9, lambda d: 0.25 + d - 1e-9, 12 * EXACT_DT)
    policy = _Scripted(env, [], np.zeros(3), settle_s=0.25, dwell_s=dwell_s)
    _drive(policy, lambda c, k: 0.1, 20, env.action_map)
    [dwell] = policy.last_episode.dwells
    assert dwell.started_s == 2 * EXACT_DT and dwell.samples == 10
    assert policy.last_episode.extra["held_from_s"] == 12 * EXACT_DT


def _exactly_away(now: np.ndarray, distance: float) -> np.ndarray:
    """A centre whose ``np.linalg.norm(now - centre)`` is exactly ``distance``."""
    target = now.copy()
    target[0] = _landing(
        now[0] + distance,
        lambda x: float(np.linalg.norm(now - np.array([x, now[1], now[2]]))),
        distance,
    )
    return target


def test_a_centre_exactly_the_arrival_tolerance_away_counts_as_reached() -> None:
    """A centre within ARRIVAL_TOLERANCE_M (0.1 mm) of the observed one counts as reached,
    0.1 mm included. The first centre exactly 0.1 mm from where the session starts: it
    settles at once, dwelling from 0.25 s (`act` 27, `<` for `<=`, would travel first);
    a next centre exactly 0.1 mm from where the dwell ended: it settles at once too
    (`act` 91)."""
    from rehab_gym.agents.dwelling import ARRIVAL_TOLERANCE_M
    from rehab_gym.agents.episodes import observed_center
    from tests.test_mutation_agents import EXACT_DT, _drive, _ExactMap, _Scripted

    assert ARRIVAL_TOLERANCE_M == 1e-4
    env = _ExactMap()
    am = env.action_map
    row = np.zeros(len(OBS_FIELDS), np.float32)
    row[9:12] = am.circle_to_action(np.zeros(3))
    start = observed_center(am, row.astype(float))

    class FirstNear(_Scripted):
        def first_center(self, ep):  # type: ignore[no-untyped-def]
            return _exactly_away(start, 1e-4)

    policy = FirstNear(env, [], np.zeros(3), settle_s=0.25, dwell_s=1.25)
    _drive(policy, lambda c, k: 0.1, 1, am)
    assert policy.last_episode.phase == "settle"  # at the first decision
    _drive(policy, lambda c, k: 0.1, 20, am)
    assert policy.last_episode.dwells[0].started_s == 2 * EXACT_DT

    class NextNear(_Scripted):
        def next_center(self, ep, t):  # type: ignore[no-untyped-def]
            if len(ep.dwells) > 1:
                return None
            return _exactly_away(np.array(ep.path[-1][1]), 1e-4)

    policy = NextNear(env, [], np.zeros(3), settle_s=0.25, dwell_s=1.25)
    _drive(policy, lambda c, k: 0.1, 40, am)
    _, second = policy.last_episode.dwells
    # the first dwell ends at 1.5 s; settled at once, the second starts 0.25 s later
    assert policy.last_episode.path[12][0] == 1.5 and second.started_s == 1.75


def test_the_baselines_assessment_at_its_tolerance_ends_on_its_whole_decisions() -> None:
    """The assessment lasts ``levels * level_s`` to within 1e-9 s: two levels whose
    assessment is six decisions (0.75 s) plus exactly 1e-9 s hand over to the adapted
    circle at the decision at 0.75 s (`act` 21, `<=` for `<`, would spiral one decision
    longer)."""
    from rehab_gym.agents.baseline import NestedPolynomialBaseline
    from tests.test_mutation_agents import EXACT_DT, EXACT_S, _ExactMap

    env = _ExactMap()
    am = env.action_map
    level_s = _landing((0.75 + 1e-9) / 2, lambda s: 2 * s - 1e-9, 6 * EXACT_DT)
    policy = NestedPolynomialBaseline(env, levels=2, level_s=level_s)
    assert policy.assessment_s - 1e-9 == 6 * EXACT_DT
    obs = np.zeros(len(OBS_FIELDS), np.float32)
    actions = []
    for k in range(8):
        obs[-1] = k * EXACT_DT / EXACT_S
        actions.append(policy.predict(obs)[0])
    upper = am.circle_to_action(*policy.spiral_circle(5 * EXACT_DT))  # the second level
    np.testing.assert_array_equal(actions[5], upper)
    held = policy._episodes.states[0].held
    assert held is not None  # adapted at 0.75 s: every action from there on is the held one
    for a in actions[6:]:
        np.testing.assert_array_equal(a, held)
    assert not np.array_equal(held, upper)


def test_each_gp_fit_of_bo_draws_from_its_own_seeded_stream(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """BO's ``seed`` seeds the hyperparameter fit's restarts: the fit after n dwells draws
    from torch's generator seeded with ``seed + n``, inside ``torch.random.fork_rng`` so
    the caller's stream is left as it was (`_model` 14, ``seed - n``, would seed 2 and 1
    here instead of 8 and 9)."""
    import torch

    from rehab_gym.agents.bo import BayesianOptimization
    from tests.test_contest_policies import KnownLandscape, bowl, play

    seeds: list[int] = []
    real = torch.manual_seed

    def spy(seed):  # type: ignore[no-untyped-def]
        seeds.append(int(seed))
        return real(seed)

    env = KnownLandscape(bowl, session_s=20.0)
    policy = BayesianOptimization(env, budget=4, initial=2, seed=5)
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    monkeypatch.setattr(torch, "manual_seed", spy)
    play(env, policy)
    monkeypatch.undo()
    assert len(policy.last_episode.dwells) == 4
    assert seeds == [5 + 3, 5 + 4]  # the fits after 3 dwells (next centre) and 4 (final)
    assert torch.equal(torch.random.get_rng_state(), before)


# -- the probe policy ---------------------------------------------------------------------


def _probe_setting():  # type: ignore[no-untyped-def]
    from tests.test_contest_policies import MINIMUM, KnownLandscape, bowl
    from tests.test_probe import POPULATION, model_predicting, rows_with

    env = KnownLandscape(bowl)
    return env, model_predicting(env, MINIMUM, POPULATION), rows_with(np.zeros(9), np.zeros((9, 3)))


def test_a_candidate_predicted_to_save_exactly_min_gain_is_tried() -> None:
    """With ``min_gain`` g a candidate is tried when its predicted log effort is at most
    the population point's less log(1 + g); exactly at that bar it is tried
    (`predicted` 26, `>=` for `>`, would stop)."""
    from rehab_gym.agents.probe import ProbeAndVerify, probe_features

    env, model, rows = _probe_setting()
    score = ProbeAndVerify(env, model=model)._predict(probe_features(rows))
    policy = ProbeAndVerify(env, model=model)
    at_population = score[policy._population_point]
    best = float(score.min())
    gain = _landing(math.expm1(at_population - best), lambda g: at_population - math.log1p(g), best)
    assert ProbeAndVerify(env, model=model, min_gain=gain).predicted(rows).shape == (1, 3)
    above = math.nextafter(gain, math.inf)
    while at_population - math.log1p(above) >= best:
        above = math.nextafter(above, math.inf)
    assert ProbeAndVerify(env, model=model, min_gain=above).predicted(rows).shape == (0, 3)


def test_a_candidate_exactly_at_the_spacing_less_its_tolerance_is_tried() -> None:
    """Candidates keep ``min_spacing_m`` from the population centre and each other, to
    within 1e-12 m: a spacing set so that the best grid point lies exactly 1e-12 m short
    of it keeps that point (`predicted` 35, `>` for `>=`, would skip to the next)."""
    from rehab_gym.agents.probe import ProbeAndVerify

    env, model, rows = _probe_setting()
    policy = ProbeAndVerify(env, model=model)
    [best] = policy.predicted(rows)
    d = float(np.linalg.norm(best - policy.population))
    assert d > 0.01
    spacing = _landing(d + 1e-12, lambda s: s - 1e-12, d)
    np.testing.assert_array_equal(
        ProbeAndVerify(env, model=model, min_spacing_m=spacing).predicted(rows), [best]
    )
    wider = ProbeAndVerify(env, model=model, min_spacing_m=math.nextafter(spacing, 1.0))
    assert not np.array_equal(wider.predicted(rows), [best])


def test_ties_of_predicted_effort_go_to_the_grid_order() -> None:
    """Among grid points predicted alike, the earlier in the grid comes first (a stable
    sort): with three levels over the 125 points in a random order, the candidates are
    the first points of the lowest level, as Python's sort by (prediction, index) lists
    them. NumPy's default sort lists them otherwise for this data (`predicted` 18, 20:
    `argsort` without ``kind="stable"``)."""
    from rehab_gym.agents.probe import ProbeAndVerify

    env, model, rows = _probe_setting()
    levels = np.random.default_rng(0).integers(0, 3, len(model["model"]["grid_m"]))
    model["model"]["log_effort_mean"] = levels.astype(float).tolist()
    policy = ProbeAndVerify(env, model=model, candidates=5, min_spacing_m=0.0)
    by_order = sorted(range(len(levels)), key=lambda i: (levels[i], i))[:5]
    assert list(np.argsort(levels.astype(float))[:5]) != by_order  # the data tells them apart
    np.testing.assert_array_equal(policy.predicted(rows), policy._grid[by_order])


def test_a_candidate_measured_exactly_margin_above_the_probe_is_held() -> None:
    """The population centre is taken back only when the candidate measured more than
    ``1 + margin`` times the probe: noise-free N_EMG 1.0 at the population centre and
    exactly 1.25 elsewhere, with a margin of 0.25, keeps the candidate (`final_center`
    28, `<=` for `<`, would go back)."""
    from rehab_gym.agents.probe import ProbeAndVerify
    from tests.test_contest_policies import MINIMUM, KnownLandscape, play
    from tests.test_probe import POPULATION, model_predicting

    env = KnownLandscape(lambda c: 1.0, noise=0.0)
    home = env.action_map.project(POPULATION)
    env = KnownLandscape(lambda c: 1.0 + 0.25 * (np.linalg.norm(c - home) > 0.005), noise=0.0)
    policy = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION), margin=0.25)
    final = play(env, policy)
    probe, candidate = policy.last_episode.dwells
    assert (probe.n_emg, candidate.n_emg) == (1.0, 1.25)
    assert probe.n_emg * 1.25 == candidate.n_emg
    np.testing.assert_allclose(final, candidate.center, atol=1e-9)


def test_leave_one_out_keeps_a_patient_whose_map_saves_exactly_one_percent() -> None:
    """``compare`` scores ``gap_closed`` for a patient whose least effort saves at least
    MIN_GAP_FRACTION (1 %) of the reference's; leave-one-out keeps the same patients. A
    map saving exactly 1 % (100 at the origin, 99 at best) is kept, as ``compare``'s
    ``gap_closed`` keeps it (`leave_one_out` 48, `>` for `>=`, would leave it out)."""
    from rehab_gym.agents.compare import MIN_GAP_FRACTION, gap_closed
    from rehab_gym.agents.probe import N_FEATURES, leave_one_out

    grid = np.array([[0.01, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.01, 0.0]])  # origin: point 2
    edge = np.array([99.5, 100.0, 99.0])
    assert MIN_GAP_FRACTION * 100.0 == 100.0 - 99.0
    assert gap_closed(100.0, 99.0, 99.0) == 1.0  # compare scores such a patient
    ids = [f"train-{i:03d}" for i in range(4)]
    maps = {ids[0]: edge, **{p: np.array([1.0, 3.0, 2.0]) for p in ids[1:]}}
    features = {p: [np.full(N_FEATURES, float(i))] for i, p in enumerate(ids)}
    assert leave_one_out(features, maps, grid, alpha=1e6)["patients"] == 4
    maps[ids[0]] = np.array([99.5, 100.0, 99.01])  # saves 0.99 %: left out
    assert leave_one_out(features, maps, grid, alpha=1e6)["patients"] == 3


def test_a_model_fitted_exactly_the_tolerance_off_the_envs_decisions_is_accepted() -> None:
    """A probe model records the decision length it was fitted at; the policy accepts an
    env whose decisions differ from it by at most 1e-9 s. An env's decisions (whole 5 ms
    ticks) and a float 1e-9 s from one never differ by exactly the float 1e-9, so the
    edge is built on an action map of 2**-31 s (0.47 ns) decisions, where it is exact
    (`__init__` 41, `>=` for `>`, would refuse it)."""
    from rehab_gym import paper
    from rehab_gym.agents.probe import ProbeAndVerify
    from rehab_gym.task.action_map import CenterActionMap

    _, model, _ = _probe_setting()
    am = CenterActionMap(paper.admissible_box(), 0.05, 60.0, 2.0**-31, 0.02)
    model["decision_s"] = 2.0**-31 + 1e-9
    assert abs(model["decision_s"] - 2.0**-31) == 1e-9
    assert ProbeAndVerify(am, model=model).action_map is am
    model["decision_s"] = math.nextafter(model["decision_s"], 1.0)
    with pytest.raises(ValueError, match=r"fitted on \S+ s decisions"):
        ProbeAndVerify(am, model=model)
