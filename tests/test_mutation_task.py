"""The task's maps, command and reward against known answers (written against the mutants
mutation testing left alive, see docs/mutation.md). No simulation: each test is
milliseconds."""

from __future__ import annotations

from decimal import Decimal
from fractions import Fraction
from types import SimpleNamespace

import numpy as np
import pytest

from rehab_gym import paper
from rehab_gym.geometry import Box
from rehab_gym.task.action_map import ActionMap, CenterActionMap, action_map_of
from rehab_gym.task.circle_command import CircleCommand, MovingCircle
from rehab_gym.task.reward import V0_TERMS, V1_TERMS, RewardWeights

BOX = paper.admissible_box()  # x [-0.07, 0.07], y [-0.06, 0.07], z [-0.07, 0.065]
V0 = ActionMap(BOX, 0.01, 0.07, 0.05, 60.0, 0.1)
V1 = CenterActionMap(BOX, 0.05, 60.0, 0.1)
#: the region of centres for r = 0.05 m
REGION_LO, REGION_HI = (-0.02, -0.06, -0.02), (0.02, 0.07, 0.015)


# -- project -------------------------------------------------------------------------------


@pytest.mark.parametrize("amap", [V0, V1], ids=["v0", "v1"])
def test_project_is_the_nearest_point_of_the_region(amap) -> None:
    np.testing.assert_allclose(amap.project((1.0, 1.0, 1.0)), REGION_HI, atol=1e-15)
    np.testing.assert_allclose(amap.project((-1.0, -1.0, -1.0)), REGION_LO, atol=1e-15)
    np.testing.assert_allclose(amap.project((0.5, -0.01, -0.5)), (0.02, -0.01, -0.02), atol=1e-15)
    inside = np.array([0.011, 0.033, -0.007])
    np.testing.assert_array_equal(amap.project(inside), inside)


@pytest.mark.parametrize("amap", [V0, V1], ids=["v0", "v1"])
def test_exact_numbers_are_accepted_as_centres(amap) -> None:
    """Fractions and Decimals become floats, as NumPy's ``float`` conversion gives them."""
    exact = [Fraction(1, 100), Decimal("0.03"), Fraction(-1, 40)]
    p = amap.project(exact)
    assert p.dtype == np.float64
    np.testing.assert_allclose(p, (0.01, 0.03, -0.02), atol=1e-15)
    a = amap.circle_to_action([Decimal("0.01"), Decimal("0.005"), Decimal("-0.0025")], 0.05)
    assert a.dtype == np.float32
    np.testing.assert_allclose(amap.to_circle(a)[0], (0.01, 0.005, -0.0025), atol=1e-7)


def test_a_region_of_zero_width_maps_to_its_middle_action() -> None:
    """A box exactly as wide as the circle in x and z: one centre in x and z, action 0."""
    box = Box((-0.05, -0.06, -0.05), (0.05, 0.07, 0.05))
    amap = CenterActionMap(box, 0.05, 60.0, 0.1)
    a = amap.circle_to_action((0.01, 0.07, -0.02))
    np.testing.assert_array_equal(a, np.array([0.0, 1.0, 0.0], dtype=np.float32))
    center, radius = amap.to_circle(np.array([0.7, -1.0, -0.3]))
    np.testing.assert_allclose(center, (0.0, -0.06, 0.0), atol=1e-15)
    assert radius == 0.05


# -- action_map_of / .of ---------------------------------------------------------------------


def test_any_object_with_an_action_map_is_accepted() -> None:
    """No ``unwrapped`` needed: the attribute is looked up on the object itself."""
    assert action_map_of(SimpleNamespace(action_map=V1)) is V1
    # a wrapper's unwrapped env is searched when the wrapper has no map itself
    wrapper = SimpleNamespace(unwrapped=SimpleNamespace(action_map=V0))
    assert action_map_of(wrapper) is V0
    assert ActionMap.of(wrapper) is V0 and CenterActionMap.of(wrapper) is V0
    assert ActionMap.of(V1) is V1 and CenterActionMap.of(V0) is V0


class _Vector:
    def __init__(self, maps) -> None:  # type: ignore[no-untyped-def]
        self.maps = maps

    def get_attr(self, name: str):  # type: ignore[no-untyped-def]
        """As gymnasium's and SB3's vector envs: the named attribute of every env."""
        if isinstance(self.maps, Exception):
            raise self.maps
        if name != "action_map":
            raise AttributeError(name)
        return self.maps


def test_a_vector_env_gives_its_first_environments_map() -> None:
    other = CenterActionMap(BOX, 0.04, 60.0, 0.1)
    assert action_map_of(_Vector([V1, other])) is V1
    assert action_map_of(_Vector((other, V1))) is other
    assert action_map_of(_Vector([V0])) is V0
    # a get_attr giving the map itself, not a list of them
    assert action_map_of(_Vector(V1)) is V1


@pytest.mark.parametrize(
    "env",
    [3, SimpleNamespace(action_map="x"), _Vector(AttributeError("no")), _Vector(["x"])],
    ids=["int", "not-a-map", "other-vector", "vector-of-others"],
)
def test_anything_else_is_refused_naming_its_type(env) -> None:
    with pytest.raises(TypeError, match=r"expected a RehabCircle environment .* got ") as e:
        action_map_of(env)
    assert str(e.value).endswith(f"got {type(env).__name__}")


# -- RewardWeights.as_dict ------------------------------------------------------------------


def test_weights_as_a_plain_dict_of_the_versions_terms() -> None:
    assert RewardWeights().as_dict() == {
        "n_emg_mvc": 10.0, "tracking": 0.05, "range_shortfall": 2.0, "outside_box": 5.0,
    }  # fmt: skip
    assert RewardWeights().as_dict(V0_TERMS) == RewardWeights().as_dict()
    w = RewardWeights(n_emg_mvc=3, tracking=1, range_shortfall=0, outside_box=7)
    d = w.as_dict(V1_TERMS)
    assert d == {"n_emg_mvc": 3.0, "tracking": 1.0}
    assert all(type(v) is float for v in d.values())


# -- CenterActionMap: the single action's branch --------------------------------------------


def test_v1_actions_are_clipped_to_the_region_both_ways() -> None:
    np.testing.assert_array_equal(V1.circle_to_action((1.0, 1.0, 1.0)), np.ones(3, np.float32))
    np.testing.assert_array_equal(V1.circle_to_action((-1.0, -1.0, -1.0)), -np.ones(3, np.float32))
    np.testing.assert_allclose(
        V1.circle_to_action((0.0, 0.005, -0.0025)), (0.0, 0.0, 0.0), atol=1e-7
    )


def test_v1_takes_exact_numbers_as_actions_and_refuses_a_v0_action() -> None:
    center, radius = V1.to_circle([Decimal("1"), Fraction(-1, 1), Decimal("0")])
    np.testing.assert_allclose(center, (0.02, -0.06, -0.0025), atol=1e-15)
    assert radius == 0.05
    with pytest.raises(ValueError):  # four numbers are not a centre action
        V1.to_circle(np.zeros(4))


# -- failure_cost ---------------------------------------------------------------------------


def test_a_failure_costs_the_floor_or_the_worst_step_for_each_step_left() -> None:
    from rehab_gym.task.reward import failure_cost

    w = RewardWeights()
    # V1's floor: 10 x 1 (full MVC) + 0.05 x 10 (10 mm); V0's adds 2 x 1 and 5 x 1
    assert failure_cost(w, 0.0, 1, V1_TERMS) == pytest.approx(10.5)
    assert failure_cost(w, 0.0, 1, V0_TERMS) == pytest.approx(17.5)
    assert failure_cost(w, 3.0, 4, V1_TERMS) == pytest.approx(42.0)
    assert failure_cost(w, 50.0, 2, V1_TERMS) == pytest.approx(100.0)
    # at least one step is charged, even when none is said to be left
    assert failure_cost(w, 0.0, 0, V1_TERMS) == pytest.approx(10.5)
    assert failure_cost(w, 0.0, -3, V1_TERMS) == pytest.approx(10.5)


# -- ActionMap (v0): known answers ----------------------------------------------------------


def test_v0_middle_and_corner_actions() -> None:
    """The middle action is the box's centre and the middle radius; the upper corner is
    pulled in so that the smallest circle fits the reach (box + 4 mm), capped to it."""
    center, radius = V0.to_circle(np.zeros(4))
    np.testing.assert_allclose(center, (0.0, 0.005, -0.0025), atol=1e-15)
    assert radius == pytest.approx(0.04, abs=1e-15)
    center, radius = V0.to_circle(np.ones(4))
    np.testing.assert_allclose(center, (0.064, 0.07, 0.059), atol=1e-15)
    assert radius == pytest.approx(0.01, abs=1e-15)
    center, radius = V0.to_circle(-np.ones(4))
    np.testing.assert_allclose(center, (-0.064, -0.06, -0.064), atol=1e-15)
    assert radius == pytest.approx(0.01, abs=1e-15)
    # a quarter of the way: x = -0.035, y = -0.0275, z = -0.03625, r = 0.025
    center, radius = V0.to_circle(np.array([-0.5, -0.5, -0.5, -0.5]))
    np.testing.assert_allclose(center, (-0.035, -0.0275, -0.03625), atol=1e-15)
    assert radius == pytest.approx(0.025, abs=1e-15)


def test_v0_radius_cap_is_the_distance_to_the_reach_in_x_and_z() -> None:
    """Reach: x in [-0.074, 0.074], z in [-0.074, 0.069]; y does not limit the radius."""
    assert V0.radius_cap((0.0, 0.0, 0.0)) == pytest.approx(0.069, abs=1e-15)
    assert V0.radius_cap((0.0, 5.0, 0.0)) == pytest.approx(0.069, abs=1e-15)
    assert V0.radius_cap((0.06, 0.0, 0.0)) == pytest.approx(0.014, abs=1e-15)
    assert V0.radius_cap((-0.065, 0.0, 0.0)) == pytest.approx(0.009, abs=1e-15)
    assert V0.radius_cap((0.0, 0.0, 0.06)) == pytest.approx(0.009, abs=1e-15)
    assert V0.radius_cap((0.0, 0.0, -0.062)) == pytest.approx(0.012, abs=1e-15)
    # the radius an action asks for is capped there
    action = V0.circle_to_action((0.06, 0.0, 0.0), 0.07)
    assert V0.to_circle(action)[1] == pytest.approx(0.014, abs=1e-6)


def test_v0_circle_to_action_known_answers_and_clipping() -> None:
    np.testing.assert_allclose(V0.circle_to_action((0.0, 0.005, -0.0025), 0.04), 0.0, atol=1e-7)
    np.testing.assert_array_equal(V0.circle_to_action((0.07, 0.07, 0.065), 0.07), np.ones(4))
    np.testing.assert_array_equal(V0.circle_to_action((-0.07, -0.06, -0.07), 0.01), -np.ones(4))
    np.testing.assert_array_equal(V0.circle_to_action((1.0, 1.0, 1.0), 1.0), np.ones(4))
    np.testing.assert_array_equal(V0.circle_to_action((-1.0, -1.0, -1.0), 0.0), -np.ones(4))
    a = V0.circle_to_action((0.035, -0.0275, 0.03125), 0.055)
    assert a.dtype == np.float32
    np.testing.assert_allclose(a, (0.5, -0.5, 0.5, 0.5), atol=1e-7)
    assert V0.observed_circle((0.035, -0.0275, 0.03125), 0.055) == pytest.approx(a.tolist())


def test_a_v0_map_of_one_radius_always_gives_it() -> None:
    amap = ActionMap(BOX, 0.05, 0.05, 0.05, 60.0, 0.1)
    assert amap.circle_to_action((0.0, 0.005, -0.0025), 0.05)[3] == 0.0
    assert amap.circle_to_action((0.0, 0.005, -0.0025), 0.07)[3] == 0.0
    for r in (-1.0, 0.3, 1.0):
        assert amap.to_circle(np.array([0.0, 0.0, 0.0, r]))[1] == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"min_radius": 0.0}, "need 0 < min_radius <= max_radius, got 0.0, 0.07"),
        ({"min_radius": -0.01}, "need 0 < min_radius <= max_radius"),
        ({"min_radius": 0.08}, "need 0 < min_radius <= max_radius, got 0.08, 0.07"),
        ({"reach_margin": -0.001}, "reach_margin must be non-negative, got -0.001"),
        ({"reach_margin": float("nan")}, "reach_margin must be non-negative, got nan"),
    ],
)
def test_v0_map_arguments_are_checked(kwargs, needle) -> None:
    args = {"min_radius": 0.01, "max_radius": 0.07, **kwargs}
    with pytest.raises(ValueError, match=needle):
        ActionMap(BOX, prescribed_radius=0.05, session_s=60.0, decision_s=0.1, **args)


def test_v0_map_bounds_are_inclusive() -> None:
    ActionMap(BOX, 0.05, 0.05, 0.05, 60.0, 0.1)  # min == max
    ActionMap(BOX, 0.01, 0.07, 0.05, 60.0, 0.1, reach_margin=0.0)
    ActionMap(BOX, 0.5, 0.7, 0.05, 60.0, 0.1, reach_margin=0.5)


@pytest.mark.parametrize("amap", [V0, V1], ids=["v0", "v1"])
def test_a_batch_of_any_shape_maps_as_its_elements(amap) -> None:
    rng = np.random.default_rng(3)
    a = rng.uniform(-1.3, 1.3, (2, 5, amap.action_dim))
    center, radius = amap.to_circle(a)
    assert center.shape == (2, 5, 3)
    radius = np.broadcast_to(radius, (2, 5))
    for i in range(2):
        for j in range(5):
            c, r = amap.to_circle(a[i, j])
            np.testing.assert_allclose(center[i, j], c, atol=1e-15)
            assert radius[i, j] == pytest.approx(r, abs=1e-15)


# -- RewardWeights and reward_terms ---------------------------------------------------------


def test_reward_terms_known_answer_v0_and_v1() -> None:
    from rehab_gym.task.reward import reward_terms

    w = RewardWeights()
    reward, terms = reward_terms(
        w, n_emg_mvc=np.float32(0.25), tracking_mm=4, radius=0.04, prescribed_radius=0.05,
        outside_fraction=0.25,
    )  # fmt: skip
    assert list(terms) == list(V0_TERMS)
    assert terms == pytest.approx(
        {"n_emg_mvc": 0.25, "tracking": 4.0, "range_shortfall": 0.2, "outside_box": 0.25}
    )
    assert all(type(v) is float for v in terms.values()) and type(reward) is float
    assert reward == pytest.approx(-(2.5 + 0.2 + 0.4 + 1.25))
    # a radius at or above the prescription has no shortfall
    _, terms = reward_terms(
        w, n_emg_mvc=0.1, tracking_mm=1.0, radius=0.06, prescribed_radius=0.05,
        outside_fraction=0.0,
    )  # fmt: skip
    assert terms["range_shortfall"] == 0.0
    reward, terms = reward_terms(w, n_emg_mvc=0.25, tracking_mm=4.0, terms=V1_TERMS)
    assert terms == {"n_emg_mvc": 0.25, "tracking": 4.0}
    assert reward == pytest.approx(-2.7)


def test_reward_terms_of_v0_need_the_radius_and_the_fraction_outside() -> None:
    from rehab_gym.task.reward import reward_terms

    w = RewardWeights()
    base = {"n_emg_mvc": 0.1, "tracking_mm": 1.0}
    for missing in [
        {"prescribed_radius": 0.05, "outside_fraction": 0.0},
        {"radius": 0.05, "outside_fraction": 0.0},
        {"radius": 0.05, "prescribed_radius": 0.05},
    ]:
        with pytest.raises(AssertionError):
            reward_terms(w, **base, **missing)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), True, "1", None])
def test_reward_weights_must_be_non_negative_finite_numbers(bad) -> None:
    with pytest.raises(
        ValueError, match=f"reward weight tracking must be a non-negative number, got {bad!r}"
    ):
        RewardWeights(tracking=bad)


def test_reward_weights_of_zero_and_fractions_are_accepted() -> None:
    w = RewardWeights(n_emg_mvc=0, tracking=0.0, range_shortfall=0.5, outside_box=1)
    assert w.as_dict() == {
        "n_emg_mvc": 0.0,
        "tracking": 0.0,
        "range_shortfall": 0.5,
        "outside_box": 1.0,
    }


def test_reward_weights_coerce() -> None:
    assert RewardWeights.coerce(None) == RewardWeights()
    w = RewardWeights(tracking=0.2)
    assert RewardWeights.coerce(w) is w
    assert RewardWeights.coerce({"tracking": 0.2}) == w
    assert RewardWeights.coerce({"n_emg_mvc": 1.0}, V1_TERMS) == RewardWeights(n_emg_mvc=1.0)
    with pytest.raises(ValueError) as e:
        RewardWeights.coerce({"foo": 1.0, "outside_box": 1.0, "bar": 2}, V1_TERMS)
    assert str(e.value) == (
        "reward_weights: unknown term(s) 'foo', 'outside_box', 'bar'; "
        "the terms are n_emg_mvc, tracking"
    )
    with pytest.raises(TypeError) as e:
        RewardWeights.coerce([1.0, 2.0], V1_TERMS)
    assert str(e.value) == (
        "reward_weights must be None, a RewardWeights or a mapping of "
        "n_emg_mvc, tracking to numbers, got list"
    )


# -- MovingCircle ---------------------------------------------------------------------------

#: a circle whose every parameter differs, so that no two can be swapped unseen
PATH = MovingCircle(
    center0=(0.011, -0.023, 0.037), center_rate=(0.0031, -0.0052, 0.0073),
    radius0=0.041, radius_rate=0.0067, t0=1.25, omega=np.pi / 2,
)  # fmt: skip


def test_the_moving_circle_at_known_times() -> None:
    """At phases 5 pi / 2, 2 pi and pi the point is beside, above and below the centre."""
    at = PATH(5.0)  # tau = 3.75, phase 5 pi / 2: +x
    c = np.array([0.011 + 3.75 * 0.0031, -0.023 - 3.75 * 0.0052, 0.037 + 3.75 * 0.0073])
    np.testing.assert_allclose(
        at.position, c + np.array([0.041 + 3.75 * 0.0067, 0.0, 0.0]), atol=1e-15
    )
    # at phase 2 pi (t = 4), the point is straight above the centre in z
    at = PATH(4.0)
    tau = 4.0 - 1.25
    c = np.array(PATH.center0) + tau * np.array(PATH.center_rate)
    np.testing.assert_allclose(
        at.position, c + np.array([0.0, 0.0, 0.041 + tau * 0.0067]), atol=1e-15
    )
    # at phase pi (t = 2), straight below
    at = PATH(2.0)
    c = np.array(PATH.center0) + 0.75 * np.array(PATH.center_rate)
    np.testing.assert_allclose(
        at.position, c - np.array([0.0, 0.0, 0.041 + 0.75 * 0.0067]), atol=1e-15
    )


def test_the_moving_circles_derivatives_are_those_of_its_position() -> None:
    """Velocity and acceleration against central differences of the position."""
    t = np.linspace(0.3, 3.7, 9)
    h = 1e-4
    s, p, m = PATH(t), PATH(t + h), PATH(t - h)
    np.testing.assert_allclose(s.velocity, (p.position - m.position) / (2 * h), atol=1e-9)
    acc = (p.position - 2 * s.position + m.position) / h**2
    np.testing.assert_allclose(s.acceleration, acc, atol=1e-6)
    # the radius's own rate shows: its share of the acceleration is not negligible
    still = MovingCircle(PATH.center0, PATH.center_rate, 0.041, 0.0, 1.25, np.pi / 2)
    assert np.max(np.abs(still(t).acceleration - s.acceleration)) > 1e-3


def test_the_moving_circle_keeps_the_shape_of_its_times() -> None:
    t = np.array([[0.5, 1.0, 1.5], [2.0, 2.5, 3.0]])
    s = PATH(t)
    for arr in (s.position, s.velocity, s.acceleration):
        assert arr.shape == (2, 3, 3)
    one = PATH(1.5)
    assert one.position.shape == (3,)
    np.testing.assert_array_equal(s.position[0, 2], one.position)
    np.testing.assert_array_equal(s.velocity[0, 2], one.velocity)
    # exact numbers as times
    np.testing.assert_allclose(PATH(Fraction(3, 2)).position, one.position, atol=1e-15)


def test_the_compiled_sampling_is_the_moving_circle() -> None:
    t = np.linspace(0.0, 2.0, 7)
    pos, vel = np.empty((7, 3)), np.empty((7, 3))
    PATH.sample_into(t, pos, vel)
    ref = PATH(t)
    np.testing.assert_allclose(pos, ref.position, atol=1e-15)
    np.testing.assert_allclose(vel, ref.velocity, atol=1e-14)


# -- CircleCommand.plan ---------------------------------------------------------------------


def _command() -> CircleCommand:
    return CircleCommand(
        np.array([0.01, -0.02, 0.005]), 0.03, max_center_speed=0.02, max_radius_rate=0.01
    )


def test_a_far_target_is_approached_at_the_speed_limit() -> None:
    """6 cm away, 0.5 s at 2 cm/s: 1 cm along the line, the radius 5 mm toward its target."""
    cmd = _command()
    d = np.array([0.02, 0.04, -0.04])  # |d| = 0.06
    path = cmd.plan(np.array([0.01, -0.02, 0.005]) + d, 0.05, t0=2.0, dt=0.5, omega=7.0)
    assert path.center0 == (0.01, -0.02, 0.005)
    np.testing.assert_allclose(path.center_rate, d / 3.0, atol=1e-15)  # 1 cm in 0.5 s
    assert (path.radius0, path.t0, path.omega) == (0.03, 2.0, 7.0)
    assert path.radius_rate == pytest.approx(0.01, abs=1e-15)
    np.testing.assert_allclose(cmd.center, np.array([0.01, -0.02, 0.005]) + d / 6.0, atol=1e-15)
    assert cmd.radius == pytest.approx(0.035, abs=1e-15)
    # shrinking is limited as growing is
    path = cmd.plan(cmd.center, 0.0, t0=2.5, dt=0.5, omega=7.0)
    assert path.radius_rate == pytest.approx(-0.01, abs=1e-15)
    assert cmd.radius == pytest.approx(0.03, abs=1e-15)


def test_a_near_target_is_reached_within_the_interval() -> None:
    cmd = _command()
    target = np.array([0.013, -0.024, 0.005])  # 5 mm away: less than 1 cm
    path = cmd.plan(target, 0.032, t0=0.0, dt=0.5, omega=10.0)
    np.testing.assert_allclose(cmd.center, target, atol=1e-15)
    assert cmd.radius == pytest.approx(0.032, abs=1e-15)
    np.testing.assert_allclose(path.center_rate, (0.006, -0.008, 0.0), atol=1e-15)
    assert path.radius_rate == pytest.approx(0.004, abs=1e-15)
    # already there: the circle holds still
    path = cmd.plan(target, 0.032, t0=0.5, dt=0.5, omega=10.0)
    assert path.center_rate == (0.0, 0.0, 0.0) and path.radius_rate == 0.0
    np.testing.assert_allclose(cmd.center, target, atol=1e-15)


def test_the_planned_path_is_continuous_and_within_the_rate_limits() -> None:
    cmd = CircleCommand(np.zeros(3), 0.05)
    rng = np.random.default_rng(4)
    t0, dt = 0.0, 0.1
    previous = None
    for _ in range(30):
        target = rng.uniform(-0.05, 0.05, 3)
        path = cmd.plan(target, rng.uniform(0.01, 0.07), t0, dt, 10.0)
        assert np.linalg.norm(path.center_rate) <= 0.02 + 1e-12
        assert abs(path.radius_rate) <= 0.01 + 1e-12
        if previous is not None:  # each interval starts where the last one ended
            np.testing.assert_allclose(path(t0).position, previous(t0).position, atol=1e-15)
        previous, t0 = path, t0 + dt


def test_targets_given_as_exact_numbers_are_accepted() -> None:
    cmd = CircleCommand(np.zeros(3), 0.05)
    cmd.plan([Decimal("0.001"), Fraction(1, 1000), Decimal("0")], Fraction(1, 20), 0.0, 0.5, 10.0)
    np.testing.assert_allclose(cmd.center, (0.001, 0.001, 0.0), atol=1e-15)
    assert cmd.radius == pytest.approx(0.05)


@pytest.mark.parametrize(("amap", "n"), [(V0, 4), (V1, 3)], ids=["v0", "v1"])
def test_a_batch_of_float32_actions_maps_as_its_single_actions_bit_for_bit(amap, n) -> None:
    """Both paths compute in float64 whatever the action's dtype (a policy's float32
    actions): the batch path must give exactly the centres and radii of the single one."""
    rng = np.random.default_rng(7)
    batch = rng.uniform(-1.2, 1.2, size=(16, n)).astype(np.float32)
    # at the origin the reach does not cap v0's radius: an unclipped 1.2 or 5 would show
    batch[:2] = 0.0
    batch[0, -1], batch[1, -1] = 1.2, 5.0
    centres, radii = amap.to_circle(batch)
    assert centres.dtype == np.float64
    for k, a in enumerate(batch):
        c, r = amap.to_circle(a)
        np.testing.assert_array_equal(centres[k], c)
        assert float(np.broadcast_to(radii, (16,))[k]) == r
