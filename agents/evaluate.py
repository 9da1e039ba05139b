"""One evaluator for every policy: episodes on the same patients and seeds, and metrics.

A policy is anything with stable-baselines3's ``predict(obs, state, episode_start,
deterministic)``. :func:`run_episode` plays one session and returns its metrics;
:func:`paired_differences` compares two policies patient by patient.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class EpisodeMetrics:
    """Metrics of one session (units in the names)."""

    policy: str
    patient: str
    seed: int
    n_emg_mvc: float  # mean observed N_EMG, fraction of MVC (what the reward sees)
    effort_truth: float  # mean squared activation (ground truth, never observed)
    tracking_rmse_mm: float
    tracking_rmse_xyz_mm: tuple[float, float, float]
    radius_m: float  # mean commanded radius over the session
    final_radius_m: float
    final_center_m: tuple[float, float, float]
    time_outside_box_s: float
    peak_force_n: float
    saturation_s: float
    episode_return: float
    session_s: float
    failed: bool  # the session ended early: the physics failed
    #: why the session ended (``info["termination_reason"]``: ``"session_end"``, or why
    #: it failed; "" when a time limit cut it)
    termination_reason: str
    #: the sensors' faults over the session (``info["faults"]`` summed; None when off)
    faults: dict[str, int] | None = None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["final_center_m"] = list(self.final_center_m)
        d["tracking_rmse_xyz_mm"] = list(self.tracking_rmse_xyz_mm)
        return d


def run_episode(
    env: Any, policy: Any, seed: int, name: str | None = None, series: bool = False
) -> tuple[EpisodeMetrics, dict[str, np.ndarray]]:
    """Play one session of ``env`` (a ``RehabCircle`` env of either version, unwrapped or
    wrapped) with ``policy`` from ``seed``."""
    obs, info = env.reset(seed=seed)
    state, start = None, np.array([True])
    done = False
    rows: dict[str, list[Any]] = {k: [] for k in (
        "time", "effort_truth", "n_emg", "tracking", "radius", "outside", "force", "sat",
        "reward", "center", "tracking_xyz")}  # fmt: skip
    dt = env.unwrapped.decision_s
    faults: dict[str, int] | None = None
    while not done:
        action, state = policy.predict(obs, state, start, deterministic=True)
        start = np.array([False])
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        rows["time"].append(info["session_time_s"])
        rows["effort_truth"].append(info["effort_truth"])
        rows["n_emg"].append(info["n_emg_mvc"])
        rows["tracking"].append(info["tracking_rmse_mm"])
        rows["radius"].append(info["radius_m"])
        rows["outside"].append(info["outside_box_fraction"])
        rows["force"].append(info["peak_force_n"])
        rows["sat"].append(info["saturation_fraction"])
        rows["reward"].append(reward)
        rows["center"].append(info["center_m"])
        rows["tracking_xyz"].append(info["tracking_rmse_xyz_mm"])
        if "faults" in info:
            faults = faults or {}
            for k, v in info["faults"].items():
                faults[k] = faults.get(k, 0) + int(v)
    a = {k: np.asarray(v) for k, v in rows.items()}
    metrics = EpisodeMetrics(
        policy=name or getattr(policy, "name", type(policy).__name__),
        patient=str(info["patient"]),
        seed=seed,
        n_emg_mvc=float(np.mean(a["n_emg"])),
        effort_truth=float(np.mean(a["effort_truth"])),
        tracking_rmse_mm=float(np.sqrt(np.mean(a["tracking"] ** 2))),
        tracking_rmse_xyz_mm=tuple(
            float(v) for v in np.sqrt(np.mean(a["tracking_xyz"] ** 2, axis=0))
        ),  # type: ignore[arg-type]
        radius_m=float(np.mean(a["radius"])),
        final_radius_m=float(a["radius"][-1]),
        final_center_m=tuple(float(v) for v in a["center"][-1]),  # type: ignore[arg-type]
        time_outside_box_s=float(np.sum(a["outside"]) * dt),
        peak_force_n=float(np.max(a["force"])),
        saturation_s=float(np.sum(a["sat"]) * dt),
        episode_return=float(np.sum(a["reward"])),
        session_s=float(a["time"][-1]),
        failed=bool(info.get("failed", False)),
        termination_reason=str(info.get("termination_reason", "")),
        faults=faults,
    )
    return metrics, (a if series else {})


@dataclass(frozen=True)
class PairedDifference:
    """Mean of ``policy - reference`` over patients, with a 95 % t confidence interval."""

    metric: str
    mean: float
    ci_low: float
    ci_high: float
    n: int


def paired_differences(
    results: list[dict[str, Any]], reference: list[dict[str, Any]], metric: str
) -> PairedDifference:
    """Patient-by-patient differences of episode rows (matched on patient and seed)."""
    ref = {(m["patient"], m["seed"]): m[metric] for m in reference}
    diffs = np.array(
        [
            m[metric] - ref[(m["patient"], m["seed"])]
            for m in results
            if ref.get((m["patient"], m["seed"])) is not None and m[metric] is not None
        ],
        dtype=float,
    )
    n = len(diffs)
    mean = float(np.mean(diffs)) if n else float("nan")
    if n > 1:
        half = float(stats.t.ppf(0.975, n - 1) * np.std(diffs, ddof=1) / np.sqrt(n))
    else:
        half = float("nan")
    return PairedDifference(metric, mean, mean - half, mean + half, n)
