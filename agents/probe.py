"""Probe, predict, verify: a learned identification of the patient's circle (``--policies probe``).

The hand-written adaptive policies (BO, ESC, the dwell design) learn each patient from
scratch within the session, and the population centre learns nothing about the
patient. This policy sits between them: what it knows about the population it learned
beforehand from the ``train`` patients, and it uses the first seconds of the session
to find out which of them this patient resembles.

1. **Probe**: travel to the population centre (``PopulationCircle``'s) and dwell there
   for ``probe_s``. Around the prescribed circle the hand passes through a ring of
   positions, so how each EMG channel changes with the tip position shows the local
   slope of the patient's effort. The features are, for each of the 8 channels and
   N_EMG, a least-squares fit of ``log(EMG)`` to ``1 + tip position`` over the probe's
   decisions (the level and the three slopes: 36 numbers; :func:`probe_features`).
2. **Predict**: a kernel ridge regression (or a linear one), fitted on the ``train``
   patients (:func:`fit_probe_model`), maps the features to the patient's whole ground-truth
   effort map (the logarithm of the effort at each of the centre region's grid points;
   the maps of ``rehab-gym population``). The ``candidates`` grid points of least
   predicted effort, at least ``min_spacing_m`` apart, are the centres to try.
3. **Verify**: dwell on each candidate (``dwell_s``) and hold, for the rest of the
   session, the candidate of least measured N_EMG, unless the population centre's probe
   measured clearly less (by ``margin``). A prediction that is wrong for this patient
   so costs one dwell, not the session.

The model is a JSON file (by default the committed ``rehab_gym/data/probe_v1.json``,
written by ``rehab-gym probe-fit``), tied to the simulator's physics by its hash. Only
observed quantities are used in the session: the tip position, the EMG channels and
N_EMG from the observation. The ground truth enters only the fit, on train patients.
This is an addition beside the paper's method, not part of it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import rehab_gym
from rehab_gym.agents.compare import MIN_GAP_FRACTION
from rehab_gym.agents.dwelling import DwellEpisode, DwellingPolicy
from rehab_gym.agents.episodes import N_EMG, TIP, TIP_SCALE

#: the committed model (``rehab-gym probe-fit`` writes it)
PROBE_MODEL_FILE = Path(rehab_gym.__file__).resolve().parent / "data" / "probe_v1.json"
#: observation entries of the 8 filtered EMG channels (v0 and v1 alike)
CHANNELS = slice(12, 20)
#: decisions of the probe left out of the fit: the travel's start, while the circle
#: and the EMG filter settle
SKIP_DECISIONS = 5
#: the floor under EMG before its logarithm (fraction of MVC)
EMG_FLOOR = 1e-4
#: features per probe: (8 channels + N_EMG) x (level + 3 slopes)
N_FEATURES = 36


def probe_features(rows: Any) -> NDArray[np.float64]:
    """The 36 features of a probe's observation rows (the reset's, then one per step).

    Each decision pairs the tip position at the start of an interval (the previous row)
    with the EMG averaged over it (the row that ends it). For each channel and N_EMG,
    ``log(max(EMG, EMG_FLOOR))`` is fitted by least squares to ``1 + (tip - mean tip)``
    over the decisions after the first :data:`SKIP_DECISIONS`. The features are the 9
    levels (channels 0-7, then N_EMG), then the slopes per 10 mm along x of the 9, along
    y, along z.
    """
    r = np.asarray(rows, dtype=float)
    if r.ndim != 2 or len(r) < SKIP_DECISIONS + 6:
        raise ValueError(
            f"a probe needs at least {SKIP_DECISIONS + 6} observation rows, got {len(r)}"
        )
    tip = r[:-1, TIP][SKIP_DECISIONS:] * TIP_SCALE
    emg = np.c_[r[1:, CHANNELS], r[1:, N_EMG]][SKIP_DECISIONS:]
    design = np.c_[np.ones(len(tip)), tip - tip.mean(axis=0)]
    coef, *_ = np.linalg.lstsq(design, np.log(np.maximum(emg, EMG_FLOOR)), rcond=None)
    return np.r_[coef[0], coef[1:].ravel() * 0.01]


#: the regressions :func:`fit_probe_model` offers
MODEL_KINDS = ("ridge", "kernel")


def fit_probe_model(
    features: dict[str, list[NDArray[np.float64]]],
    maps: dict[str, NDArray[np.float64]],
    grid: NDArray[np.float64],
    alpha: float,
    kind: str = "ridge",
    gamma: float = 0.3,
) -> dict[str, Any]:
    """The regression from probe features to log effort maps, on standardised features.

    Args:
        features: per patient, the features of one or more probes (seeds).
        maps: per patient, the ground-truth effort at each grid point (flat).
        grid: the grid points (n, 3), m, in the maps' order.
        alpha: the penalty.
        kind: ``"ridge"``, a linear map (its weights are the model); or ``"kernel"``,
            kernel ridge regression with the Gaussian kernel
            ``exp(-gamma * |z - z'|^2 / N_FEATURES)`` (scikit-learn's ``KernelRidge``),
            whose model is its training set: the standardised features of every probe,
            the patient each is of, and the patients' log maps. Either predicts the
            train patients' mean log map for a probe unlike any of theirs.
        gamma: the kernel's width, per standardised feature (``"kernel"`` only).

    Returns the model's arrays as lists (the JSON file's ``model`` entry).
    """
    if not features:
        raise ValueError("fit_probe_model needs at least one patient's probes")
    if not alpha > 0:
        raise ValueError(f"alpha must be > 0, got {alpha}")
    if kind not in MODEL_KINDS:
        raise ValueError(f"kind must be one of {', '.join(MODEL_KINDS)}, got {kind!r}")
    if kind == "kernel" and not gamma > 0:
        raise ValueError(f"gamma must be > 0, got {gamma}")
    ids = sorted(features)
    x = np.concatenate([np.asarray(features[p], dtype=float) for p in ids])
    log_maps = np.array([np.log(np.asarray(maps[p], dtype=float)) for p in ids])
    if log_maps.shape[1] != len(grid):
        raise ValueError(f"the maps have {log_maps.shape[1]} points, the grid {len(grid)}")
    of = np.concatenate([[i] * len(features[p]) for i, p in enumerate(ids)]).astype(int)
    y = log_maps[of]
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    z = (x - mean) / scale
    y_mean = y.mean(axis=0)
    common = {
        "kind": kind,
        "feature_mean": mean.tolist(),
        "feature_scale": scale.tolist(),
        "log_effort_mean": y_mean.tolist(),
        "grid_m": np.asarray(grid, dtype=float).tolist(),
        "alpha": float(alpha),
    }
    if kind == "kernel":
        return {
            **common,
            "gamma": float(gamma),
            "train_features": z.tolist(),
            "train_patient": of.tolist(),
            "train_log_effort": log_maps.tolist(),
        }
    weights = np.linalg.solve(z.T @ z + alpha * np.eye(z.shape[1]), z.T @ (y - y_mean))
    return {**common, "weights": weights.tolist()}


def probe_predictor(model: dict[str, Any]) -> Callable[[Any], NDArray[np.float64]]:
    """The function from one probe's features to the predicted log effort at each grid
    point of ``model`` (a kernel model is fitted once, here, from its training set)."""
    mean = np.asarray(model["feature_mean"], dtype=float)
    scale = np.asarray(model["feature_scale"], dtype=float)
    y_mean = np.asarray(model["log_effort_mean"], dtype=float)
    kind = model.get("kind", "ridge")  # models written before kernels were offered
    if kind == "ridge":
        weights = np.asarray(model["weights"], dtype=float)
        return lambda f: np.asarray(
            ((np.asarray(f, dtype=float) - mean) / scale) @ weights + y_mean
        )
    if kind != "kernel":
        choices = ", ".join(MODEL_KINDS)
        raise ValueError(f"unknown probe model kind {kind!r}; choose from {choices}")
    from sklearn.kernel_ridge import KernelRidge

    z = np.asarray(model["train_features"], dtype=float)
    y = np.asarray(model["train_log_effort"], dtype=float)[np.asarray(model["train_patient"])]
    fit = KernelRidge(
        alpha=float(model["alpha"]), kernel="rbf", gamma=float(model["gamma"]) / z.shape[1]
    ).fit(z, y - y_mean)

    def predict(f: Any) -> NDArray[np.float64]:
        zf = ((np.asarray(f, dtype=float) - mean) / scale).reshape(1, -1)
        return np.asarray(fit.predict(zf)[0] + y_mean)

    return predict


def predict_log_effort(model: dict[str, Any], features: Any) -> NDArray[np.float64]:
    """The predicted log effort at each grid point of ``model`` for one probe (for many,
    :func:`probe_predictor` fits a kernel model once)."""
    return probe_predictor(model)(features)


def load_probe_model(path: Path | None = None) -> dict[str, Any]:
    """The probe model's JSON (the committed one unless ``path`` names another)."""
    path = PROBE_MODEL_FILE if path is None else Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(
            f"no probe model at {path}; `rehab-gym probe-fit` writes one"
        ) from None
    if "model" not in data or "population_center_m" not in data:
        raise ValueError(f"{path} is not a probe model (no 'model' or 'population_center_m')")
    return data


class ProbeAndVerify(DwellingPolicy):
    """Probe at the population centre, predict the patient's map, verify the best
    candidates (the module docstring).

    Args:
        env_or_map: the environment or its action map.
        model: the probe model's JSON (:func:`load_probe_model`; default the committed).
        probe_s: seconds of the probe's dwell (default: the model's, what it was fitted on).
        candidates: predicted centres to verify.
        min_spacing_m: least distance between two candidates, and from the population
            centre.
        settle_s, dwell_s: the dwell cycle's (:class:`DwellingPolicy`) for the candidates.
        verify: dwell on the candidates; without, hold the first candidate after the probe.
        margin: how much less N_EMG (a share of the best candidate's) the probe must have
            measured for the policy to go back to the population centre. A 2 s dwell's
            N_EMG is noisy, and the prediction is right more often than a small measured
            difference: 0.05 was chosen on the train patients (each played with a model
            fitted without it) and the validation patients (README).
        min_gain: if above 0, the least share of effort a candidate must be predicted to
            save against the population centre's predicted effort to be tried (with 0,
            the default, the best predicted centre apart from the population centre is
            tried whatever its prediction).
    """

    name = "ProbeAndVerify"

    def __init__(
        self,
        env_or_map: Any,
        model: dict[str, Any] | None = None,
        probe_s: float | None = None,
        candidates: int = 1,
        min_spacing_m: float = 0.01,
        settle_s: float = 0.3,
        dwell_s: float = 2.0,
        verify: bool = True,
        margin: float = 0.05,
        min_gain: float = 0.0,
    ) -> None:
        super().__init__(env_or_map, settle_s=settle_s, dwell_s=dwell_s)
        self.model = load_probe_model() if model is None else model
        self.probe_s = float(self.model["probe_s"] if probe_s is None else probe_s)
        if self.probe_s != float(self.model["probe_s"]):
            raise ValueError(
                f"the model was fitted on {self.model['probe_s']} s probes; "
                f"probe_s={probe_s} would give it other features"
            )
        fitted = self.model.get("decision_s")
        if fitted is not None and abs(float(fitted) - self.action_map.decision_s) > 1e-9:
            raise ValueError(
                f"the model was fitted on {fitted} s decisions; this env decides every "
                f"{self.action_map.decision_s} s, which gives its probe other features"
            )
        if candidates < 0:
            raise ValueError(f"candidates must be >= 0, got {candidates}")
        self.candidates = int(candidates)
        self.verify = bool(verify)
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.margin = float(margin)
        if not min_gain >= 0:
            raise ValueError(f"min_gain must be >= 0, got {min_gain}")
        self.min_gain = float(min_gain)
        self.min_spacing_m = float(min_spacing_m)
        self.population = self.action_map.project(
            np.asarray(self.model["population_center_m"], dtype=float)
        )
        self._predict = probe_predictor(self.model["model"]) if self.candidates else None
        grid = np.asarray(self.model["model"]["grid_m"], dtype=float)
        # the grid's points as the env can command them (the region may differ in a bit)
        self._grid = np.array([self.action_map.project(g) for g in grid])
        # the grid point that stands for the population centre in a prediction
        self._population_point = int(
            np.argmin(np.linalg.norm(self._grid - self.population, axis=1))
        )

    def first_center(self, ep: DwellEpisode) -> NDArray[np.float64]:
        return self.population

    def act(self, ep: DwellEpisode, row: NDArray[np.float64], t: float) -> NDArray[np.float32]:
        if not ep.dwells:  # the probe: every row until its dwell ends
            ep.extra.setdefault("rows", []).append(np.array(row, dtype=float))
        return super().act(ep, row, t)

    def dwell_length(self, ep: DwellEpisode) -> float:
        """The probe dwells ``probe_s``, each candidate ``dwell_s``."""
        return self.probe_s if not ep.dwells else self.dwell_s

    def predicted(self, rows: Any) -> NDArray[np.float64]:
        """The candidate centres (k, 3) a probe's rows give, best predicted first."""
        assert self._predict is not None, "a policy without candidates predicts nothing"
        score = self._predict(probe_features(rows))
        # with min_gain, a candidate must be predicted below the population centre's grid
        # point by log(1 + min_gain); without, any candidate is tried
        bar = score[self._population_point] - np.log1p(self.min_gain) if self.min_gain else np.inf
        chosen: list[NDArray[np.float64]] = []
        for i in np.argsort(score, kind="stable"):
            if score[i] > bar:
                break  # predicted to save less than min_gain: not worth the move
            c = self._grid[i]
            near = [self.population, *chosen]
            if all(np.linalg.norm(c - q) >= self.min_spacing_m - 1e-12 for q in near):
                chosen.append(c)
            if len(chosen) == self.candidates:
                break
        return np.array(chosen).reshape(-1, 3)

    def next_center(self, ep: DwellEpisode, t: float) -> NDArray[np.float64] | None:
        if len(ep.dwells) == 1:
            found = list(self.predicted(ep.extra["rows"])) if self.candidates else []
            ep.extra["predicted"] = found
            ep.extra["queue"] = list(found) if self.verify else []
        queue = ep.extra["queue"]
        return queue.pop(0) if queue else None

    def final_center(self, ep: DwellEpisode) -> NDArray[np.float64]:
        if not self.verify and ep.extra["predicted"]:
            return np.asarray(ep.extra["predicted"][0], dtype=float)
        probe, *tried = ep.dwells
        if not tried:
            return np.asarray(probe.center, dtype=float)
        best = min(tried, key=lambda d: d.n_emg)
        # the population centre only if it measured clearly less than the best candidate
        back = probe.n_emg * (1.0 + self.margin) < best.n_emg
        return np.asarray(probe.center if back else best.center, dtype=float)


def probe_rows(env: Any, policy: ProbeAndVerify, seed: int) -> list[NDArray[np.float64]]:
    """The observation rows of one session's probe (reset with ``seed``, played by
    ``policy`` until the probe's dwell ends): what the policy's features are made of."""
    obs, _ = env.reset(seed=seed)
    while True:
        action, _ = policy.predict(obs)
        ep = policy.last_episode
        assert ep is not None
        if ep.dwells:
            return list(ep.extra["rows"])
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            raise ValueError(f"the session ended before the {policy.probe_s} s probe did")


def skeleton_model(
    population_center: Any, probe_s: float, grid: Any, decision_s: float | None = None
) -> dict[str, Any]:
    """A model without a fit: enough to play the probe (for :func:`probe_rows`)."""
    return {
        "probe_s": float(probe_s),
        "decision_s": None if decision_s is None else float(decision_s),
        "population_center_m": [float(v) for v in population_center],
        "model": {"grid_m": np.asarray(grid, dtype=float).tolist()},
    }


def leave_one_out(
    features: dict[str, list[NDArray[np.float64]]],
    maps: dict[str, NDArray[np.float64]],
    grid: NDArray[np.float64],
    alpha: float,
    kind: str = "ridge",
    gamma: float = 0.3,
) -> dict[str, float]:
    """A leave-one-patient-out check of the fit: for each patient, the model fitted on
    the others predicts its map from each of its probes, and the share of its map's gap
    (the grid point nearest the origin to its least effort) closed by the best predicted
    point is recorded; beside it, the same share for the others' population centre. A
    patient whose map saves less than ``compare``'s :data:`MIN_GAP_FRACTION` of the
    origin's effort is left out, as ``compare`` leaves out its ``gap_closed``."""
    ids = sorted(features)
    origin = int(np.argmin(np.linalg.norm(np.asarray(grid), axis=1)))
    closed, population = [], []
    for pid in ids:
        others = [q for q in ids if q != pid]
        predict = probe_predictor(
            fit_probe_model({q: features[q] for q in others}, maps, grid, alpha, kind, gamma)
        )
        pop = int(np.argmin(np.mean([maps[q] for q in others], axis=0)))
        effort = np.asarray(maps[pid], dtype=float)
        gap = effort[origin] - effort.min()
        if not gap >= MIN_GAP_FRACTION * effort[origin]:
            continue  # next to nothing to close: compare leaves such a patient out too
        for x in features[pid]:
            best = int(np.argmin(predict(x)))
            closed.append((effort[origin] - effort[best]) / gap)
        population.append((effort[origin] - effort[pop]) / gap)
    return {
        "gap_closed_mean": float(np.mean(closed)),
        "gap_closed_median": float(np.median(closed)),
        "population_mean": float(np.mean(population)),
        "population_median": float(np.median(population)),
        "patients": len(population),
    }


def _held_out_session(args: tuple[Any, ...]) -> tuple[float, float, float]:
    """One train patient's sessions for :func:`leave_one_out_sessions`: the fixed
    circle's, the population centre's and the probe policy's (its model fitted without
    the patient) ground-truth session effort."""
    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.policies import FixedCircle, PopulationCircle
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    patient, seed, model, kwargs = args
    env = RehabCircleV1Env(patients=patient)
    try:
        policies = (FixedCircle(env), PopulationCircle(env, model["population_center_m"]),
                    ProbeAndVerify(env, model=model, **kwargs))  # fmt: skip
        return tuple(run_episode(env, p, seed)[0].effort_truth for p in policies)  # type: ignore[return-value]
    finally:
        env.close()


def leave_one_out_sessions(
    patients: list[Any],
    features: dict[str, list[NDArray[np.float64]]],
    maps: dict[str, NDArray[np.float64]],
    grid: NDArray[np.float64],
    skeleton: dict[str, Any],
    fit: dict[str, Any],
    oracle_cache: Path | None,
    jobs: int = 1,
    policy_kwargs: dict[str, Any] | None = None,
) -> dict[str, float]:
    """The leave-one-patient-out check played out: each train patient's 60 s session
    (seed: its index, as ``compare`` seeds them) played by :class:`ProbeAndVerify` with a
    model fitted on the others' probes (``fit``: :func:`fit_probe_model`'s arguments),
    scored as ``compare`` scores it (``gap_closed`` against the fixed circle's session
    and the patient's session oracle). Beside it, the population centre's (fitted on all
    the train patients, the held-out one among them: it is favoured)."""
    from concurrent.futures import ProcessPoolExecutor

    from scipy.stats import trim_mean

    from rehab_gym.agents.compare import gap_closed
    from rehab_gym.agents.registry import session_oracle_table

    seeds = list(range(len(patients)))
    oracles = session_oracle_table(patients, seeds, oracle_cache, jobs=jobs)
    cells = []
    for p, seed in zip(patients, seeds, strict=True):
        others = {q: f for q, f in features.items() if q != p.patient_id}
        model = {**skeleton, "model": fit_probe_model(others, maps, grid, **fit)}
        cells.append((p, seed, model, dict(policy_kwargs or {})))
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            done = list(pool.map(_held_out_session, cells))
    else:
        done = [_held_out_session(c) for c in cells]
    probe, population = [], []
    for p, (fixed, pop, played) in zip(patients, done, strict=True):
        best = oracles[p.patient_id]["effort_truth"]
        g = gap_closed(fixed, best, played)
        if g is not None:
            probe.append(g)
            population.append(gap_closed(fixed, best, pop))
    return {
        "gap_closed_mean": float(np.mean(probe)),
        "gap_closed_median": float(np.median(probe)),
        "gap_closed_iqm": float(trim_mean(probe, 0.25)),
        "population_mean": float(np.mean(population)),
        "population_median": float(np.median(population)),
        "population_iqm": float(trim_mean(population, 0.25)),
        "beats_population": float(np.mean(np.greater(probe, population))),
        "patients": len(probe),
    }
