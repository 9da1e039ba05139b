"""The reward of one decision interval: a weighted sum of named, documented terms.

All terms are costs (>= 0) and the reward is minus their weighted sum::

    reward = -(w_effort * effort + w_tracking * tracking + w_range * range_shortfall
               + w_box * outside_box)

* ``effort``: mean N_EMG over the interval as a fraction of the patient's N_EMG at
  maximal voluntary contraction (the per-patient normalisation; observable, not truth).
* ``tracking``: RMS tip tracking error over the interval, in units of 1 mm.
* ``range_shortfall``: ``max(0, r_prescribed - r) / r_prescribed`` of the commanded
  radius (range of motion below the prescription).
* ``outside_box``: fraction of the interval the desired tip was outside the admissible
  box (Table 4).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see module docstring)."""

    effort: float = 10.0
    tracking: float = 0.05
    range_shortfall: float = 2.0
    outside_box: float = 5.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (isinstance(value, int | float) and value >= 0 and value == value):
                raise ValueError(
                    f"reward weight {name} must be a non-negative number, got {value!r}"
                )


def reward_terms(
    weights: RewardWeights,
    *,
    effort: float,
    tracking_mm: float,
    radius: float,
    prescribed_radius: float,
    outside_fraction: float,
) -> tuple[float, dict[str, float]]:
    """The reward and its terms (unweighted) for one interval."""
    terms = {
        "effort": float(effort),
        "tracking": float(tracking_mm),
        "range_shortfall": max(0.0, prescribed_radius - radius) / prescribed_radius,
        "outside_box": float(outside_fraction),
    }
    reward = -sum(getattr(weights, k) * v for k, v in terms.items())
    return float(reward), terms
