"""The reward of one decision interval: a weighted sum of named, documented terms.

All terms are costs (>= 0) and the reward is minus their weighted sum::

    reward = -(w_n_emg * n_emg_mvc + w_tracking * tracking + w_range * range_shortfall
               + w_box * outside_box)

* ``n_emg_mvc``: mean N_EMG over the interval as a fraction of the patient's N_EMG at
  maximal voluntary contraction (the per-patient normalisation; the observed effort,
  never the ground truth, which is ``effort_truth``, the mean squared activation).
* ``tracking``: RMS tip tracking error over the interval, in units of 1 mm.
* ``range_shortfall``: ``max(0, r_prescribed - r) / r_prescribed`` of the commanded
  radius (range of motion below the prescription). ``RehabCircle-v0`` only.
* ``outside_box``: fraction of the interval the desired tip was outside the admissible
  box (Table 4). ``RehabCircle-v0`` only.

``RehabCircle-v1`` holds the radius at the prescription and keeps the circle in the box
by construction, so its reward has the first two terms only (:data:`V1_TERMS`).

A failed interval (the simulation could not go on) is not scored from its terms: it
costs :func:`failure_cost`, no less than the worst completed step for every step the
failure cut short, so an agent is never paid for breaking the simulation.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

#: the terms of each environment version's reward
V0_TERMS = ("n_emg_mvc", "tracking", "range_shortfall", "outside_box")
V1_TERMS = ("n_emg_mvc", "tracking")
#: the per-step cost a failure is charged at least, in units of each term: full MVC
#: effort, 10 mm tracking error, no range at all, wholly outside the box
FAILURE_TERM_FLOOR = {
    "n_emg_mvc": 1.0, "tracking": 10.0, "range_shortfall": 1.0, "outside_box": 1.0,
}  # fmt: skip


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see module docstring)."""

    n_emg_mvc: float = 10.0
    tracking: float = 0.05
    range_shortfall: float = 2.0
    outside_box: float = 5.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if isinstance(value, bool | np.bool_) or not (
                isinstance(value, numbers.Real) and value >= 0 and math.isfinite(value)
            ):  # fmt: skip
                raise ValueError(
                    f"reward weight {name} must be a non-negative number, got {value!r}"
                )
            object.__setattr__(self, name, float(value))  # a NumPy float32 reckons apart

    @classmethod
    def coerce(cls, value: Any, terms: tuple[str, ...] = V0_TERMS) -> RewardWeights:
        """``value`` as weights: ``None`` (the defaults), a :class:`RewardWeights`, or a
        mapping of term names to numbers (what a spec's JSON round trip gives; missing
        names keep their defaults; a mapping of every field, as a round trip writes a
        :class:`RewardWeights`, is taken whole). Anything else, or a name that is not one of
        ``terms``, is refused with a ``ValueError``/``TypeError`` naming it."""
        if value is None:
            return cls()
        if isinstance(value, cls):  # the weights of terms a version lacks go unused
            return value
        if isinstance(value, Mapping):
            if set(value) == {f.name for f in fields(cls)}:
                # every field: a RewardWeights written out whole (a spec's JSON round trip
                # of one), whose weights of terms a version lacks go unused, as above
                return cls(**{str(k): v for k, v in value.items()})
            unknown = [k for k in value if k not in terms]
            if unknown:
                raise ValueError(
                    f"reward_weights: unknown term(s) {', '.join(map(repr, unknown))}; "
                    f"the terms are {', '.join(terms)}"
                )
            return cls(**{str(k): v for k, v in value.items()})
        raise TypeError(
            f"reward_weights must be None, a RewardWeights or a mapping of "
            f"{', '.join(terms)} to numbers, got {type(value).__name__}"
        )

    def as_dict(self, terms: tuple[str, ...] = V0_TERMS) -> dict[str, float]:
        """The weights of ``terms`` as a plain dict (JSON-ready)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self) if f.name in terms}


def reward_terms(
    weights: RewardWeights,
    *,
    n_emg_mvc: float,
    tracking_mm: float,
    radius: float | None = None,
    prescribed_radius: float | None = None,
    outside_fraction: float | None = None,
    terms: tuple[str, ...] = V0_TERMS,
) -> tuple[float, dict[str, float]]:
    """The reward and its terms (unweighted) for one interval; ``terms`` picks the
    version's terms (:data:`V0_TERMS` needs the radius, the prescription and the
    fraction outside the box)."""
    out = {"n_emg_mvc": float(n_emg_mvc), "tracking": float(tracking_mm)}
    if "range_shortfall" in terms:
        assert radius is not None and prescribed_radius is not None
        out["range_shortfall"] = max(0.0, prescribed_radius - radius) / prescribed_radius
    if "outside_box" in terms:
        assert outside_fraction is not None
        out["outside_box"] = float(outside_fraction)
    reward = -sum(getattr(weights, k) * v for k, v in out.items())
    return float(reward), out


def failure_cost(
    weights: RewardWeights, worst_step_cost: float, steps_left: int, terms: tuple[str, ...]
) -> float:
    """What a failed interval costs: for each of the ``steps_left`` steps the failure cut
    short (itself included), the larger of the worst completed step's cost and the cost
    of a step at :data:`FAILURE_TERM_FLOOR`."""
    floor = sum(getattr(weights, k) * FAILURE_TERM_FLOOR[k] for k in terms)
    return max(float(worst_step_cost), floor) * max(int(steps_left), 1)
