"""Compare policies on held-out patients: the table behind ``rehab-gym compare``.

Every policy plays one session per patient on the same seed (common random numbers:
the patient's motor noise and the armband's draws are the same for every policy). Per
episode: the observed N_EMG/MVC, the ground-truth effort (mean squared activation,
``effort_truth``), tracking, radius, time outside the box, force and saturation. Against
the same patient's fixed circle and oracle on the same seed:

* ``effort_truth_regret`` = policy - oracle;
* ``gap_closed`` = (fixed - policy) / (fixed - oracle): 0 for no adaptation, 1 for the
  oracle's effort (:func:`gap_closed`); it is left out (``None``) for a patient whose
  oracle saves less than :data:`MIN_GAP_FRACTION` of the fixed circle's effort, where the
  ratio means nothing; the summary also gives the pooled ratio of the means over
  patients, (mean fixed - mean policy) / (mean fixed - mean oracle), which weighs each
  patient by the room adaptation has there;
* ``final_center_error_mm``: the distance of the final centre from the oracle's.

On ``RehabCircle-v1`` the oracle is the constant centre of least session effort found
on the environment's own sessions (:func:`rehab_gym.oracle.session_oracle`), a true bound
for every fixed centre; on ``RehabCircle-v0`` it is the least-effort steady circle of the
patient's effort map.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from rehab_gym.agents.evaluate import paired_differences, run_episode
from rehab_gym.agents.registry import make_policy, oracle_centers, session_oracle_table
from rehab_gym.physiology.patient import Patient
from rehab_gym.progress import progress

ENV_IDS = ("RehabCircle-v0", "RehabCircle-v1")
#: where the sessions run: this machine's processes, or Ray tasks
BACKENDS = ("local", "ray")
#: the least share of the fixed circle's effort the oracle must save for a patient's
#: ``gap_closed`` to be reported (efforts differ a hundredfold between patients, so the
#: threshold is relative)
MIN_GAP_FRACTION = 0.01
#: tracking RMS (mm) above which a session is not a guided therapy circle: 40 % of the
#: prescribed 0.05 m radius, and more than twice the worst tracking of any test patient
#: the device does guide (README, "One patient the device cannot guide")
UNGUIDED_TRACKING_MM = 20.0


def gap_closed(fixed: float, oracle: float, policy: float) -> float | None:
    """(fixed - policy) / (fixed - oracle), or ``None`` when the oracle saves less than
    :data:`MIN_GAP_FRACTION` of the fixed circle's effort."""
    gap = fixed - oracle
    return (fixed - policy) / gap if gap >= MIN_GAP_FRACTION * abs(fixed) else None


#: metrics shown in the table: (key, label, format)
TABLE_METRICS = (
    ("n_emg_mvc", "N_EMG/MVC", "{:.4f}"),
    ("effort_truth", "effort_truth", "{:.4f}"),
    ("effort_truth_regret", "regret", "{:+.4f}"),
    ("gap_closed", "gap_closed", "{:+.3f}"),
    ("final_center_error_mm", "centre err mm", "{:.1f}"),
    ("tracking_rmse_mm", "RMSE mm", "{:.2f}"),
    ("radius_m", "radius m", "{:.4f}"),
    ("time_outside_box_s", "outside s", "{:.2f}"),
    ("peak_force_n", "peak F N", "{:.2f}"),
    ("saturation_s", "sat s", "{:.2f}"),
    ("episode_return", "return", "{:.1f}"),
)


@dataclass
class Comparison:
    env_id: str
    episodes: list[dict[str, Any]]
    policies: list[str]
    patients: list[str]
    series: dict[tuple[str, str], dict[str, np.ndarray]]


def make_env(env_id: str, patient: Patient, env_kwargs: dict[str, Any]) -> Any:
    """The unwrapped environment ``env_id`` of one patient."""
    if env_id == "RehabCircle-v0":
        from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

        return RehabCircleEnv(patients=patient, **env_kwargs)
    if env_id == "RehabCircle-v1":
        from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

        return RehabCircleV1Env(patients=patient, **env_kwargs)
    raise ValueError(f"unknown environment {env_id!r}; choose from {', '.join(ENV_IDS)}")


def _one_session(args: tuple[str, Patient, str, Any, int, dict[str, Any]]):  # type: ignore[no-untyped-def]
    """One cell of the patient x policy grid: the session of policy ``name`` on one
    patient, in a fresh environment (each session starts from ``reset(seed)``, so the
    cell does not depend on which cells ran before it, or where)."""
    env_id, patient, name, oracle_center, seed, env_kwargs = args
    env = make_env(env_id, patient, env_kwargs)
    try:
        policy = make_policy(name, env, oracle_center)
        m, s = run_episode(env, policy, seed, name=getattr(policy, "name", name), series=True)
        return m, s, getattr(policy, "exploration_s", None)
    finally:
        env.close()


def _session_names(policies: list[str]) -> list[str]:
    """The sessions each patient needs: the policies, then the fixed circle and the oracle
    (the ends of ``gap_closed``) where they were not asked for."""
    return [*policies, *(n for n in ("fixed", "oracle") if n not in policies)]


def _patient_rows(
    patient: Patient, policies: list[str], oracle: dict[str, Any], runs: dict[str, Any]
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], dict[str, np.ndarray]]]:
    """The episode rows of one patient from its sessions ``runs`` (name -> cell result)."""
    oracle_center = oracle["center_m"]
    fixed, best = runs["fixed"][0].effort_truth, runs["oracle"][0].effort_truth
    rows, series = [], {}
    for name in policies:
        m, s, explored = runs[name]
        series[(m.policy, patient.patient_id)] = s
        d = m.to_dict()
        d["policy_spec"] = name
        d["exploration_s"] = explored  # when a method stopped exploring (None: never)
        d["effort_truth_regret"] = m.effort_truth - best
        d["gap_closed"] = gap_closed(fixed, best, m.effort_truth)
        d["fixed_effort_truth"], d["oracle_effort_truth"] = fixed, best
        d["final_center_error_mm"] = float(
            np.linalg.norm(np.asarray(m.final_center_m) - np.asarray(oracle_center)) * 1e3
        )
        d["oracle_center_m"] = list(oracle_center)
        d["oracle_effort_map"] = {
            "grid_axes_m": oracle.get("grid_axes_m"),
            "grid_effort": oracle.get("grid_effort"),
        }
        rows.append(d)
    return rows, series


def compare(
    patients: list[Patient],
    policies: list[str],
    *,
    env_id: str = "RehabCircle-v0",
    seed: int = 0,
    jobs: int = 1,
    oracle_cache: Path | None = None,
    env_kwargs: dict[str, Any] | None = None,
    backend: str = "local",
    address: str | None = None,
) -> Comparison:
    """Every policy on every patient, one session each, seed ``seed + patient index``.

    The sessions form a patient x policy grid, each cell independent
    (:func:`_one_session`). ``backend="local"`` runs the cells in ``jobs`` processes
    (in this process for ``jobs=1``); ``backend="ray"`` runs them as Ray tasks, on the
    cluster at ``address`` or, without one, on a local Ray of ``jobs`` CPUs bound to
    127.0.0.1 (:mod:`rehab_gym.distributed`). The results are the same either way."""
    if env_id not in ENV_IDS:
        raise ValueError(f"unknown environment {env_id!r}; choose from {', '.join(ENV_IDS)}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ValueError("an address is only for the ray backend")
    kwargs = env_kwargs or {}
    seeds = [seed + i for i in range(len(patients))]
    # the oracle is ground truth: the same with the sensors' faults on (its constant
    # centre reads no sensor, and the faults draw from a stream of their own)
    truth_kwargs = {k: v for k, v in kwargs.items() if k != "faults"}
    if env_id == "RehabCircle-v1":
        oracles = session_oracle_table(
            patients, seeds, oracle_cache, env_kwargs=truth_kwargs, jobs=jobs
        )
    else:
        oracles = oracle_centers(patients, oracle_cache, jobs=jobs)
    names = _session_names(policies)
    cells = [
        (env_id, p, name, oracles[p.patient_id]["center_m"], s, kwargs)
        for p, s in zip(patients, seeds, strict=True)
        for name in names
    ]
    with progress(len(cells), f"{env_id}: {len(policies)} policies", unit="session") as bar:
        if backend == "ray":
            from rehab_gym.distributed import ray_map

            done = ray_map(
                _one_session, cells, address=address, num_cpus=jobs, on_result=bar.advance
            )
        elif jobs > 1 and len(cells) > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                done = [bar.advance(r) for r in pool.map(_one_session, cells)]
        else:
            done = [bar.advance(_one_session(c)) for c in cells]
    episodes, series = [], {}
    for i, p in enumerate(patients):
        runs = dict(zip(names, done[i * len(names) : (i + 1) * len(names)], strict=True))
        rows, s = _patient_rows(p, policies, oracles[p.patient_id], runs)
        episodes += rows
        series.update(s)
    ran = list(dict.fromkeys(e["policy"] for e in episodes))
    return Comparison(env_id, episodes, ran, [p.patient_id for p in patients], series)


def unguided_patients(
    comp: Comparison, max_tracking_mm: float = UNGUIDED_TRACKING_MM
) -> list[dict[str, Any]]:
    """The patients the device did not guide under *any* policy: every session tracked
    worse than ``max_tracking_mm`` RMS. Their efforts are those of an arm fighting the
    robot, not of a therapy circle; they stay in the table and are named beside it.

    Per patient: its id, the best (least) tracking RMS of its sessions, the most
    torque-saturated seconds of them and the number of sessions."""
    out = []
    for patient in comp.patients:
        rows = [e for e in comp.episodes if e["patient"] == patient]
        if rows and all(r["tracking_rmse_mm"] > max_tracking_mm for r in rows):
            out.append({
                "patient": patient,
                "best_tracking_rmse_mm": float(min(r["tracking_rmse_mm"] for r in rows)),
                "max_saturation_s": float(max(r["saturation_s"] for r in rows)),
                "sessions": len(rows),
            })  # fmt: skip
    return out


def mean_ci95(values: list[float]) -> tuple[float, tuple[float, float]]:
    """Mean and 95 % t confidence interval over patients (NaN with fewer than two)."""
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return float("nan"), (float("nan"), float("nan"))
    mean = float(np.mean(v))
    if len(v) < 2:
        return mean, (float("nan"), float("nan"))
    half = float(stats.t.ppf(0.975, len(v) - 1) * np.std(v, ddof=1) / np.sqrt(len(v)))
    return mean, (mean - half, mean + half)


def summary(comp: Comparison, reference: str = "NestedPolynomialBaseline") -> list[dict[str, Any]]:
    """Per policy: mean and standard deviation over patients, ``gap_closed`` with its
    95 % CI, and paired differences against ``reference`` (when it was compared)."""
    out = []
    for name in comp.policies:
        rows = [e for e in comp.episodes if e["policy"] == name]
        entry: dict[str, Any] = {"policy": name, "n_patients": len(rows)}
        for key, _, _ in TABLE_METRICS:
            vals = np.array([r[key] for r in rows if r[key] is not None], dtype=float)
            entry[f"{key}_mean"] = float(np.mean(vals)) if len(vals) else float("nan")
            entry[f"{key}_sd"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        gaps = [r["gap_closed"] for r in rows if r["gap_closed"] is not None]
        mean, ci = mean_ci95(gaps)
        entry["gap_closed_mean"], entry["gap_closed_ci95"] = mean, list(ci)
        entry["gap_closed_n"] = len(gaps)
        pooled = float(np.mean([r["fixed_effort_truth"] - r["oracle_effort_truth"] for r in rows]))
        saved = float(np.mean([r["fixed_effort_truth"] - r["effort_truth"] for r in rows]))
        entry["gap_closed_pooled"] = saved / pooled if pooled > 0 else float("nan")
        entry["final_radius_m_mean"] = float(np.mean([r["final_radius_m"] for r in rows]))
        entry["failed_sessions"] = int(sum(bool(r["failed"]) for r in rows))
        if name != reference and any(e["policy"] == reference for e in comp.episodes):
            ref_rows = [e for e in comp.episodes if e["policy"] == reference]
            entry[f"paired_vs_{reference}"] = {}
            for key in ("effort_truth", "n_emg_mvc", "gap_closed", "radius_m", "episode_return"):
                d = paired_differences(rows, ref_rows, key)
                entry[f"paired_vs_{reference}"][key] = {
                    "mean": d.mean, "ci95": [d.ci_low, d.ci_high], "n": d.n,
                }  # fmt: skip
        out.append(entry)
    return out


def _finite(x: Any) -> Any:
    """JSON-ready: NaN and infinities become ``None``."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


def jsonable(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``None``."""
    return _finite(obj)
