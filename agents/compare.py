"""Compare policies on held-out patients: the table behind ``rehab-gym compare``."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rehab_gym.agents.evaluate import EpisodeMetrics, paired_differences, run_episode
from rehab_gym.agents.registry import make_policy, oracle_centers
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.physiology.patient import Patient

#: metrics shown in the table: (attribute, label, format)
TABLE_METRICS = (
    ("effort_n_emg_mvc", "N_EMG (MVC)", "{:.4f}"),
    ("effort_truth", "effort truth", "{:.4f}"),
    ("effort_regret", "regret", "{:+.4f}"),
    ("tracking_rmse_mm", "RMSE mm", "{:.2f}"),
    ("radius_m", "radius m", "{:.4f}"),
    ("time_outside_box_s", "outside s", "{:.2f}"),
    ("peak_force_n", "peak F N", "{:.2f}"),
    ("saturation_s", "sat s", "{:.2f}"),
    ("episode_return", "return", "{:.1f}"),
)


@dataclass
class Comparison:
    episodes: list[dict[str, Any]]
    policies: list[str]
    patients: list[str]
    series: dict[tuple[str, str], dict[str, np.ndarray]]


def _one_patient(args: tuple[Patient, list[str], dict[str, Any], int, dict[str, Any]]):  # type: ignore[no-untyped-def]
    patient, policies, oracle, seed, env_kwargs = args
    env = RehabCircleEnv(patients=patient, **env_kwargs)
    rows, series = [], {}
    oracle_metrics: EpisodeMetrics | None = None
    results: list[tuple[str, EpisodeMetrics]] = []
    for name in policies:
        policy = make_policy(name, env.action_map, oracle["center_m"])
        m, s = run_episode(env, policy, seed, name=getattr(policy, "name", name), series=True)
        results.append((name, m))
        series[(m.policy, patient.patient_id)] = s
        if name == "oracle":
            oracle_metrics = m
    if oracle_metrics is None:  # the regret needs the oracle's session on the same seed
        policy = make_policy("oracle", env.action_map, oracle["center_m"])
        oracle_metrics, _ = run_episode(env, policy, seed, name="Oracle")
    for _, m in results:
        d = m.to_dict()
        d["effort_regret"] = m.effort_truth - oracle_metrics.effort_truth
        d["oracle_center_m"] = oracle["center_m"]
        d["oracle_effort_map"] = {
            "grid_axes_m": oracle.get("grid_axes_m"),
            "grid_effort": oracle.get("grid_effort"),
        }
        rows.append(d)
    env.close()
    return rows, series


def compare(
    patients: list[Patient],
    policies: list[str],
    *,
    seed: int = 0,
    jobs: int = 1,
    oracle_cache: Path | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> Comparison:
    """Every policy on every patient, one session each, seed ``seed + patient index``."""
    oracles = oracle_centers(patients, oracle_cache, jobs=jobs)
    kwargs = env_kwargs or {}
    work = [(p, policies, oracles[p.patient_id], seed + i, kwargs) for i, p in enumerate(patients)]
    if jobs > 1 and len(work) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            out = list(pool.map(_one_patient, work))
    else:
        out = [_one_patient(w) for w in work]
    episodes = [row for rows, _ in out for row in rows]
    series = {k: v for _, s in out for k, v in s.items()}
    names = list(dict.fromkeys(e["policy"] for e in episodes))
    return Comparison(episodes, names, [p.patient_id for p in patients], series)


def summary(comp: Comparison, reference: str = "NestedPolynomialBaseline") -> list[dict[str, Any]]:
    """Per policy: mean and standard deviation over patients, and paired differences."""
    out = []
    for name in comp.policies:
        rows = [e for e in comp.episodes if e["policy"] == name]
        entry: dict[str, Any] = {"policy": name, "n_patients": len(rows)}
        for key, _, _ in TABLE_METRICS:
            vals = np.array([r[key] for r in rows], dtype=float)
            entry[f"{key}_mean"] = float(np.mean(vals))
            entry[f"{key}_sd"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
        entry["final_radius_m_mean"] = float(np.mean([r["final_radius_m"] for r in rows]))
        if name != reference and any(e["policy"] == reference for e in comp.episodes):
            entry["paired_vs_baseline"] = {}
            for key in (
                "effort_truth",
                "effort_n_emg_mvc",
                "effort_regret",
                "radius_m",
                "episode_return",
            ):
                ref_rows = [e for e in comp.episodes if e["policy"] == reference]
                d = paired_differences(rows, ref_rows, key)
                entry["paired_vs_baseline"][key] = {
                    "mean": d.mean,
                    "ci95_low": d.ci_low,
                    "ci95_high": d.ci_high,
                    "n": d.n,
                }
        out.append(entry)
    return out
