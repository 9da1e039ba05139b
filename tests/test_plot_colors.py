"""Each policy of a comparison keeps one colour in every figure, and no two share one."""

from __future__ import annotations

from matplotlib.colors import to_rgba

from rehab_gym.plots.compare import COLORS, _color


def test_every_policy_of_a_comparison_has_a_colour_of_its_own() -> None:
    policies = [*COLORS, *(f"agent-{k}" for k in range(20))]
    colours = [to_rgba(_color(name, policies)) for name in policies]
    assert len(set(colours)) == len(policies) == 27


def test_a_policys_colour_depends_on_the_comparison_not_on_where_it_is_drawn() -> None:
    policies = ["FixedCircle", "PPO", "BayesianOptimization", "SAC"]
    # the named ones keep theirs; an agent's is the same whichever row or panel draws it
    assert _color("BayesianOptimization", policies) == COLORS["BayesianOptimization"]
    assert _color("PPO", policies) == _color("PPO", list(policies))
    assert to_rgba(_color("PPO", policies)) not in {to_rgba(c) for c in COLORS.values()}
    assert to_rgba(_color("PPO", policies)) != to_rgba(_color("SAC", policies))
