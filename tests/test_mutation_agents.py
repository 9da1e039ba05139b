"""The contest's methods, step by step against their documented equations (written
against the mutants mutation testing left alive, see docs/mutation.md).

Each test feeds a policy observations it chooses (N_EMG and time at their documented
places, ``rehab_gym.agents.episodes``) and checks what the policy does against the
equations of its module docstring, worked out here by hand.
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest

from rehab_gym import paper
from rehab_gym.adaptation import adapt_circle
from rehab_gym.agents import baseline as baseline_module
from rehab_gym.agents import dwell
from rehab_gym.agents.baseline import NestedPolynomialBaseline
from rehab_gym.agents.bo import BayesianOptimization
from rehab_gym.agents.dwell import DwellDesignFit, nearest_neighbour_tour
from rehab_gym.agents.dwelling import Dwell, DwellEpisode, DwellingPolicy
from rehab_gym.agents.episodes import EpisodeStates, as_action_map, observed_center
from rehab_gym.agents.esc import ExtremumSeeking
from rehab_gym.agents.policies import (
    ConstantCircle,
    FixedCircle,
    OracleCircle,
    PopulationCircle,
    load_population,
)
from rehab_gym.characterization import CharacterizationError
from rehab_gym.envs.rehab_circle_v0 import OBS_FIELDS as V0_FIELDS
from rehab_gym.envs.rehab_circle_v1 import OBS_FIELDS
from rehab_gym.geometry import Box
from rehab_gym.task.action_map import ActionMap, CenterActionMap

SESSION_S, DT = 60.0, 0.1


class _Map:
    """An env stand-in that only hands out its action map, as the policies take it: v1's
    for a prescription ``radius`` (m) and a centre rate limit ``speed`` (m/s)."""

    def __init__(self, radius: float = 0.05, speed: float = 0.02) -> None:
        self.action_map = CenterActionMap(paper.admissible_box(), radius, SESSION_S, DT, speed)

    @property
    def unwrapped(self):  # type: ignore[no-untyped-def]
        return self


def _obs(am: CenterActionMap, t: float, n_emg: float, center=(0.0, 0.0, 0.0)) -> np.ndarray:  # type: ignore[no-untyped-def]
    obs = np.zeros(len(OBS_FIELDS), np.float32)
    obs[9:12] = am.circle_to_action(np.asarray(center, dtype=float))
    obs[-3] = n_emg
    obs[-1] = t / SESSION_S
    return obs


def test_extremum_seeking_follows_its_equations_decision_by_decision() -> None:
    """Gain 3 (not the default) so that one step moves the estimate visibly; N_EMG 0.2,
    then 0.5, 0.1, 0.7 and 0.3. By the module docstring, with a = amplitude, f = frequencies:
    * t = 0: the estimate starts at the origin; the command is it plus a sin(2 pi f dt);
    * t = dt: the high-pass starts at the first cost (eta = 0.2), so J - eta = 0 and
      nothing moves;
    * t = 2 dt: eta = 0.2 + (0.5 - 0.2) dt / tau_hp; g = (2 / a) (0.5 - eta)
      sin(2 pi f (2 dt - dt / 2 - lag)); grad = g dt / tau_lp; in the unit cube (the
      region's span s per axis) the estimate moves by -gain * (grad * s) dt, so in
      metres by -gain * grad * s^2 * dt;
    * t = 3 dt ... 5 dt: the same with J = 0.1, 0.7, 0.3 and the previous eta and grad
      (at 2 dt the demodulating sine is sin(0): the lag and half a decision are 2 dt)."""
    env = _Map()
    am = env.action_map
    a = np.array([0.006, 0.012, 0.005])
    f = np.array([0.2, 0.15, 0.3])
    gain, tau_hp, tau_lp, lag = 3.0, 2.0, 2.0, 0.15
    span = np.array([0.04, 0.13, 0.035])  # the centre region for r = 0.05 m
    np.testing.assert_allclose(am.region.hi - am.region.lo, span, atol=1e-15)
    esc = ExtremumSeeking(env, amplitude_m=tuple(a), frequencies_hz=tuple(f), gain=gain)
    assert (esc.tau_hp, esc.tau_lp, esc.lag_s) == (tau_hp, tau_lp, lag)  # the defaults

    action, _ = esc.predict(_obs(am, 0.0, 0.0))
    c_hat = np.zeros(3)
    expected = am.circle_to_action(c_hat + a * np.sin(2 * math.pi * f * DT))
    np.testing.assert_allclose(action, expected, atol=1e-6)
    np.testing.assert_allclose(esc.estimate(), c_hat, atol=1e-12)

    action, _ = esc.predict(_obs(am, DT, 0.2))
    eta, grad = float(np.float32(0.2)), np.zeros(3)
    np.testing.assert_allclose(esc.estimate(), c_hat, atol=1e-12)
    np.testing.assert_allclose(
        action, am.circle_to_action(c_hat + a * np.sin(2 * math.pi * f * 2 * DT)), atol=1e-6
    )

    for k, cost in [(2, 0.5), (3, 0.1), (4, 0.7), (5, 0.3)]:
        action, _ = esc.predict(_obs(am, k * DT, cost))
        # the policy reads the cost from the float32 observation; the time, snapped to
        # whole decisions, is k dt
        t, cost = k * DT, float(np.float32(cost))
        eta = eta + (cost - eta) * DT / tau_hp
        g = (2.0 / a) * (cost - eta) * np.sin(2 * math.pi * f * (t - DT / 2 - lag))
        grad = grad + (g - grad) * DT / tau_lp
        c_hat = c_hat - gain * grad * span**2 * DT
        np.testing.assert_allclose(esc.estimate(), c_hat, rtol=0, atol=1e-12)
        expected = am.circle_to_action(c_hat + a * np.sin(2 * math.pi * f * (t + DT)))
        np.testing.assert_allclose(action, expected, atol=1e-6)
    assert np.all(np.abs(c_hat) > 1e-6)  # the estimate did move on every axis
    path = esc.last_episode.path  # type: ignore[union-attr]
    assert [p[0] for p in path] == pytest.approx([k * DT for k in range(6)])


def test_the_estimate_keeps_the_dithered_centre_in_the_region() -> None:
    """A huge cost step drives the estimate against the region's faces: it stops one
    amplitude inside them (per axis), where the dithered centre still fits."""
    env = _Map()
    am = env.action_map
    a = np.array([0.006, 0.012, 0.005])
    esc = ExtremumSeeking(env, gain=1e6)
    esc.predict(_obs(am, 0.0, 0.0))
    esc.predict(_obs(am, DT, 0.0))
    for k in range(2, 40):
        esc.predict(_obs(am, k * DT, 50.0 * (-1) ** k))
    est = esc.estimate()
    lo, hi = am.region.lo, am.region.hi
    assert est is not None
    on_face = np.isclose(est, lo + a, atol=1e-12) | np.isclose(est, hi - a, atol=1e-12)
    assert on_face.all(), (est, lo + a, hi - a)


PER_AXIS = r"^amplitude_m and frequencies_hz need one value per axis \(x, y, z\)$"
POSITIVE = r"^dither amplitudes and frequencies must be positive$"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"amplitude_m": (0.006, 0.012)}, PER_AXIS),
        ({"frequencies_hz": (0.2, 0.15)}, PER_AXIS),
        ({"amplitude_m": (0.006, 0.0, 0.005)}, POSITIVE),
        ({"frequencies_hz": (0.2, -0.15, 0.3)}, POSITIVE),
        ({"frequencies_hz": (0.2, 0.2, 0.3)}, r"^the dither frequencies must be distinct, "
                                              r"got \(0.2, 0.2, 0.3\)$"),
        ({"amplitude_m": (0.02, 0.02, 0.02), "frequencies_hz": (0.1, 0.12, 0.14)},
         r"^the dither's peak speed 26.4 mm/s must stay below the centre's rate limit "
         r"20.0 mm/s$"),
    ],
)  # fmt: skip
def test_extremum_seeking_refuses_bad_dithers_with_messages(kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        ExtremumSeeking(_Map(), **kwargs)


def test_a_dither_just_below_the_rate_limit_is_accepted() -> None:
    """Peak speed |2 pi f a| = 19.99 mm/s (one axis) is allowed; 20 mm/s is not."""
    speed = 0.02
    f = 0.25
    ExtremumSeeking(_Map(), amplitude_m=(0.9995 * speed / (2 * math.pi * f), 1e-9, 1e-9),
                    frequencies_hz=(f, 0.1, 0.2))  # fmt: skip
    with pytest.raises(ValueError, match="rate limit"):
        ExtremumSeeking(_Map(), amplitude_m=(speed / (2 * math.pi * f), 1e-12, 1e-12),
                        frequencies_hz=(f, 0.1, 0.2))  # fmt: skip


# -- the dwell design's fit ----------------------------------------------------------------


def _dwell_episode(policy, cost):  # type: ignore[no-untyped-def]
    """An episode whose dwells measured ``cost`` at the origin and then the design."""

    ep = DwellEpisode()
    centres = [np.zeros(3), *policy.design]
    ep.dwells = [Dwell(tuple(map(float, c)), float(cost(c)), 13, 0.0) for c in centres]
    return ep


def test_the_dwell_design_holds_the_least_corner_of_its_multilinear_fit() -> None:
    """A bowl centred off the origin, measured at the origin and the 8 corners. The
    degree (1, 1, 1) least-squares fit, done here with ``numpy.linalg.lstsq`` on the
    monomials 1, x, z, y, xz, xy, zy, xzy, is multilinear, so its least value on the
    region is at a corner: the policy holds that corner. The best *measured* centre, the
    origin, is not it."""
    env = _Map()
    policy = DwellDesignFit(env)
    minimum = np.array([0.004, -0.01, 0.002])

    def cost(c):  # type: ignore[no-untyped-def]
        d = (np.asarray(c) - minimum) / np.array([0.03, 0.05, 0.02])
        return 0.2 + float(d @ d) + 0.3 * float(c[1])

    ep = _dwell_episode(policy, cost)
    held = policy.final_center(ep)
    pts = np.array([d.center for d in ep.dwells])
    y = np.array([d.n_emg for d in ep.dwells])
    x_, y_, z_ = pts[:, 0], pts[:, 1], pts[:, 2]
    design = np.column_stack([np.ones(len(y)), x_, z_, y_, x_ * z_, x_ * y_, z_ * y_, x_ * z_ * y_])
    coef = np.linalg.lstsq(design, y, rcond=None)[0]
    corners = np.array(policy.design)
    cx, cy, cz = corners[:, 0], corners[:, 1], corners[:, 2]
    fitted = (
        np.column_stack([np.ones(8), cx, cz, cy, cx * cz, cx * cy, cz * cy, cx * cz * cy]) @ coef
    )
    expected = corners[int(np.argmin(fitted))]
    np.testing.assert_allclose(held, expected, atol=1e-9)
    assert np.argmin(y) == 0  # the origin measured least: the fit, not the best dwell
    c = ep.extra["characterization"]
    np.testing.assert_allclose(env.action_map.project(c.minimum_xyz), held, atol=1e-12)
    assert policy.notes == [
        "degree (1, 1, 1): no interior minimum; the box-constrained one is held"
    ]


def test_a_failed_dwell_fit_holds_the_best_measured_centre(monkeypatch) -> None:
    def failing(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise CharacterizationError("too few distinct points")

    monkeypatch.setattr(dwell, "characterize_matrix", failing)
    policy = DwellDesignFit(_Map())
    target = np.array(policy.design[5])
    ep = _dwell_episode(policy, lambda c: 0.1 + float(np.sum(np.abs(np.asarray(c) - target))))
    np.testing.assert_array_equal(policy.final_center(ep), target)
    assert "characterization" not in ep.extra
    assert policy.notes == [
        "fit failed (too few distinct points); holding the best measured centre"
    ]


def test_the_dwell_fit_is_handed_its_rows_degrees_and_dwell_rate(monkeypatch) -> None:
    """The matrix is MC = [x, z, y, N_EMG] (the paper's variable order), one row a dwell,
    at one row per dwell_s."""

    seen = {}

    def recording(mc, degree, dims, *, rate_hz):  # type: ignore[no-untyped-def]
        seen.update(mc=np.array(mc), degree=degree, dims=dims, rate_hz=rate_hz)
        raise CharacterizationError("stop here")

    monkeypatch.setattr(dwell, "characterize_matrix", recording)
    policy = DwellDesignFit(_Map(), levels=(2, 3, 4), dwell_s=0.7)
    ep = _dwell_episode(policy, lambda c: 1.0 + float(c[0]))
    policy.final_center(ep)
    rows = [(d.center[0], d.center[2], d.center[1], d.n_emg) for d in ep.dwells]
    np.testing.assert_array_equal(seen["mc"], np.array(rows))
    assert (seen["degree"], seen["dims"]) == ((1, 2, 2), "xzy")
    assert seen["rate_hz"] == pytest.approx(1 / 0.7)


def test_the_dwell_designs_settings_and_degrees() -> None:
    p = DwellDesignFit(_Map())
    assert (p.settle_s, p.dwell_s, p.levels, p.degrees) == (0.3, 1.3, (2, 2, 2), (1, 1, 1))
    p = DwellDesignFit(_Map(), levels=(2, 3, 4), settle_s=0.5, dwell_s=0.9)
    assert (p.settle_s, p.dwell_s, p.degrees, len(p.design)) == (0.5, 0.9, (1, 2, 2), 24)
    for bad in [(1, 2, 2), (2, 2), (2, 2, 2, 2), (2, 0, 3)]:
        with pytest.raises(
            ValueError,
            match=rf"^levels needs at least 2 points on each of 3 axes, got {re.escape(str(bad))}$",
        ):
            DwellDesignFit(_Map(), levels=bad)


def test_the_design_is_toured_nearest_first_from_the_start() -> None:
    a, b, c, d = (np.array(p, float) for p in ([5, 0, 0], [1, 0, 0], [3, 0, 0], [1, 3, 0]))
    tour = nearest_neighbour_tour(np.array([0.5, 0.0, 0.0]), [a, b, c, d])
    # from 0.5: b (0.5 away); from b: c (2; d is 3); from c: a (2; d is 3.6); then d
    assert [t.tolist() for t in tour] == [b.tolist(), c.tolist(), a.tolist(), d.tolist()]


def test_the_dwell_design_starts_at_the_corner_nearest_the_origin() -> None:
    """The session starts at the origin; of the region's 8 corners the nearest is
    (-20, -60, +15) mm (x ties at +-20 mm, the first listed is kept), not the first of the
    factorial's order (-20, -60, -20) mm."""
    design = DwellDesignFit(_Map()).design
    np.testing.assert_allclose(design[0], [-0.02, -0.06, 0.015], atol=1e-12)
    assert len(design) == 8


def test_an_estimate_before_any_decision_is_none() -> None:
    assert ExtremumSeeking(_Map()).estimate() is None


def test_on_a_region_flat_on_one_axis_the_estimate_keeps_its_one_value() -> None:
    """r = 0.0675 m leaves the centre region one value wide in z (-2.5 mm): the estimate
    stays there, whatever the dither and the cost, and every action is finite."""
    env = _Map(radius=0.0675)
    am = env.action_map
    assert am.region.lo[2] == am.region.hi[2]
    esc = ExtremumSeeking(env, gain=30.0)
    for k in range(30):
        action, _ = esc.predict(_obs(am, k * DT, 0.3 + 0.2 * math.sin(k)))
        assert np.all(np.isfinite(action))
        est = esc.estimate()
        assert est is not None and est[2] == am.region.lo[2]
        assert np.all(est >= am.region.lo - 1e-12) and np.all(est <= am.region.hi + 1e-12)


def test_a_dither_wider_than_half_the_region_holds_the_estimate_at_its_middle() -> None:
    """Amplitudes of 70 mm in y (region 130 mm) and 20 mm in z (35 mm) leave no room on
    those axes: the estimate starts, and stays, at the region's middle there, though the
    session starts at the origin (below the middle in y, above it in z)."""
    env = _Map()
    am = env.action_map
    esc = ExtremumSeeking(env, amplitude_m=(0.006, 0.07, 0.02), frequencies_hz=(0.2, 0.03, 0.05))
    middle = 0.5 * (am.region.lo + am.region.hi)
    for k in range(10):
        esc.predict(_obs(am, k * DT, 0.3 + 0.1 * (-1) ** k))
        est = esc.estimate()
        assert est is not None
        assert est[1:] == pytest.approx(middle[1:], abs=1e-12)


def test_extremum_seeking_takes_exact_numbers_as_its_dither() -> None:
    am = _Map().action_map
    exact = ExtremumSeeking(
        _Map(),
        amplitude_m=(Fraction(3, 500), Fraction(3, 250), Fraction(1, 200)),
        frequencies_hz=(Fraction(1, 5), Fraction(3, 20), Fraction(3, 10)),
    )
    floats = ExtremumSeeking(_Map())
    for k in range(5):
        a, _ = exact.predict(_obs(am, k * DT, 0.1 * k))
        b, _ = floats.predict(_obs(am, k * DT, 0.1 * k))
        np.testing.assert_array_equal(a, b)


def test_the_speed_message_gives_both_speeds_in_millimetres_per_second() -> None:
    with pytest.raises(
        ValueError,
        match=r"peak speed 110\.3 mm/s must stay below the centre's rate limit 90\.0 mm/s$",
    ):
        ExtremumSeeking(
            _Map(speed=0.09), amplitude_m=(0.02, 0.02, 0.02), frequencies_hz=(0.4, 0.5, 0.6)
        )
    with pytest.raises(ValueError, match=r"^dither amplitudes and frequencies must be positive$"):
        ExtremumSeeking(_Map(), frequencies_hz=(0.2, 0.0, 0.3))


def test_the_path_records_the_observed_centre() -> None:
    am = _Map().action_map
    esc = ExtremumSeeking(_Map())
    centre = (0.01, -0.02, 0.005)
    for k in range(3):
        esc.predict(_obs(am, k * DT, 0.2, center=centre))
    for _, seen in esc.last_episode.path:  # type: ignore[union-attr]
        assert seen == pytest.approx(centre, abs=1e-6)


# -- the constant circles and the committed population centre ----------------------------


def _v0_map():  # type: ignore[no-untyped-def]
    return ActionMap(paper.admissible_box(), 0.01, 0.07, 0.05, SESSION_S, DT)


def test_a_constant_circle_asks_for_its_circle_whatever_it_observes() -> None:
    """On v0's map the radius is part of the action: the prescription by default, or the
    one given. A batch gets one row per observation; the single action is a copy."""
    am = _v0_map()
    centre = (0.01, -0.02, 0.005)
    policy = ConstantCircle(am, centre)
    np.testing.assert_array_equal(
        policy.predict(np.zeros(23))[0], am.circle_to_action(centre, 0.05)
    )
    other = ConstantCircle(am, centre, radius=0.03)
    assert other.radius == 0.03
    np.testing.assert_array_equal(other.predict(np.ones(23))[0], am.circle_to_action(centre, 0.03))
    batch, state = other.predict(np.zeros((3, 23)), state="kept")
    assert batch.shape == (3, 4) and state == "kept"
    np.testing.assert_array_equal(batch, np.tile(am.circle_to_action(centre, 0.03), (3, 1)))
    first, _ = policy.predict(np.zeros(23))
    first[:] = 9.0
    np.testing.assert_array_equal(
        policy.predict(np.zeros(23))[0], am.circle_to_action(centre, 0.05)
    )
    with pytest.raises(
        ValueError, match=r"^a centre has three components \(x, y, z\), got \(0\.0, 1\.0\)$"
    ):
        ConstantCircle(am, (0.0, 1.0))


def test_the_fixed_population_and_oracle_circles_hold_their_centres(tmp_path) -> None:
    am = _Map().action_map
    assert FixedCircle(am).center == (0.0, 0.0, 0.0)
    assert OracleCircle(am, (0.01, 0.02, -0.01)).center == (0.01, 0.02, -0.01)
    assert PopulationCircle(am, center=(0.0, 0.03, 0.0)).center == (0.0, 0.03, 0.0)
    f = tmp_path / "population.json"
    f.write_text(json.dumps({"center_m": [-0.01, 0.005, 0.015], "note": "x"}), "utf-8")
    assert PopulationCircle(am, path=f).center == (-0.01, 0.005, 0.015)
    for p in (FixedCircle(am), OracleCircle(am, (0, 0, 0)), PopulationCircle(am, path=f)):
        assert p.radius == 0.05


def test_a_population_file_that_cannot_be_used_is_an_error_naming_it(tmp_path) -> None:
    missing = tmp_path / "none.json"
    with pytest.raises(
        ValueError,
        match=rf"^no population centre at {re.escape(str(missing))}: "
        r"run `rehab-gym population` to compute it$",
    ):
        load_population(missing)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", "utf-8")
    with pytest.raises(
        ValueError, match=rf"^population file {re.escape(str(bad))} is unreadable \(Expecting"
    ):
        load_population(bad)
    for content in ('{"centre": [0, 0, 0]}', '{"center_m": [0, 0]}'):
        bad.write_text(content, "utf-8")
        with pytest.raises(
            ValueError,
            match=rf"^population file {re.escape(str(bad))} has no centre_m of three numbers$",
        ):
            load_population(bad)
    good = tmp_path / "good.json"
    good.write_text('{"center_m": [0.0, 0.01, 0.0], "patients": ["train-000"]}', "utf-8")
    assert load_population(good) == {"center_m": [0.0, 0.01, 0.0], "patients": ["train-000"]}
    assert load_population()["center_m"] == load_population(None)["center_m"]


# -- the dwelling cycle and Bayesian optimisation ---------------------------------------

#: a map whose decision times are exact in the observation's float32 time fraction
#: (k / 128 of a 16 s session), so the cycle's phases can be counted to the decision
EXACT_S, EXACT_DT = 16.0, 0.125


class _ExactMap:
    def __init__(self, radius: float = 0.05) -> None:
        self.action_map = CenterActionMap(paper.admissible_box(), radius, EXACT_S, EXACT_DT, 0.02)

    @property
    def unwrapped(self):  # type: ignore[no-untyped-def]
        return self


def _drive(policy, cost, steps: int, am: CenterActionMap) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """Feed ``policy`` ``steps`` decisions: the commanded centre arrives at once where the
    last action asked, and the N_EMG of the interval ending at decision k is
    ``cost(centre, k)``; the centres observed."""
    centre, seen = np.zeros(3), []
    for k in range(steps):
        obs = np.zeros(len(OBS_FIELDS), np.float32)
        obs[9:12] = am.circle_to_action(centre)
        obs[-3] = cost(centre, k)
        obs[-1] = k * EXACT_DT / EXACT_S
        seen.append(centre)
        action, _ = policy.predict(obs)
        centre = am.to_circle(action)[0]
    return seen


class _Scripted(DwellingPolicy):
    """Dwells at the origin, then at the centres given, then holds ``final``; records what
    the cycle hands it."""

    def __init__(self, env, centres, final, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(env, **kwargs)
        self.centres, self.final, self.calls = list(centres), np.asarray(final), []

    def first_center(self, ep):  # type: ignore[no-untyped-def]
        self.calls.append(("first", ep))
        return super().first_center(ep)

    def next_center(self, ep, t):  # type: ignore[no-untyped-def]
        self.calls.append(("next", t, len(ep.dwells)))
        return np.asarray(self.centres.pop(0)) if self.centres else None

    def final_center(self, ep):  # type: ignore[no-untyped-def]
        return self.final


def _f32(x: float) -> float:
    return float(np.float32(x))


def test_the_dwelling_cycle_decision_by_decision() -> None:
    """settle 0.25 s = 2 decisions, dwell 1.25 s = 10. At the origin (already there):
    settle from t = 0, dwell from 0.25 s, the intervals ending at decisions 3..12
    measured, the dwell over at 1.5 s; then travel to A (there at 1.625 s), settle,
    dwell from 1.875 s over decisions 16..25; at 3.125 s A again: already there, so it
    settles at once and dwells from 3.375 s over decisions 28..37; then the final centre
    is held from 4.625 s on."""
    env = _ExactMap()
    am = env.action_map
    a = am.region.center + np.array([0.01, -0.02, 0.005])
    final = am.region.center + np.array([-0.01, 0.03, 0.0])
    policy = _Scripted(env, [a, a], final, settle_s=0.25, dwell_s=1.25)

    def cost(centre, k):  # type: ignore[no-untyped-def]
        return 0.1 + 0.01 * k

    seen = _drive(policy, cost, 45, am)
    ep = policy.last_episode

    def mean(ks):  # type: ignore[no-untyped-def]
        return float(np.mean([_f32(cost(None, k)) for k in ks]))

    origin = am.project(np.zeros(3))
    expected = [
        (origin, mean(range(3, 13)), 0.25),
        (a, mean(range(16, 26)), 1.875),
        (a, mean(range(28, 38)), 3.375),
    ]
    assert len(ep.dwells) == 3
    for d, (centre, n_emg, start) in zip(ep.dwells, expected, strict=True):
        np.testing.assert_allclose(d.center, centre, atol=1e-12)
        assert d.n_emg == pytest.approx(n_emg, rel=1e-12)
        assert d.samples == 10 and d.started_s == start
    assert policy.calls[0] == ("first", ep)
    assert [c[1:] for c in policy.calls[1:]] == [(1.5, 1), (3.125, 2), (4.625, 3)]
    assert ep.phase == "hold" and ep.extra["held_from_s"] == 4.625
    assert policy.exploration_s == 4.625
    np.testing.assert_allclose(ep.held, final, atol=0)
    np.testing.assert_allclose(seen[-1], final, atol=1e-9)
    # the path: every decision's time and the centre it observed
    assert [t for t, _ in ep.path] == [k * EXACT_DT for k in range(45)]
    np.testing.assert_allclose([c for _, c in ep.path], seen, atol=1e-8)


def test_travel_takes_the_distance_at_the_rate_limit() -> None:
    policy = _Scripted(_ExactMap(), [], np.zeros(3))
    assert policy.travel_s((0.01, 0.0, 0.0), (0.01, 0.03, 0.04)) == pytest.approx(0.05 / 0.02)


def test_a_dwelling_policy_on_v0_asks_for_the_prescribed_radius() -> None:
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    env = RehabCircleEnv(patients="default")
    am = env.action_map
    policy = _Scripted(env, [], np.zeros(3))
    obs = np.zeros(env.observation_space.shape, np.float32)
    action, _ = policy.predict(obs)
    assert action.shape == (4,)
    np.testing.assert_array_equal(
        action, am.circle_to_action(am.project(np.zeros(3)), am.prescribed_radius)
    )


def test_bayesian_optimizations_settings() -> None:
    default = BayesianOptimization(_ExactMap())
    assert (default.budget, default.initial, default.seed) == (8, 2, 0)
    assert (default.settle_s, default.dwell_s) == (0.3, 1.3)
    chosen = BayesianOptimization(_ExactMap(), settle_s=0.2, dwell_s=0.9)
    assert (chosen.settle_s, chosen.dwell_s) == (0.2, 0.9)
    assert BayesianOptimization(_ExactMap(), budget=2, initial=0).initial == 0
    assert BayesianOptimization(_ExactMap(), budget=4, initial=2).budget == 4
    for kwargs, message in [
        ({"initial": 3}, "initial must be 0..2, got 3"),
        ({"initial": -1}, "initial must be 0..2, got -1"),
        ({"budget": 3}, "budget must be at least initial + 2 = 4, got 3"),
        ({"budget": 2, "initial": 1}, "budget must be at least initial + 2 = 3, got 2"),
    ]:
        with pytest.raises(ValueError) as err:
            BayesianOptimization(_ExactMap(), **kwargs)
        assert str(err.value) == message


def _bowl(centre, k):  # type: ignore[no-untyped-def]
    return 0.2 + 40.0 * float(np.sum((np.asarray(centre) - [-0.01, 0.03, 0.005]) ** 2))


@pytest.mark.parametrize("initial", [0, 2])
def test_each_bo_choice_maximises_expected_improvement_per_second(initial) -> None:  # type: ignore[no-untyped-def]
    """A second computation of the acquisition: the GP refitted to the dwells known at
    each choice gives the posterior mean and sd of -N_EMG at the candidates; EI over the
    best measured -N_EMG by the closed form (mu - best) Phi(z) + sd phi(z), per second of
    travel (distance / rate limit) + settle + dwell. The centre BO visits next is the
    argmax, and the score it recorded is the maximum."""
    import torch
    from botorch.models.transforms.outcome import Standardize
    from scipy.stats import norm

    env = _ExactMap()
    am = env.action_map
    policy = BayesianOptimization(env, budget=5, initial=initial)
    _drive(policy, _bowl, 100, am)
    ep = policy.last_episode
    assert len(ep.dwells) == 5 and "notes" not in ep.extra  # every fit converged
    scores = ep.extra["log_ei_per_s"]
    assert len(scores) == 5 - 1 - initial
    cand = policy._from_unit(policy._candidates)
    for j, score in enumerate(scores):
        n = 1 + initial + j  # dwells known at this choice
        model = policy._model(DwellEpisode(dwells=ep.dwells[:n]))
        assert isinstance(model.outcome_transform, Standardize)
        with torch.no_grad():
            post = model.posterior(torch.tensor(policy._candidates, dtype=torch.float64))
            mu = post.mean.numpy().ravel()
            sd = post.variance.clamp_min(1e-30).sqrt().numpy().ravel()
        best = max(-d.n_emg for d in ep.dwells[:n])
        z = (mu - best) / sd
        with np.errstate(divide="ignore"):
            log_ei = np.log(sd * (z * norm.cdf(z) + norm.pdf(z)))
        here = np.asarray(ep.dwells[n - 1].center)
        seconds = np.linalg.norm(cand - here, axis=1) / 0.02 + 0.3 + 1.3
        expected = log_ei - np.log(seconds)
        k = int(np.argmax(expected))
        assert score == pytest.approx(expected[k], abs=1e-3)
        np.testing.assert_allclose(ep.dwells[n].center, cand[k], atol=1e-12)


def test_the_gp_is_fitted_and_a_failed_fit_is_noted(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import botorch.fit

    env = _ExactMap()
    policy = BayesianOptimization(env, budget=4)
    _drive(policy, _bowl, 80, env.action_map)
    ep = policy.last_episode
    fitted = policy._model(ep).covar_module.lengthscale.detach().numpy()

    def boom(mll):  # type: ignore[no-untyped-def]
        raise RuntimeError("boom")

    monkeypatch.setattr(botorch.fit, "fit_gpytorch_mll", boom)
    prior = policy._model(ep).covar_module.lengthscale.detach().numpy()
    assert ep.extra["notes"] == ["GP fit failed (boom)"]
    policy._model(ep)
    assert ep.extra["notes"] == ["GP fit failed (boom)"] * 2
    assert not np.allclose(fitted, prior, rtol=1e-3)  # the fit moved the length scales


def test_bo_on_a_region_flat_on_one_axis_visits_only_its_one_value() -> None:
    env = _ExactMap(radius=0.0675)
    am = env.action_map
    assert am.region.lo[2] == am.region.hi[2]
    policy = BayesianOptimization(env, budget=4)
    _drive(policy, _bowl, 80, am)
    ep = policy.last_episode
    assert len(ep.dwells) == 4 and "notes" not in ep.extra
    assert all(d.center[2] == am.region.lo[2] for d in ep.dwells)
    assert ep.held[2] == am.region.lo[2]


# -- the paper's method as a policy ------------------------------------------------------


def _baseline_obs(n_fields: int, k: int, tip, n_emg: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    obs = np.zeros(n_fields, np.float32)
    obs[0:3] = np.asarray(tip) / 0.1
    obs[-3] = n_emg
    obs[-1] = k * EXACT_DT / EXACT_S
    return obs


def _spy_on_the_fit(monkeypatch, minimum) -> dict:  # type: ignore[no-untyped-def]
    """Replace the baseline's fit by one that records what it is handed and returns a
    characterisation whose minimum is ``minimum``; the record."""
    seen: dict = {}

    def spy(mc, degree, dims="xzy", *, rate_hz):  # type: ignore[no-untyped-def]
        seen.update(mc=np.array(mc), degree=degree, dims=dims, rate_hz=rate_hz)
        return SimpleNamespace(minimum_xyz=np.asarray(minimum, dtype=float))

    monkeypatch.setattr(baseline_module, "characterize_matrix", spy)
    return seen


def test_the_baselines_arguments_are_checked_with_messages() -> None:
    env = _ExactMap()  # a 16 s session
    assert NestedPolynomialBaseline(env, levels=2, level_s=7.9).levels == 2
    short = "the assessment needs at least 2 levels of positive length"
    long = "the assessment (16.0 s) must be shorter than the session (16.0 s)"
    for kwargs, message in [
        ({"levels": 1}, short),
        ({"levels": 1, "level_s": 1.0}, short),
        ({"levels": 3, "level_s": 0.0}, short),
        ({"levels": 3, "level_s": -1.0}, short),
        ({"levels": 2, "level_s": 8.0}, long),
    ]:  # fmt: skip
        with pytest.raises(ValueError) as err:
            NestedPolynomialBaseline(env, **kwargs)
        assert str(err.value) == message


def test_the_spiral_on_v1_alternates_half_way_offsets_through_the_regions_heights() -> None:
    """The prescribed radius at every level; heights evenly from the region's lowest y
    to its highest; x and z half-way from the region's middle to its corners (default
    offset fraction 0.5: a quarter of the span), on alternate sides."""
    env = _ExactMap()
    region = env.action_map.region
    policy = NestedPolynomialBaseline(env, levels=5, level_s=2.0)
    mid, span = region.center, region.hi - region.lo
    for a in range(5):
        centre, radius = policy.spiral_circle(a * 2.0 + 0.5)
        assert radius == 0.05
        side = -1 if a % 2 == 0 else 1
        assert centre[0] == pytest.approx(mid[0] + side * 0.25 * span[0], abs=1e-15)
        assert centre[2] == pytest.approx(mid[2] + side * 0.25 * span[2], abs=1e-15)
        assert centre[1] == pytest.approx(region.lo[1] + a * span[1] / 4, abs=1e-15)
    wide = NestedPolynomialBaseline(env, levels=5, level_s=2.0, offset_fraction=1.0)
    assert wide.spiral_circle(0.0)[0][0] == pytest.approx(region.lo[0], abs=1e-15)


def test_the_spiral_on_v0_grows_its_radius_through_the_boxs_heights() -> None:
    """The paper's spiral: radius 0.02 + 0.01 a capped at the largest radius, centred in x
    and z, at heights evenly through the box's y range."""
    box = paper.admissible_box()
    am = ActionMap(box, 0.01, 0.045, 0.03, EXACT_S, EXACT_DT)
    policy = NestedPolynomialBaseline(am, levels=4, level_s=1.0)
    for a, radius in enumerate([0.02, 0.03, 0.04, 0.045]):
        centre, r = policy.spiral_circle(a + 0.25)
        assert r == pytest.approx(radius, abs=1e-15)
        assert centre == pytest.approx(
            (0.0, box.lower[1] + a * (box.upper[1] - box.lower[1]) / 3, 0.0)
        )


def test_the_baseline_fits_the_arcs_it_measured_at_the_decision_rate(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """What the fit is handed: one row (x, z, y, N_EMG) per interval of the assessment,
    at the midpoint of the interval's two observed tips, without the first two (the move
    onto the spiral), degree 2, at the decision rate (8 Hz here); the held circle is the
    minimum projected onto the region."""
    seen = _spy_on_the_fit(monkeypatch, [0.5, 0.01, -0.01])
    env = _ExactMap()
    am = env.action_map
    policy = baseline_module.NestedPolynomialBaseline(env, levels=2, level_s=1.0)  # 16 decisions
    obs = [
        _baseline_obs(len(OBS_FIELDS), k, (0.001 * k, 0.002 * k, -0.003 * k), 0.1 + 0.01 * k)
        for k in range(20)
    ]
    actions = [policy.predict(o)[0] for o in obs]
    tips = [o[0:3].astype(float) * 0.1 for o in obs]
    rows = [(*(0.5 * (tips[k] + tips[k - 1]))[[0, 2, 1]], float(obs[k][-3])) for k in range(3, 17)]
    np.testing.assert_allclose(seen["mc"], rows, rtol=1e-12)
    assert (seen["degree"], seen["dims"], seen["rate_hz"]) == (2, "xzy", 8.0)
    held = am.circle_to_action(am.project(np.array([0.5, 0.01, -0.01])))
    for a in actions[16:]:
        np.testing.assert_array_equal(a, held)
    np.testing.assert_allclose(policy.last_episode.center, am.project([0.5, 0.01, -0.01]))


def test_a_failed_characterisation_holds_the_prescription_at_the_origin(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def fail(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise CharacterizationError("too few rows")

    monkeypatch.setattr(baseline_module, "characterize_matrix", fail)
    am = ActionMap(paper.admissible_box(), 0.01, 0.07, 0.04, EXACT_S, EXACT_DT)
    policy = baseline_module.NestedPolynomialBaseline(am, levels=2, level_s=1.0)
    for k in range(18):
        action, _ = policy.predict(_baseline_obs(len(V0_FIELDS), k, (0.0, 0.0, 0.04), 0.2))
    assert policy.notes == ["characterisation failed (too few rows); holding the prescription"]
    np.testing.assert_array_equal(action, am.circle_to_action((0.0, 0.0, 0.0), 0.04))


def test_on_v0_the_adapted_circle_fits_the_maps_own_box(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Section 6's rules against the map's box (here smaller than the paper's): the held
    circle is the one `adapt_circle` gives for that box, it lies in the box, and the
    episode records its centre."""
    minimum = np.array([0.03, 0.0, 0.0])
    monkeypatch.setattr(
        baseline_module, "characterize_matrix", lambda *a, **k: SimpleNamespace(minimum_xyz=minimum)
    )
    box = Box((-0.04, -0.05, -0.04), (0.04, 0.05, 0.04))
    am = ActionMap(box, 0.01, 0.03, 0.02, EXACT_S, EXACT_DT)
    policy = baseline_module.NestedPolynomialBaseline(am, levels=2, level_s=1.0)
    for k in range(18):
        action, _ = policy.predict(_baseline_obs(len(V0_FIELDS), k, (0.0, 0.0, 0.02), 0.2))
    circle = adapt_circle(minimum, box)
    assert circle.center[0] + circle.radius <= box.upper[0] + 1e-12
    assert adapt_circle(minimum).center[0] + adapt_circle(minimum).radius > box.upper[0]
    np.testing.assert_array_equal(action, am.circle_to_action(circle.center, circle.radius))
    np.testing.assert_allclose(policy.last_episode.center, circle.center, atol=0)


def test_the_centre_a_v0_observation_shows() -> None:
    """v0's observed centre is box-normalised: -1 the box's lower corner, 1 its upper, 0
    its middle; beyond +-1 it is clipped to the box."""
    box = Box((-0.04, -0.06, -0.02), (0.02, 0.08, 0.06))
    am = ActionMap(box, 0.01, 0.03, 0.02, EXACT_S, EXACT_DT)
    row = np.zeros(len(V0_FIELDS))
    for shown, expected in [
        ((-1.0, -1.0, -1.0), box.lo), ((1.0, 1.0, 1.0), box.hi),
        ((0.0, 0.0, 0.0), (-0.01, 0.01, 0.02)), ((0.5, -0.5, 1.0), (0.005, -0.025, 0.06)),
        ((-1.5, 2.0, -3.0), (-0.04, 0.08, -0.02)),
    ]:  # fmt: skip
        row[9:12] = shown
        np.testing.assert_allclose(observed_center(am, row), expected, atol=1e-15)


def test_the_dwelling_settings_and_their_messages() -> None:
    default = _Scripted(_ExactMap(), [], np.zeros(3))
    assert (default.settle_s, default.dwell_s) == (0.3, 1.3)
    assert _Scripted(_ExactMap(), [], np.zeros(3), settle_s=0.0).settle_s == 0.0
    for settle, dwell_s in [(-0.1, 1.0), (0.3, 0.0), (0.3, -1.0)]:
        with pytest.raises(ValueError) as err:
            _Scripted(_ExactMap(), [], np.zeros(3), settle_s=settle, dwell_s=dwell_s)
        assert str(err.value) == f"need settle_s >= 0 and dwell_s > 0, got {settle}, {dwell_s}"


def test_a_policy_refuses_what_is_not_an_env_naming_its_type() -> None:
    with pytest.raises(TypeError) as err:
        as_action_map(["RehabCircle-v1"])
    assert str(err.value).endswith(" or its action_map, got list")


def test_episodes_begin_at_time_zero_when_time_goes_back_or_when_told() -> None:
    """The documented rule: a new episode when the observation's time is 0, or earlier
    than the last one seen, or when ``episode_start`` says so; the same time again (a
    second ``predict`` on one observation) continues the episode."""
    states = EpisodeStates(dict, EXACT_S)

    def at(t, start=None):  # type: ignore[no-untyped-def]
        row = np.zeros(len(OBS_FIELDS))
        row[-1] = t / EXACT_S
        _, [(state, seen)], single = states.step(row, start)
        assert single and seen == pytest.approx(t)
        return state

    first = at(0.0)
    assert at(0.0) is not first  # a reset again: a new episode
    again = at(0.0)
    assert at(5.0) is again and at(5.0) is again  # the same time: the same episode
    assert at(4.5) is not again  # back in time, not to 0: a new episode
    later = at(4.75)
    assert at(5.0, start=[True]) is not later  # told: a new one, though time grew
    told = at(5.25, start=[False])
    with pytest.raises(ValueError) as err:
        states.step(np.zeros((1, len(OBS_FIELDS))), [True, False])
    assert str(err.value) == "episode_start has 2 entries for 1 observations"
    assert at(5.5) is told


def test_predict_hands_episode_start_on() -> None:
    policy = _Scripted(_ExactMap(), [], np.zeros(3))
    row = np.zeros(len(OBS_FIELDS), np.float32)
    row[-1] = 1.0 / EXACT_S
    policy.predict(row)
    first = policy.last_episode
    policy.predict(row, episode_start=np.array([True]))
    assert policy.last_episode is not first


def test_the_spiral_holds_its_last_level_after_the_assessment() -> None:
    policy = NestedPolynomialBaseline(_ExactMap(), levels=3, level_s=2.0)
    assert policy.spiral_circle(5.5) == policy.spiral_circle(7.0) == policy.spiral_circle(15.0)


def test_a_baseline_started_mid_session_records_from_its_first_observation(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Handed a session already under way, the first row is the tip it first sees (there
    is no earlier tip to average with)."""
    seen = _spy_on_the_fit(monkeypatch, [0.0, 0.0, 0.0])
    policy = baseline_module.NestedPolynomialBaseline(_ExactMap(), levels=2, level_s=1.0)
    obs = [
        _baseline_obs(len(OBS_FIELDS), k, (0.001 * k, 0.002, 0.0), 0.1 * k) for k in range(5, 18)
    ]
    for o in obs:
        policy.predict(o)
    tips = [o[0:3].astype(float) * 0.1 for o in obs]
    # rows from k = 5 (its own tip) on; the first two dropped: the fit starts at k = 7
    expected = [
        (*(0.5 * (tips[i] + tips[i - 1]))[[0, 2, 1]], float(obs[i][-3])) for i in range(2, 12)
    ]
    np.testing.assert_allclose(seen["mc"], expected, rtol=1e-12)
    assert len(policy.last_episode.rows) == 12  # k = 5 .. 16; none once held


# -- the session time a policy reads: float32 in the observation, snapped to the grid --
# (SESSION_S and DT are RehabCircle-v1's 60 s session and 0.1 s decisions)


def _float32_time(k: int) -> float:
    """The observation's time entry at decision ``k``, as the env writes it (float32)."""
    return float(np.float32(k * DT / SESSION_S))


def test_episode_times_are_whole_decisions_though_the_observation_is_float32() -> None:
    """Read back from float32, about half of a 60 s session's 601 decision times fall
    microseconds below k * 0.1 s; with the decision length, every one is k decisions."""
    ks = range(601)
    below = [k for k in ks if _float32_time(k) * SESSION_S < k * DT - 1e-9]
    assert len(below) > 200  # the input really is off the grid
    states = EpisodeStates(dict, SESSION_S, DT)
    for k in ks:
        row = np.zeros(len(OBS_FIELDS), np.float32)
        row[-1] = _float32_time(k)
        _, [(_, t)], _ = states.step(row)
        assert abs(t - k * DT) < 1e-12, k
    with pytest.raises(ValueError) as err:
        EpisodeStates(dict, SESSION_S, 0.0)
    assert str(err.value) == "decision_s must be > 0, got 0.0"


def test_the_default_settle_and_dwell_are_3_and_13_decisions_at_the_contest_rate() -> None:
    """settle 0.3 s and dwell 1.3 s at 0.1 s decisions, read from float32 times: every
    dwell measures 13 intervals and starts 3 decisions after its centre arrived."""
    env = _Map()
    am = env.action_map
    origin = am.project(np.zeros(3))  # where the session starts, inside the region
    a = origin + np.array([0.0, 0.0, 0.004])  # 4 mm away: arrives in 2 decisions
    centres = [a, origin] * 10
    policy = _Scripted(env, centres, origin)
    centre = np.zeros(3)
    for k in range(400):
        action, _ = policy.predict(_obs(am, k * DT, 0.1, centre))
        target = am.to_circle(action)[0]
        step = target - centre  # the centre moves at most 2 mm per decision
        centre = centre + step * min(1.0, 0.002 / max(np.linalg.norm(step), 1e-300))
    dwells = policy.last_episode.dwells
    assert len(dwells) >= 15
    assert all(d.samples == 13 for d in dwells)
    starts = [round(d.started_s / DT) for d in dwells]
    # origin (already there): settles 0..3, dwells from decision 3 to 16; then 2
    # decisions of travel (4 mm) + 3 of settle + 13 of dwell = 18 decisions per centre
    assert starts[:4] == [3, 3 + 18, 3 + 36, 3 + 54]


def test_the_baselines_assessment_is_its_21_s_at_the_contest_rate(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """7 levels of 3 s at 0.1 s decisions, read from float32 times: each level's circle
    is commanded for 30 decisions, the circle is adapted at decision 210 (21 s), and the
    fit gets the 210 intervals' rows less the first two."""
    seen = _spy_on_the_fit(monkeypatch, [0.0, 0.01, 0.0])
    am = _Map().action_map
    policy = baseline_module.NestedPolynomialBaseline(am)
    levels, held_at = [], None
    for k in range(230):
        obs = _obs(am, k * DT, 0.2)
        obs[0:3] = 0.01 * k  # the tip
        action, _ = policy.predict(obs)
        if policy.last_episode.held is None:
            levels.append(float(am.to_circle(action)[0][1]))  # the level's height
        elif held_at is None:
            held_at = k
    assert held_at == 210 and len(levels) == 210
    heights = np.linspace(am.region.lo[1], am.region.hi[1], 7)
    np.testing.assert_allclose(levels, np.repeat(heights, 30), atol=1e-9)
    assert len(seen["mc"]) == 208
