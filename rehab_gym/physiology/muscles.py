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


class MuscleCurves:
    """MuJoCo's muscle force curves for many states at once (vectorised).

    MuJoCo's ``<muscle>`` force is ``gain(L, V) * act + bias(L)`` with a piecewise-quadratic
    active force-length curve, a piecewise-quadratic force-velocity curve and a passive
    force-length curve (see MuJoCo's documentation of the muscle model). ``mju_muscleGain``
    and ``mju_muscleBias`` evaluate them one muscle and one state at a time; this class
    evaluates the same curves, with the same parameters read from the compiled model, on
    arrays of states, which is what the 200 Hz patient controller needs. Tests check it
    against MuJoCo's functions.

    Args:
        model: the compiled scene.
        actuators: ids of the muscle actuators, in the order the arrays use.
    """

    def __init__(self, model: object, actuators: ArrayLike) -> None:
        ids = np.asarray(actuators, dtype=int)
        gp = np.asarray(model.actuator_gainprm)[ids, :9]  # type: ignore[attr-defined]
        bp = np.asarray(model.actuator_biasprm)[ids, :9]  # type: ignore[attr-defined]
        lr = np.asarray(model.actuator_lengthrange)[ids]  # type: ignore[attr-defined]
        acc0 = np.asarray(model.actuator_acc0)[ids]  # type: ignore[attr-defined]
        tiny = 1e-15  # MuJoCo's mjMINVAL
        self._tiny = tiny

        def unpack(prm: np.ndarray) -> dict[str, np.ndarray]:
            force = np.where(prm[:, 2] < 0, prm[:, 3] / np.maximum(tiny, acc0), prm[:, 2])
            l0 = np.maximum(tiny, (lr[:, 1] - lr[:, 0]) / np.maximum(tiny, prm[:, 1] - prm[:, 0]))
            lmin, lmax = prm[:, 4], prm[:, 5]
            a, b = 0.5 * (lmin + 1.0), 0.5 * (1.0 + lmax)
            return {
                "r0": prm[:, 0], "force": force, "l0": l0, "lmin": lmin, "lmax": lmax,
                "a": a, "b": b, "fpmax": prm[:, 7], "fvmax": prm[:, 8],
                "vscale": np.maximum(tiny, l0 * prm[:, 6]),
                "w_rise": np.maximum(tiny, a - lmin), "w_top_lo": np.maximum(tiny, 1.0 - a),
                "w_top_hi": np.maximum(tiny, b - 1.0), "w_fall": np.maximum(tiny, lmax - b),
            }  # fmt: skip

        self._g = unpack(gp)
        self._b = unpack(bp)
        self._lr0 = lr[:, 0]

    def _normalised_length(self, p: dict[str, np.ndarray], length: np.ndarray) -> np.ndarray:
        return p["r0"] + (length - self._lr0) / p["l0"]

    def gain(self, length: ArrayLike, velocity: ArrayLike) -> np.ndarray:
        """Active gain (N per unit activation, negative: muscles pull) at each state."""
        p, tiny = self._g, self._tiny
        x = self._normalised_length(p, np.asarray(length, dtype=float))
        v = np.asarray(velocity, dtype=float) / p["vscale"]
        lmin, lmax, a, b = p["lmin"], p["lmax"], p["a"], p["b"]
        # active force-length: rising, top (two halves) and falling quadratic pieces
        below_one = x <= 1.0
        lo_piece = x <= a
        hi_piece = x > b
        num = np.where(
            below_one, np.where(lo_piece, x - lmin, 1.0 - x), np.where(hi_piece, lmax - x, x - 1.0)
        )
        den = np.where(
            below_one,
            np.where(lo_piece, p["w_rise"], p["w_top_lo"]),
            np.where(hi_piece, p["w_fall"], p["w_top_hi"]),
        )
        sq = 0.5 * (num / den) ** 2
        fl = np.where(lo_piece | hi_piece, sq, 1.0 - sq)
        fl = np.where((x < lmin) | (x > lmax), 0.0, fl)
        # force-velocity: zero below -1, quadratic to 1 at 0, quadratic up to fvmax
        fvmax, y = p["fvmax"], p["fvmax"] - 1.0
        fv = np.where(v <= 0.0, (v + 1.0) ** 2, fvmax - (y - v) ** 2 / np.maximum(tiny, y))
        fv = np.where(v <= -1.0, 0.0, np.where(v > y, fvmax, fv))
        return -p["force"] * fl * fv

    def bias(self, length: ArrayLike) -> np.ndarray:
        """Passive force (N, negative: muscles pull) at each length."""
        p = self._b
        x = self._normalised_length(p, np.asarray(length, dtype=float))
        rel = (x - 1.0) / p["w_top_hi"]  # (x - 1) / (b - 1)
        passive = np.where(x <= p["b"], 0.5 * rel**2, rel - 0.5)  # 0.5 + (x - b) / (b - 1)
        return np.where(x <= 1.0, 0.0, -p["force"] * p["fpmax"] * passive)
