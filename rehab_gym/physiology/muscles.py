"""The arm's eight muscle groups: moment arms, strengths and how they are parametrised.

Each muscle is a MuJoCo ``<muscle>`` actuator on a fixed tendon whose length is
``L = sum_j c_j q_j`` over the arm's joints ``(sh_yaw, sh_pitch, elbow)``, so the
constant coefficient ``c_j`` is minus the muscle's moment arm at joint ``j`` (a
contracting muscle with ``c_j < 0`` produces a positive torque). MuJoCo supplies the
force-length, force-velocity and passive force-length curves and first-order
activation dynamics (time constants 10 ms up, 40 ms down).

Moment arms (m) and maximal isometric forces (N) are rounded values of the order
reported for these groups by Holzbaur, Murray & Delp (2005, Ann. Biomed. Eng. 33:829)
and Murray, Delp & Buchanan (1995, J. Biomech. 28:513); the arm here is reduced to
three joints, so they are representative, not anatomical.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

ARM_JOINTS = ("sh_yaw", "sh_pitch", "elbow")


@dataclass(frozen=True)
class MuscleSpec:
    """One muscle group: name, moment arms per arm joint (m), maximal force (N)."""

    name: str
    moment_arms: tuple[float, float, float]
    max_force: float
    flexor: bool  # True for muscles whose elbow moment arm is positive (elbow flexors)


#: positive moment arm: pulling turns the joint in its positive direction
#: (sh_yaw: horizontal adduction, sh_pitch: flexion / forward elevation, elbow: flexion)
MUSCLES: tuple[MuscleSpec, ...] = (
    MuscleSpec("deltoid_anterior", (0.010, 0.025, 0.0), 800.0, False),
    MuscleSpec("deltoid_posterior", (-0.015, -0.025, 0.0), 600.0, False),
    MuscleSpec("pectoralis_major", (0.030, 0.010, 0.0), 800.0, False),
    MuscleSpec("infraspinatus", (-0.025, 0.0, 0.0), 900.0, False),
    MuscleSpec("biceps", (0.0, 0.015, 0.035), 620.0, True),
    MuscleSpec("triceps_long", (0.0, -0.020, -0.020), 800.0, False),
    MuscleSpec("brachialis", (0.0, 0.0, 0.030), 990.0, True),
    MuscleSpec("triceps_lateral", (0.0, 0.0, -0.020), 1200.0, False),
)
MUSCLE_NAMES = tuple(m.name for m in MUSCLES)
N_MUSCLES = len(MUSCLES)

#: width of MuJoCo's operating range of normalised fibre length across the joint ranges
OPERATING_RANGE_WIDTH = 1.5
#: activation and deactivation time constants (s)
ACTIVATION_TIME_CONSTANTS = (0.01, 0.04)


def effort_truth(activation: ArrayLike) -> float:
    """Ground-truth effort: the mean squared muscle activation.

    ``activation`` is one sample (8,) or a series (n, 8); a series gives the mean over
    its samples. Evaluation code only: policies never see it.
    """
    a = np.asarray(activation, dtype=float)
    return float(np.mean(a**2))
