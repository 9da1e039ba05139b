"""The oracle's search logic on landscapes with known minima (written against the mutants
mutation testing left alive, see docs/mutation.md).

The simulator is replaced by known effort functions: the evaluator of :func:`effort_map`
is injectable, and the session search's cost is :func:`rehab_gym.oracle.session_effort`,
patched here, so each test knows where the least effort lies.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rehab_gym import oracle
from rehab_gym.geometry import Box
from rehab_gym.oracle import (
    SESSION_ORACLE_GRID,
    CircleEffort,
    CircleEvaluator,
    EffortMap,
    centre_region,
    effort_map,
    effort_maps,
    oracle_spread,
    population_center,
    session_effort,
    session_oracle,
    session_oracles,
)
from rehab_gym.physiology.patient import DEFAULT_PATIENT, get_patient

#: the centre region for r = 0.05 m (the issue's numbers)
REGION_LO = np.array([-0.02, -0.06, -0.02])
REGION_HI = np.array([0.02, 0.07, 0.015])


class Bowl:
    """A known landscape: effort ``1 + |(c - minimum) / scale|^2``; counts its calls."""

    def __init__(self, minimum, scale=(0.01, 0.01, 0.01)) -> None:  # type: ignore[no-untyped-def]
        self.minimum = np.asarray(minimum, dtype=float)
        self.scale = np.asarray(scale, dtype=float)
        self.calls: list[tuple[float, float, float]] = []

    def effort(self, center) -> float:  # type: ignore[no-untyped-def]
        d = (np.asarray(center, dtype=float) - self.minimum) / self.scale
        return 1.0 + float(d @ d)

    def __call__(self, center) -> CircleEffort:  # type: ignore[no-untyped-def]
        key = tuple(round(float(v), 9) for v in center)
        self.calls.append(key)  # type: ignore[arg-type]
        e = self.effort(key)
        return CircleEffort(key, e, 2.0 * e, 0.5)  # type: ignore[arg-type]


def _circle(center, effort: float) -> CircleEffort:  # type: ignore[no-untyped-def]
    return CircleEffort(tuple(center), effort, effort, 0.0)


# -- EffortMap -------------------------------------------------------------------------


def test_effort_map_oracle_worst_and_lookup_by_centre() -> None:
    a, b, c = _circle((0, 0, 0), 0.3), _circle((0.01, 0, 0), 0.1), _circle((0, 0.01, 0), 0.7)
    emap = EffortMap("p", 0.05, 10.0, centre_region(), circles=[a, b, c])
    assert emap.oracle is b and emap.worst is c
    assert emap.at((0.01, 0.0, 0.0)) is b
    assert emap.at((0.01 + 5e-10, 0.0, 0.0)) is b  # within 1e-9
    assert emap.at((0.01 + 5e-6, 0.0, 0.0)) is None
    # near the origin only the absolute 1e-9 counts: 5 nm off is another circle
    assert emap.at((5e-10, 0.0, 0.0)) is a
    assert emap.at((5e-9, 0.0, 0.0)) is None
    assert emap.at((0.02, 0.0, 0.0)) is None


# -- effort_map: grid and compass search -----------------------------------------------


def test_the_grid_spans_the_centre_region_and_records_every_effort() -> None:
    bowl = Bowl((0.013, -0.025, 0.004))
    emap = effort_map(DEFAULT_PATIENT, grid=(3, 6, 3), refine_levels=0, evaluator=bowl)
    assert emap.patient_id == "default" and emap.radius_m == 0.05 and emap.omega == 10.0
    np.testing.assert_allclose(emap.region.lo, REGION_LO, atol=1e-12)
    np.testing.assert_allclose(emap.region.hi, REGION_HI, atol=1e-12)
    x, y, z = emap.grid_axes  # type: ignore[misc]
    np.testing.assert_allclose(x, [-0.02, 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(y, [-0.06, -0.034, -0.008, 0.018, 0.044, 0.07], atol=1e-12)
    np.testing.assert_allclose(z, [-0.02, -0.0025, 0.015], atol=1e-12)
    assert emap.grid_effort.shape == (3, 6, 3)  # type: ignore[union-attr]
    for i, xv in enumerate(x):
        for j, yv in enumerate(y):
            for k, zv in enumerate(z):
                want = bowl.effort((xv, yv, zv))
                assert emap.grid_effort[i, j, k] == pytest.approx(want, rel=1e-9)  # type: ignore[index]
    # no refinement: the oracle is the grid point nearest the bowl's minimum
    assert emap.oracle.center == pytest.approx((0.02, -0.034, -0.0025), abs=1e-12)


def test_the_origin_is_evaluated_even_off_the_grid() -> None:
    emap = effort_map(DEFAULT_PATIENT, grid=(2, 2, 2), refine_levels=0, evaluator=Bowl((0, 0, 0)))
    assert len(emap.circles) == 9  # 8 corners and the origin
    origin = emap.at((0.0, 0.0, 0.0))
    assert origin is not None and emap.oracle is origin
    # on the grid (steps of 20, 10 and 5 mm), the origin is not listed twice
    bowl = Bowl((0, 0, 0))
    emap = effort_map(DEFAULT_PATIENT, grid=(3, 14, 8), refine_levels=0, evaluator=bowl)
    assert len(emap.circles) == 3 * 14 * 8
    assert emap.at((0.0, 0.0, 0.0)) is emap.oracle


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_the_compass_search_halves_its_step_each_level(levels) -> None:
    """On a separable bowl the search ends within half its last step of the minimum on
    every axis; the last step is the grid step / 2**levels, so each level sharpens it."""
    minimum = np.array([0.0071, 0.0233, -0.0117])
    bowl = Bowl(minimum)
    grid = (3, 6, 3)
    emap = effort_map(DEFAULT_PATIENT, grid=grid, refine_levels=levels, evaluator=bowl)
    grid_step = (REGION_HI - REGION_LO) / (np.array(grid) - 1)
    last = grid_step / 2**levels
    best = np.array(emap.oracle.center)
    assert np.all(np.abs(best - minimum) <= last / 2 + 1e-9), (best, last)
    # and not already within the next level's bound on every axis by chance
    assert np.any(np.abs(best - minimum) > last / 4)
    # every refined centre is on the lattice of that level
    offsets = (best - REGION_LO) / last
    np.testing.assert_allclose(offsets, np.round(offsets), atol=1e-6)
    # every evaluated centre is recorded once
    centres = [c.center for c in emap.circles]
    assert len(set(centres)) == len(centres)
    assert set(centres) == set(bowl.calls)


def test_the_compass_search_stays_in_the_region() -> None:
    """A minimum beyond the region's upper x face: the search stops on the face."""
    emap = effort_map(DEFAULT_PATIENT, grid=(2, 2, 2), refine_levels=2, evaluator=Bowl((0.5, 0, 0)))
    best = emap.oracle.center
    assert best[0] == pytest.approx(REGION_HI[0], abs=1e-12)
    assert all(emap.region.contains(np.array(c.center)) for c in emap.circles)


def test_a_flat_landscape_ends_the_search_at_once() -> None:
    """Only strictly better centres are taken: a flat landscape moves nowhere."""

    class Flat(Bowl):
        def effort(self, center) -> float:  # type: ignore[no-untyped-def]
            return 1.0

    flat = Flat((0, 0, 0))
    emap = effort_map(DEFAULT_PATIENT, grid=(2, 2, 2), refine_levels=2, evaluator=flat)
    assert emap.oracle is emap.circles[0]  # the first grid point
    assert emap.oracle.center == pytest.approx(tuple(REGION_LO), abs=1e-12)


def test_grids_of_two_points_per_axis_are_accepted() -> None:
    effort_map(DEFAULT_PATIENT, grid=(2, 2, 2), refine_levels=0, evaluator=Bowl((0, 0, 0)))
    for bad in [(1, 2, 2), (2, 1, 2), (2, 2, 1), (0, 3, 3)]:
        with pytest.raises(ValueError, match="at least 2 points per axis"):
            effort_map(DEFAULT_PATIENT, grid=bad, evaluator=Bowl((0, 0, 0)))


def test_effort_maps_in_processes_are_the_serial_ones() -> None:
    patients = [get_patient("validation-000"), get_patient("validation-001")]
    kw = {"grid": (2, 3, 2), "refine_levels": 1, "evaluator": Bowl((0.004, 0.01, -0.003))}
    serial = effort_maps(patients, jobs=1, **kw)
    parallel = effort_maps(patients, jobs=2, **kw)
    assert [m.patient_id for m in parallel] == ["validation-000", "validation-001"]
    for s, p in zip(serial, parallel, strict=True):
        assert s.circles == p.circles
        np.testing.assert_array_equal(s.grid_effort, p.grid_effort)  # type: ignore[arg-type]


# -- CircleEvaluator ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"radius": 0.0}, "radius must be a positive"),
        ({"radius": -0.01}, "radius must be a positive"),
        ({"radius": float("nan")}, "radius must be a positive"),
        ({"radius": float("inf")}, "radius must be a positive"),
        ({"omega": 0.0}, "omega must be a positive"),
        ({"omega": float("nan")}, "omega must be a positive"),
        ({"omega": float("inf")}, "omega must be a positive"),
    ],
)
def test_the_evaluator_refuses_a_bad_circle(kwargs, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        CircleEvaluator(DEFAULT_PATIENT, **kwargs)


# -- oracle_spread -----------------------------------------------------------------------


def _map_with_oracle(center, region: Box) -> EffortMap:  # type: ignore[no-untyped-def]
    return EffortMap("p", 0.05, 10.0, region, circles=[_circle(center, 0.1), _circle((0, 0, 0), 1)])


def test_spread_of_known_oracle_centres() -> None:
    region = Box((-0.02, -0.06, -0.02), (0.02, 0.07, 0.015))
    maps = [
        _map_with_oracle((0.02, 0.07, 0.015), region),  # the upper corner
        _map_with_oracle((-0.02, -0.06, -0.02 + 5e-7), region),  # the lower one, within 1e-6
        _map_with_oracle((0.02, 0.07, 0.015 - 5e-6), region),  # near a corner, not at one
        _map_with_oracle((0.02 - 5e-7, 0.07, 0.015), region),  # the upper corner again
    ]
    spread = oracle_spread(maps)
    mean = np.array([0.009999875, 0.0375, 0.006248875])
    assert spread.mean_center == pytest.approx(tuple(mean), abs=1e-15)
    distances = [np.linalg.norm(np.array(m.oracle.center) - mean) for m in maps]
    assert spread.mean_distance_mm == pytest.approx(1e3 * sum(distances) / 4, rel=1e-12)
    assert spread.mean_distance_mm == pytest.approx(52.667, abs=1e-3)
    assert spread.at_a_corner == 3
    assert spread.distinct_corners == 2


# -- population_center -------------------------------------------------------------------


def test_population_centre_origin_effort_is_at_the_grid_point_nearest_the_origin() -> None:
    axes = [
        np.array([-0.02, 0.001, 0.02]),
        np.array([-0.06, -0.002, 0.07]),
        np.array([0.003, 0.01]),
    ]
    m = np.arange(18, dtype=float).reshape(3, 3, 2) + 1.0
    m[2, 0, 1] = 0.5
    pc = population_center(axes, [m, m + 1.0], ["a", "b"])
    assert pc.center == (0.02, -0.06, 0.01)
    assert pc.mean_effort == pytest.approx(1.0)
    assert pc.origin_effort == pytest.approx(m[1, 1, 0] + 0.5)
    assert pc.patients == ("a", "b")


NEEDS_MAPS = r"^population_center needs at least one effort map \(nx, ny, nz\)$"


def test_population_centre_needs_a_stack_of_maps() -> None:
    axes = [np.array([0.0, 1.0])] * 3
    with pytest.raises(ValueError, match=NEEDS_MAPS):
        population_center(axes, [], [])
    with pytest.raises(ValueError, match=NEEDS_MAPS):
        population_center(axes, [np.ones((2, 2))], ["a"])
    with pytest.raises(ValueError, match=NEEDS_MAPS):
        population_center(axes, np.zeros((0, 2, 2, 2)), [])
    # one map alone is its own mean
    m = np.ones((2, 2, 2))
    m[1, 0, 1] = 0.25
    assert population_center(axes, [m], ["a"]).center == (1.0, 0.0, 1.0)


# -- session_oracle: the compass search on the environment's sessions -------------------


@pytest.fixture
def session_landscape(monkeypatch):  # type: ignore[no-untyped-def]
    """Replaces the sessions by a known landscape; returns the list of centres asked."""
    asked: list[tuple[float, ...]] = []
    state: dict[str, object] = {"f": None}

    def fake(env, center, seed):  # type: ignore[no-untyped-def]
        asked.append(tuple(float(v) for v in center))
        e = state["f"](np.asarray(center, dtype=float))  # type: ignore[operator]
        return e, 3.0 * e + seed

    monkeypatch.setattr(oracle, "session_effort", fake)
    return asked, state


def test_the_session_grid_step_is_the_documented_one(session_landscape) -> None:
    asked, state = session_landscape
    state["f"] = Bowl((0.0, 0.0, 0.0)).effort
    res = session_oracle(DEFAULT_PATIENT, start=(0.0, 0.0, 0.0), levels=1, seed=4)
    assert SESSION_ORACLE_GRID == (5, 9, 5)
    assert res.grid_step == pytest.approx((0.01, 0.01625, 0.00875), abs=1e-12)
    assert res.center == (0.0, 0.0, 0.0)
    assert res.effort_truth == pytest.approx(1.0)
    assert res.n_emg_mvc == pytest.approx(3.0 + 4)  # the fake's second number, seed 4
    assert res.seed == 4 and res.patient_id == "default"
    # the start and its six neighbours, each asked once
    assert res.evaluations == len(asked) == len(set(asked)) == 7


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_the_session_search_ends_within_half_its_last_step(session_landscape, levels) -> None:
    asked, state = session_landscape
    minimum = np.array([0.0063, 0.0291, -0.0071])
    state["f"] = Bowl(minimum).effort
    res = session_oracle(DEFAULT_PATIENT, start=(-0.02, -0.06, 0.015), levels=levels)
    step = np.array(res.grid_step)
    last = step / 2 ** (levels - 1)
    best = np.array(res.center)
    assert np.all(np.abs(best - minimum) <= last / 2 + 1e-9), (best, last)
    assert np.any(np.abs(best - minimum) > last / 4)
    assert res.evaluations == len(set(asked)) == len(asked)


def test_the_session_search_clips_its_start_and_stays_in_the_region(session_landscape) -> None:
    asked, state = session_landscape
    state["f"] = Bowl((1.0, -1.0, 1.0)).effort  # beyond the corner (hi, lo, hi)
    res = session_oracle(DEFAULT_PATIENT, start=(0.5, 0.5, -0.5), levels=2)
    assert res.center == pytest.approx((0.02, -0.06, 0.015), abs=1e-12)
    pts = np.array(asked)
    assert np.all(pts >= REGION_LO - 1e-12) and np.all(pts <= REGION_HI + 1e-12)


def _rugged(c: np.ndarray) -> float:
    """Many local minima finer than the grid: halved steps get caught in them."""
    u = c / np.array([0.01, 0.01625, 0.00875])
    return float(np.sum((u - 1.3) ** 2) + 3.0 * np.sum(np.sin(7.1 * u) ** 2))


def test_no_grid_neighbour_beats_the_session_oracle(session_landscape) -> None:
    """The docstring's guarantee, on a rugged landscape that makes the search restart."""
    asked, state = session_landscape
    state["f"] = _rugged
    res = session_oracle(DEFAULT_PATIENT, start=(-0.02, -0.06, -0.02), levels=3)
    best = np.array(res.center)
    step = np.array(res.grid_step)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = best.copy()
            n[axis] = np.clip(n[axis] + sign * step[axis], REGION_LO[axis], REGION_HI[axis])
            assert _rugged(best) <= _rugged(n), (axis, sign)
    assert res.effort_truth == pytest.approx(_rugged(best))
    assert res.effort_truth <= min(_rugged(np.array(c)) for c in asked)


def test_session_oracles_in_processes_are_the_serial_ones(session_landscape) -> None:
    _, state = session_landscape
    state["f"] = Bowl((0.004, 0.02, -0.006)).effort
    patients = [get_patient("validation-000"), get_patient("validation-001")]
    kw = {"levels": 2, "starts": [(0.0, 0.0, 0.0), (0.02, 0.07, 0.015)]}
    serial = session_oracles(patients, [1, 2], jobs=1, **kw)
    parallel = session_oracles(patients, [1, 2], jobs=2, **kw)
    assert serial == parallel
    assert [o.seed for o in serial] == [1, 2]
    assert [o.patient_id for o in serial] == ["validation-000", "validation-001"]
    with pytest.raises(ValueError):
        session_oracles(patients, [1], jobs=1)


# -- session_effort and CircleEvaluator on the simulator (short) -----------------------------


def test_session_effort_is_the_mean_of_the_sessions_steps() -> None:
    """Against a plain loop over the same short session (three decisions)."""
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=0.3)
    center = (0.01, -0.02, 0.005)
    truth, n_emg = session_effort(env, center, seed=3)
    env.reset(seed=3)
    infos = [env.step(env.action_map.circle_to_action(center))[-1] for _ in range(3)]
    assert truth == pytest.approx(np.mean([i["effort_truth"] for i in infos]), rel=1e-12)
    assert n_emg == pytest.approx(np.mean([i["n_emg_mvc"] for i in infos]), rel=1e-12)
    assert env.session.time == pytest.approx(0.3)  # type: ignore[union-attr]


def test_a_failed_session_is_an_error_naming_the_centre_and_the_reason(monkeypatch) -> None:
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients="default", session_s=0.3)
    calls = {"n": 0}

    def failing(action):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        info = {"failed": calls["n"] == 2, "termination_reason": "physics diverged"}
        return None, 0.0, False, False, {**info, "effort_truth": 1.0, "n_emg_mvc": 1.0}

    monkeypatch.setattr(env, "step", failing)
    with pytest.raises(
        RuntimeError, match=r"the oracle's session at \(0.0, 0.0, 0.0\) failed: physics diverged"
    ):
        session_effort(env, (0.0, 0.0, 0.0), seed=0)


def test_the_evaluator_caches_by_the_centre_rounded_to_the_nanometre() -> None:
    ev = CircleEvaluator(DEFAULT_PATIENT, warmup_s=0.05, periods=1)
    a = ev((0.01, 0.0, -0.005))
    assert a.center == (0.01, 0.0, -0.005)
    assert ev(np.array([0.01 + 2e-10, 0.0, -0.005])) is a
    b = ev((0.01 + 2e-9, 0.0, -0.005))
    assert b is not a and b.center == (0.010000002, 0.0, -0.005)
    assert a.effort_truth > 0 and a.n_emg > 0 and np.isfinite(a.rmse_mm)


def test_effort_map_builds_its_evaluator_from_its_arguments(monkeypatch) -> None:
    """Without an evaluator, one is made for the patient, radius, omega and seed given
    (seed 0 and two refinement levels by default)."""
    made: list[dict[str, object]] = []

    class Recording(Bowl):
        def __init__(self, patient, **kwargs) -> None:  # type: ignore[no-untyped-def]
            made.append({"patient": patient, **kwargs})
            super().__init__((0.0071, 0.0233, -0.0117))

    monkeypatch.setattr(oracle, "CircleEvaluator", Recording)
    emap = effort_map(DEFAULT_PATIENT, grid=(3, 6, 3))
    assert made == [{"patient": DEFAULT_PATIENT, "radius": 0.05, "omega": 10.0, "seed": 0}]
    explicit = effort_map(DEFAULT_PATIENT, grid=(3, 6, 3), refine_levels=2)
    assert emap.circles == explicit.circles  # two levels by default
    effort_map(DEFAULT_PATIENT, radius=0.04, omega=8.0, seed=5, grid=(2, 2, 2), refine_levels=0)
    assert made[-1] == {"patient": DEFAULT_PATIENT, "radius": 0.04, "omega": 8.0, "seed": 5}


def test_the_evaluator_guides_its_circle_from_rest_at_phase_zero(monkeypatch) -> None:
    """The circle of the evaluator's radius and omega about the centre, the session
    starting on it at t = 0 (sin 0, 0, cos 0): straight above the centre in z."""
    made: list[dict[str, object]] = []
    real_circle = oracle.Circle

    def recording_circle(**kwargs):  # type: ignore[no-untyped-def]
        made.append(kwargs)
        return real_circle(**kwargs)

    monkeypatch.setattr(oracle, "Circle", recording_circle)
    ev = CircleEvaluator(DEFAULT_PATIENT, radius=0.04, omega=8.0, warmup_s=0.05, periods=1)
    starts: list[np.ndarray] = []
    real_reset = ev.session.reset

    def recording_reset(start_position, rng):  # type: ignore[no-untyped-def]
        starts.append(np.array(start_position))
        return real_reset(start_position, rng=rng)

    monkeypatch.setattr(ev.session, "reset", recording_reset)
    ev((0.01, -0.02, 0.005))
    assert made == [{"radius": 0.04, "omega": 8.0, "center": (0.01, -0.02, 0.005)}]
    assert len(starts) == 1
    np.testing.assert_allclose(starts[0], (0.01, -0.02, 0.045), atol=1e-15)


def test_the_search_restarts_from_a_grid_neighbour_that_beats_its_finer_minimum(
    session_landscape,
) -> None:
    """Along x (grid step 10 mm): the grid search stays at 0, the half-step search moves
    to +5 mm, where the grid neighbour +15 mm is better still: the search must restart
    from there and end at +15 mm, which no grid neighbour beats (y and z only add cost)."""
    _asked, state = session_landscape
    g = {-20: 2.0, -15: 2.0, -10: 2.0, -5: 2.0, 0: 1.0, 5: 0.5, 10: 2.0, 15: 0.1, 20: 0.3}

    def effort(c: np.ndarray) -> float:
        return g[round(float(c[0]) * 1e3)] + abs(float(c[1])) + abs(float(c[2]))

    state["f"] = effort
    res = session_oracle(DEFAULT_PATIENT, start=(0.0, 0.0, 0.0), levels=2)
    assert res.center == pytest.approx((0.015, 0.0, 0.0), abs=1e-12)
    assert res.effort_truth == pytest.approx(0.1)


def test_without_a_start_the_search_begins_at_the_least_point_of_the_effort_map(
    session_landscape, monkeypatch
) -> None:
    """The start comes from the patient's SESSION_ORACLE_GRID effort map of the env's own
    radius and speed, unrefined, on the search's seed."""
    asked, state = session_landscape
    state["f"] = Bowl((0.01, 0.0325, -0.00875)).effort
    calls = []

    def fake_map(patient, **kwargs):  # type: ignore[no-untyped-def]
        calls.append((patient.patient_id, kwargs))
        return SimpleNamespace(oracle=SimpleNamespace(center=(0.01, 0.0325, -0.00875)))

    monkeypatch.setattr(oracle, "effort_map", fake_map)
    res = session_oracle(DEFAULT_PATIENT, seed=6, levels=1, env_kwargs={"omega": 8.0})
    assert calls == [
        (
            "default",
            {"radius": 0.05, "omega": 8.0, "grid": (5, 9, 5), "refine_levels": 0, "seed": 6},
        )
    ]
    # the map's least point and its six grid neighbours were asked, nothing else
    start = np.array([0.01, 0.0325, -0.00875])
    assert len(asked) == 7
    assert min(np.abs(np.array(asked) - start).sum(axis=1)) < 1e-12
    assert res.center == pytest.approx(tuple(start), abs=1e-12)


def test_a_circle_is_scored_over_its_whole_periods_after_the_warm_up() -> None:
    """The evaluator's three numbers from the session's own log, by their definitions:
    one full period (2 pi / omega) after a 0.4 s warm-up, effort = mean squared activation
    of the armband ticks after it, N_EMG their mean, tracking = RMS of the tip's distance
    from the target at the device steps after it, in mm."""
    from rehab_gym.session import CoupledSession, SessionLog
    from rehab_gym.trajectories import Circle

    center = (0.0, 0.01, -0.005)
    ev = CircleEvaluator(DEFAULT_PATIENT, omega=12.0, periods=1, seed=3)
    got = ev(center)

    s = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(3))
    circle = Circle(radius=0.05, omega=12.0, center=center)
    s.reset(circle(0.0).position, rng=np.random.default_rng(3))
    log = SessionLog()
    s.run(circle, round((0.4 + 2 * np.pi / 12.0) / s.tick), log)
    a = log.arrays()
    ticks, steps = a["tick_time"] > 0.4, a["time"] > 0.4
    dist = np.sqrt(((a["tip"][steps] - a["desired"][steps]) ** 2).sum(axis=1))
    assert a["time"][-1] == pytest.approx(0.4 + 2 * np.pi / 12.0, abs=s.tick)
    assert got.effort_truth == pytest.approx(float((a["activation"][ticks] ** 2).mean()), rel=1e-12)
    assert got.n_emg == pytest.approx(float(a["n_emg"][ticks].mean()), rel=1e-12)
    assert got.rmse_mm == pytest.approx(1e3 * float(np.sqrt((dist**2).mean())), rel=1e-12)
    assert 0.5 < got.rmse_mm < 20.0  # a guided circle: millimetres, not metres


def test_slow_circles_are_valid_and_only_non_positive_speeds_refused() -> None:
    """Any positive speed is a circle (0.5 rad/s: one turn in 12.6 s)."""
    assert CircleEvaluator(DEFAULT_PATIENT, omega=0.5).omega == 0.5
    assert CircleEvaluator(DEFAULT_PATIENT, omega=1.0).omega == 1.0
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="omega must be a positive number"):
            CircleEvaluator(DEFAULT_PATIENT, omega=bad)


# -- the defaults and corners the first mutation runs left open ---------------------------


def test_the_documented_defaults_of_the_evaluator_and_the_session_search(
    session_landscape,
) -> None:
    """Two periods measured and seed 0 for the evaluator; seed 0 and three levels (the
    grid step halved twice) for the session search, each seen in what it returns."""
    ev = CircleEvaluator(DEFAULT_PATIENT)
    assert (ev.periods, ev.seed, ev.warmup_s) == (2, 0, 0.4)
    _asked, state = session_landscape
    minimum = np.array([0.0063, 0.0291, -0.0071])
    state["f"] = Bowl(minimum).effort
    start = (-0.02, -0.06, 0.015)
    default = session_oracle(DEFAULT_PATIENT, start=start)
    assert default.seed == 0
    by_level = {n: session_oracle(DEFAULT_PATIENT, start=start, levels=n).center for n in (2, 3, 4)}
    assert len(set(by_level.values())) == 3  # the levels give three different centres
    assert default.center == by_level[3]


def test_the_sessions_are_of_the_patient_asked_for(monkeypatch) -> None:
    """The search's environment plays the given patient, not one drawn from a set."""
    seen: list[str] = []

    def fake(env, center, seed):  # type: ignore[no-untyped-def]
        env.reset(seed=seed)
        seen.append(env.patient.patient_id)
        return 1.0, 1.0

    monkeypatch.setattr(oracle, "session_effort", fake)
    patient = get_patient("test-003")
    session_oracle(patient, start=(0.0, 0.0, 0.0), levels=1, seed=2)
    assert seen and set(seen) == {"test-003"}


def test_the_search_minimises_the_true_effort_not_the_observed_n_emg(monkeypatch) -> None:
    """Where N_EMG orders the centres the other way round, the oracle still follows the
    ground truth (it is the ground truth of the comparison)."""
    bowl = Bowl((0.01, 0.0325, -0.00875))

    def fake(env, center, seed):  # type: ignore[no-untyped-def]
        e = bowl.effort(center)
        return e, 10.0 - e

    monkeypatch.setattr(oracle, "session_effort", fake)
    res = session_oracle(DEFAULT_PATIENT, start=(0.0, 0.0, 0.0), levels=1)
    assert res.center == pytest.approx((0.01, 0.0325, -0.00875), abs=1e-12)
    assert res.effort_truth == pytest.approx(1.0)
    assert res.n_emg_mvc == pytest.approx(9.0)


def test_the_session_oracle_lies_on_the_nanometre(session_landscape) -> None:
    """A start given finer than a nanometre is searched and reported at its rounding."""
    asked, state = session_landscape
    state["f"] = Bowl((0.0, 0.0, 0.0)).effort
    res = session_oracle(DEFAULT_PATIENT, start=(1.2e-10, -3e-11, 0.0), levels=1)
    assert res.center == (0.0, 0.0, 0.0)
    assert (0.0, 0.0, 0.0) in asked and res.evaluations == 7


def test_a_start_of_exact_numbers_is_searched_as_floats(session_landscape) -> None:
    from fractions import Fraction

    _asked, state = session_landscape
    state["f"] = Bowl((0.01, 0.0, 0.0)).effort
    res = session_oracle(DEFAULT_PATIENT, start=(Fraction(0), Fraction(0), Fraction(0)), levels=1)
    assert res.center == pytest.approx((0.01, 0.0, 0.0), abs=1e-12)


def test_a_flat_session_landscape_ends_the_search_at_its_start(session_landscape) -> None:
    """Only strictly better centres are taken, in the compass and in the restarts: on a
    flat landscape the start and its six grid neighbours are asked, and the start kept."""
    asked, state = session_landscape
    state["f"] = lambda c: 1.0
    res = session_oracle(DEFAULT_PATIENT, start=(0.0, 0.0, 0.0), levels=1)
    assert res.center == (0.0, 0.0, 0.0)
    assert res.evaluations == len(asked) == 7


def test_a_restart_takes_the_best_of_several_better_grid_neighbours(session_landscape) -> None:
    """As the restart test above, with a second grid neighbour of the finer minimum
    (+5, +16.25, 0) mm better than it (0.3 against 0.5) but worse than (+15, 0, 0) mm
    (0.1): the search restarts from the best of the two."""
    _asked, state = session_landscape
    g = {-20: 2.0, -15: 2.0, -10: 2.0, -5: 2.0, 0: 1.0, 5: 0.5, 10: 2.0, 15: 0.1, 20: 0.3}

    def effort(c: np.ndarray) -> float:
        x_mm, y_mm = round(float(c[0]) * 1e3), float(c[1]) * 1e3
        if x_mm == 5 and abs(y_mm - 16.25) < 1e-6:
            return 0.3 + abs(float(c[2]))
        return g[x_mm] + abs(float(c[1])) + abs(float(c[2]))

    state["f"] = effort
    res = session_oracle(DEFAULT_PATIENT, start=(0.0, 0.0, 0.0), levels=2)
    assert res.center == pytest.approx((0.015, 0.0, 0.0), abs=1e-12)
    assert res.effort_truth == pytest.approx(0.1)


def test_the_compass_search_keeps_moving_at_a_level_until_no_neighbour_is_better() -> None:
    """On a coupled bowl (x and y correlated) one pass over the axes is not enough: a
    move in y makes a move in x pay again. The search must go on at each level until no
    neighbour at that level's step is better, so at the end none of the six neighbours
    at the last step beats the oracle."""

    class Valley(Bowl):
        def effort(self, center) -> float:  # type: ignore[no-untyped-def]
            u = (np.asarray(center, dtype=float) - self.minimum) / self.scale
            return 1.0 + u[0] ** 2 + u[1] ** 2 + 1.2 * u[0] * u[1] + u[2] ** 2

    valley = Valley((0.011, 0.024, 0.0))
    grid = (3, 3, 3)
    emap = effort_map(DEFAULT_PATIENT, grid=grid, refine_levels=2, evaluator=valley)
    last = (REGION_HI - REGION_LO) / (np.array(grid) - 1) / 2**2
    best = np.array(emap.oracle.center)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = best.copy()
            n[axis] = np.clip(n[axis] + sign * last[axis], REGION_LO[axis], REGION_HI[axis])
            assert valley.effort(best) <= valley.effort(n), (axis, sign, best)


def test_a_worker_maps_its_own_patient_with_its_own_arguments(monkeypatch) -> None:
    """What each process of :func:`effort_maps` runs: the effort map of the patient and
    keyword arguments it is handed."""
    calls = []
    monkeypatch.setattr(oracle, "effort_map", lambda p, **kw: calls.append((p, kw)) or "map")
    patient = get_patient("validation-001")
    assert oracle._oracle_of((patient, {"grid": (2, 2, 2), "seed": 5})) == "map"
    assert calls == [(patient, {"grid": (2, 2, 2), "seed": 5})]


def test_the_session_search_restarts_at_most_twenty_times(session_landscape) -> None:
    """A landscape built to need 32 restarts. Centres are counted in quarter grid steps
    from the region's lower corner. The path T0, F0, T1, F1, ... costs less at every
    point, and every other centre costs more than any point of it:
    * F_k is T_k one quarter step up in y: only the last level (quarter steps) finds it;
    * T_(k+1) is F_k one grid step along x or z, round a cycle of six (x, z) columns
      (0,0) (4,0) (8,0) (8,4) (4,4) (0,4): only the restart's check of the grid
      neighbours finds it, and no column comes back within four steps of y.
    The search stops after its 20th restart, at T_20, whose finer neighbour F_20 is
    still better: the oracle is only guaranteed against its grid neighbours when it
    needs fewer restarts."""
    _asked, state = session_landscape
    lo = REGION_LO
    quarter = (REGION_HI - REGION_LO) / (np.array(SESSION_ORACLE_GRID) - 1) / 4
    cycle = [(0, 0), (4, 0), (8, 0), (8, 4), (4, 4), (0, 4)]
    path: list[tuple[int, int, int]] = []
    for k in range(32):
        x, z = cycle[k % 6]
        path += [(x, k, z), (x, k + 1, z)]  # T_k, F_k
    x, z = cycle[32 % 6]
    path.append((x, 32, z))  # T_32, the end
    rank = {p: i for i, p in enumerate(path)}

    def effort(c: np.ndarray) -> float:
        idx = (c - lo) / quarter
        key = tuple(int(v) for v in np.round(idx))
        assert np.allclose(idx, key, atol=1e-6), c
        return 1000.0 - rank[key] if key in rank else 1e6  # type: ignore[index]

    state["f"] = effort
    res = session_oracle(DEFAULT_PATIENT, start=tuple(lo), levels=3)
    t20 = np.array(path[2 * 20])
    assert res.center == pytest.approx(tuple(lo + quarter * t20), abs=1e-12)
    assert effort(lo + quarter * np.array(path[2 * 20 + 1])) < res.effort_truth
