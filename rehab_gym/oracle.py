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


# -- the oracle of RehabCircle-v1: searched on the environment's own sessions ----------

#: the grid the session oracle's search starts from and whose step it checks (x, y, z):
#: for r = 0.05 m, 10 mm in x, 16.25 mm in y, 8.75 mm in z
SESSION_ORACLE_GRID = (5, 9, 5)
ArrayLikeCenter = tuple[float, float, float] | Array


@dataclass(frozen=True)
class SessionOracle:
    """The least-effort constant centre of a ``RehabCircle-v1`` session.

    Attributes:
        patient_id: whose.
        center: the centre (x, y, z), m, a policy holding it from the first decision.
        effort_truth: the session's mean ground-truth effort (mean squared activation).
        n_emg_mvc: the session's mean observed N_EMG / MVC.
        evaluations: sessions the search ran.
        seed: the sessions' seed (common random numbers: the same noise for every centre).
        grid_step: the grid step (m, per axis) within which no centre is better.
    """

    patient_id: str
    center: tuple[float, float, float]
    effort_truth: float
    n_emg_mvc: float
    evaluations: int
    seed: int
    grid_step: tuple[float, float, float]


def session_effort(env: object, center: ArrayLikeCenter, seed: int) -> tuple[float, float]:
    """Mean ground-truth effort and observed N_EMG/MVC of a session of ``env`` (a
    ``RehabCircle-v1``) whose policy asks for ``center`` from the first decision."""
    action = env.action_map.circle_to_action(center)  # type: ignore[attr-defined]
    env.reset(seed=seed)  # type: ignore[attr-defined]
    truth, n_emg, n = 0.0, 0.0, 0
    while True:
        _, _, terminated, truncated, info = env.step(action)  # type: ignore[attr-defined]
        if info["failed"]:
            raise RuntimeError(
                f"the oracle's session at {center} failed: {info['termination_reason']}"
            )
        truth += info["effort_truth"]
        n_emg += info["n_emg_mvc"]
        n += 1
        if terminated or truncated:
            return truth / n, n_emg / n


def session_oracle(
    patient: Patient,
    *,
    seed: int = 0,
    start: ArrayLikeCenter | None = None,
    levels: int = 3,
    env_kwargs: dict[str, object] | None = None,
) -> SessionOracle:
    """The centre of least session effort, by a compass search on ``RehabCircle-v1``
    sessions of ``patient`` with ``seed`` (the ground truth of the comparison itself).

    The search starts at ``start`` (default: the least-effort point of the patient's
    :data:`SESSION_ORACLE_GRID` effort map) with one grid step per axis, halves the
    step ``levels - 1`` times, and ends when no centre one grid step away on any axis is
    better; if one is, the search restarts from the best of them. It restarts at most 20
    times: within that the oracle is never beaten by its grid neighbours, and after the
    20th restart it returns that restart's centre unrefined (a landscape built to need
    32 restarts shows it, ``tests/test_mutation_oracle.py``). The restarts are not
    recorded, so whether a committed oracle reached the cap is not known: they took 10
    to 43 sessions each, and 20 restarts need at least 40.
    """
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    env = RehabCircleV1Env(patients=patient, **(env_kwargs or {}))  # type: ignore[arg-type]
    region = env.action_map.region
    span = region.hi - region.lo
    grid_step = span / (np.array(SESSION_ORACLE_GRID) - 1)
    if start is None:
        emap = effort_map(
            patient, radius=env.prescribed_radius, omega=env.omega, grid=SESSION_ORACLE_GRID,
            refine_levels=0, seed=seed,
        )  # fmt: skip
        start = emap.oracle.center
    seen: dict[tuple[float, ...], tuple[float, float]] = {}

    def cost(c: Array) -> float:
        key = tuple(round(float(v), 9) for v in c)
        if key not in seen:
            seen[key] = session_effort(env, np.array(key), seed)
        return seen[key][0]

    def neighbours(c: Array, step: Array) -> list[Array]:
        out = []
        for axis in range(3):
            for sign in (-1.0, 1.0):
                cand = c.copy()
                cand[axis] = np.clip(
                    cand[axis] + sign * step[axis], region.lo[axis], region.hi[axis]
                )
                if not np.allclose(cand, c):
                    out.append(cand)
        return out

    best = np.clip(np.asarray(start, dtype=float), region.lo, region.hi)
    for _ in range(20):  # restarts; each ends at a point no grid neighbour beats
        step = grid_step.copy()
        for _ in range(levels):
            improved = True
            while improved:
                improved = False
                for cand in neighbours(best, step):
                    if cost(cand) < cost(best):
                        best, improved = cand, True
            step = step / 2
        better = [c for c in neighbours(best, grid_step) if cost(c) < cost(best)]
        if not better:
            break
        best = min(better, key=cost)
    env.close()
    key = tuple(round(float(v), 9) for v in best)
    truth, n_emg = seen[key]
    return SessionOracle(
        patient.patient_id,
        key,
        truth,
        n_emg,
        len(seen),
        seed,  # type: ignore[arg-type]
        tuple(float(v) for v in grid_step),  # type: ignore[arg-type]
    )


def _session_oracle_of(args: tuple[Patient, dict[str, object]]) -> SessionOracle:
    patient, kwargs = args
    return session_oracle(patient, **kwargs)  # type: ignore[arg-type]


def session_oracles(
    patients: list[Patient],
    seeds: list[int],
    jobs: int = 1,
    starts: list[ArrayLikeCenter] | None = None,
    **kwargs: object,
) -> list[SessionOracle]:
    """:func:`session_oracle` of several patients (one seed, and optionally one start,
    each), in ``jobs`` processes (the same results)."""
    starts_ = starts if starts is not None else [None] * len(patients)
    work = [
        (p, {**kwargs, "seed": s, "start": st})
        for p, s, st in zip(patients, seeds, starts_, strict=True)
    ]
    if jobs <= 1 or len(work) <= 1:
        return [_session_oracle_of(w) for w in work]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_session_oracle_of, work))


# -- the population's best single centre ---------------------------------------------


@dataclass(frozen=True)
class PopulationCenter:
    """The centre of least mean ground-truth effort over a set of patients' effort maps.

    Attributes:
        center: the centre (x, y, z), m: a point of the maps' common grid.
        mean_effort: the mean effort there; ``origin_effort``: at the grid point nearest
            the origin.
        patients: whose maps were averaged.
    """

    center: tuple[float, float, float]
    mean_effort: float
    origin_effort: float
    patients: tuple[str, ...]


def population_center(
    axes: list[Array] | tuple[Array, ...], efforts: list[Array], patients: list[str]
) -> PopulationCenter:
    """The grid point of least mean effort over ``efforts`` (one map per patient, all on
    the grid ``axes``)."""
    stack = np.asarray(efforts, dtype=float)
    if stack.ndim != 4 or stack.shape[0] == 0:
        raise ValueError("population_center needs at least one effort map (nx, ny, nz)")
    mean = stack.mean(axis=0)
    i, j, k = np.unravel_index(int(np.argmin(mean)), mean.shape)
    o = tuple(int(np.argmin(np.abs(np.asarray(a)))) for a in axes)
    center = (float(axes[0][i]), float(axes[1][j]), float(axes[2][k]))
    return PopulationCenter(center, float(mean[i, j, k]), float(mean[o]), tuple(patients))
