"""The effort landscape of circles and the oracle: the least-effort admissible circle.

The ground truth is measured on the simulator itself: for a centre ``c`` the device
guides the patient round the horizontal circle of radius ``r`` at ``omega`` about
``c`` (starting at rest on the circle), and after a warm-up the mean squared muscle
activation over whole periods is the circle's effort. Every centre is evaluated with
the same noise seed (common random numbers), so differences between centres are not
noise. The centres searched are those whose whole circle lies in the admissible box
(Table 4 shrunk by ``r`` in x and z). A grid is searched first, then a compass search
refines the best grid point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from rehab_gym import paper
from rehab_gym.geometry import Box
from rehab_gym.physiology.muscles import effort_truth
from rehab_gym.physiology.patient import Patient
from rehab_gym.session import CoupledSession, SessionLog
from rehab_gym.trajectories import Circle

Array = NDArray[np.float64]

PRESCRIBED_RADIUS_M = 0.05
PRESCRIBED_OMEGA = 10.0
#: grid points per axis (x, y, z) of the coarse search
DEFAULT_GRID = (3, 6, 3)


@dataclass(frozen=True)
class CircleEffort:
    """Scores of one circle: ground-truth effort, observed N_EMG, tracking."""

    center: tuple[float, float, float]
    effort_truth: float
    n_emg: float
    rmse_mm: float


@dataclass
class EffortMap:
    """Evaluated circles and the oracle among them."""

    patient_id: str
    radius_m: float
    omega: float
    region: Box
    circles: list[CircleEffort] = field(default_factory=list)
    #: the coarse grid's axes (x, y, z) and its efforts ``[ix, iy, iz]``
    grid_axes: tuple[Array, Array, Array] | None = None
    grid_effort: Array | None = None

    @property
    def oracle(self) -> CircleEffort:
        return min(self.circles, key=lambda c: c.effort_truth)

    @property
    def worst(self) -> CircleEffort:
        return max(self.circles, key=lambda c: c.effort_truth)

    def at(self, center: tuple[float, float, float]) -> CircleEffort | None:
        for c in self.circles:
            if np.allclose(c.center, center, atol=1e-9):
                return c
        return None


class CircleEvaluator:
    """Evaluates circles for one patient, reusing one compiled scene."""

    def __init__(
        self,
        patient: Patient,
        *,
        radius: float = PRESCRIBED_RADIUS_M,
        omega: float = PRESCRIBED_OMEGA,
        warmup_s: float = 0.4,
        periods: int = 2,
        seed: int = 0,
    ) -> None:
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive number of metres, got {radius}")
        if not (np.isfinite(omega) and omega > 0):
            raise ValueError(f"omega must be a positive number of rad/s, got {omega}")
        self.patient = patient
        self.radius = float(radius)
        self.omega = float(omega)
        self.warmup_s = float(warmup_s)
        self.periods = int(periods)
        self.seed = seed
        self.session = CoupledSession(patient, np.random.default_rng(seed))
        self._cache: dict[tuple[float, float, float], CircleEffort] = {}

    def __call__(self, center: Array | tuple[float, float, float]) -> CircleEffort:
        key = tuple(round(float(v), 9) for v in center)
        if key in self._cache:
            return self._cache[key]
        circle = Circle(radius=self.radius, omega=self.omega, center=key)  # type: ignore[arg-type]
        s = self.session
        s.reset(circle(0.0).position, rng=np.random.default_rng(self.seed))
        measure = self.periods * 2 * np.pi / self.omega
        n_ticks = round((self.warmup_s + measure) / s.tick)
        log = SessionLog()
        s.run(circle, n_ticks, log)
        a = log.arrays()
        keep = a["tick_time"] > self.warmup_s
        keep_dev = a["time"] > self.warmup_s
        err = np.linalg.norm(a["tip"][keep_dev] - a["desired"][keep_dev], axis=1)
        result = CircleEffort(
            center=key,  # type: ignore[arg-type]
            effort_truth=effort_truth(a["activation"][keep]),
            n_emg=float(np.mean(a["n_emg"][keep])),
            rmse_mm=float(np.sqrt(np.mean(err**2)) * 1e3),
        )
        self._cache[key] = result
        return result


def centre_region(radius: float = PRESCRIBED_RADIUS_M, box: Box | None = None) -> Box:
    """Centres whose horizontal circle of ``radius`` lies wholly in the admissible box."""
    return (box or paper.admissible_box()).shrink(radius)


def effort_map(
    patient: Patient,
    *,
    radius: float = PRESCRIBED_RADIUS_M,
    omega: float = PRESCRIBED_OMEGA,
    grid: tuple[int, int, int] = DEFAULT_GRID,
    refine_levels: int = 2,
    seed: int = 0,
    evaluator: CircleEvaluator | None = None,
) -> EffortMap:
    """Grid search plus compass refinement of the least-effort circle (the oracle)."""
    if any(n < 2 for n in grid):
        raise ValueError(f"the grid needs at least 2 points per axis, got {grid}")
    ev = evaluator or CircleEvaluator(patient, radius=radius, omega=omega, seed=seed)
    region = centre_region(radius)
    axes = [
        np.linspace(lo, hi, n) for lo, hi, n in zip(region.lower, region.upper, grid, strict=True)
    ]
    emap = EffortMap(patient.patient_id, radius, omega, region, grid_axes=tuple(axes))  # type: ignore[arg-type]
    emap.grid_effort = np.empty(tuple(grid))
    for i, x in enumerate(axes[0]):
        for j, y in enumerate(axes[1]):
            for k, z in enumerate(axes[2]):
                result = ev((x, y, z))
                emap.circles.append(result)
                emap.grid_effort[i, j, k] = result.effort_truth
    origin = ev((0.0, 0.0, 0.0))
    if origin not in emap.circles:
        emap.circles.append(origin)
    step = np.array([a[1] - a[0] for a in axes]) / 2
    best = np.asarray(emap.oracle.center)
    for _ in range(refine_levels):
        improved = True
        while improved:
            improved = False
            for axis in range(3):
                for sign in (-1.0, 1.0):
                    cand = best.copy()
                    cand[axis] = np.clip(
                        cand[axis] + sign * step[axis], region.lo[axis], region.hi[axis]
                    )
                    if np.allclose(cand, best):
                        continue
                    result = ev(cand)
                    if result not in emap.circles:
                        emap.circles.append(result)
                    if result.effort_truth < ev(best).effort_truth:
                        best, improved = np.asarray(result.center), True
        step = step / 2
    return emap


def _oracle_of(args: tuple[Patient, dict[str, object]]) -> EffortMap:
    patient, kwargs = args
    return effort_map(patient, **kwargs)  # type: ignore[arg-type]


def effort_maps(patients: list[Patient], jobs: int = 1, **kwargs: object) -> list[EffortMap]:
    """:func:`effort_map` of several patients, in ``jobs`` processes (same results)."""
    if jobs <= 1 or len(patients) <= 1:
        return [effort_map(p, **kwargs) for p in patients]  # type: ignore[arg-type]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_oracle_of, [(p, kwargs) for p in patients]))


@dataclass(frozen=True)
class OracleSpread:
    """How the oracle centres of a set of patients differ."""

    mean_center: tuple[float, float, float]
    mean_distance_mm: float
    distinct_corners: int
    at_a_corner: int


def oracle_spread(maps: list[EffortMap]) -> OracleSpread:
    """Mean distance of the oracle centres from their mean, and how many sit at corners."""
    centers = np.array([m.oracle.center for m in maps])
    mean = centers.mean(axis=0)
    corners = set()
    at_corner = 0
    for m, c in zip(maps, centers, strict=True):
        lo, hi = m.region.lo, m.region.hi
        on_lo, on_hi = np.isclose(c, lo, atol=1e-6), np.isclose(c, hi, atol=1e-6)
        if np.all(on_lo | on_hi):
            at_corner += 1
            corners.add(tuple(on_hi.tolist()))
    return OracleSpread(
        mean_center=tuple(float(v) for v in mean),  # type: ignore[arg-type]
        mean_distance_mm=float(np.mean(np.linalg.norm(centers - mean, axis=1)) * 1e3),
        distinct_corners=len(corners),
        at_a_corner=at_corner,
    )
