"""Trained agents over seeds: ``gap_closed`` aggregated with rliable (Agarwal et al. 2021).

A comparison (:mod:`rehab_gym.agents.compare`) scores each policy on each patient. A
trained agent is one policy per training seed; :func:`seed_groups` gathers the models of
one configuration, ``ALGO:.../seed_<s>/...`` (``rehab-gym train --seeds`` writes them so),
into one *method* whose runs are its seeds. The methods that do not learn (the fixed
circle, the baselines, the oracle) are one run each.

:func:`aggregate` then gives, per method, over runs x patients:

* the interquartile mean (IQM) of ``gap_closed`` and the mean, each with a 95 %
  stratified-bootstrap confidence interval (rliable's ``get_interval_estimates``). The
  bootstrap resamples the patients too (``task_bootstrap``): the 24 test patients are a
  sample of the population, and with it a one-run method still has an interval;
* per run, the mean over the patients (a seed's own score).

:func:`plot_performance_profiles` draws rliable's performance profiles: for each
threshold tau, the fraction of runs x patients with ``gap_closed`` above it (its band:
the seeds resampled, so a one-run method has none). Patients
for whom ``gap_closed`` is undefined (the fixed circle already at the oracle's effort)
are left out for every method alike.

:func:`adaptation` asks whether a method adapted to the patient rather than moved every
patient alike: its final centre's distance from the patient's oracle centre, the share
of runs x patients on which it spent less effort than a reference (the population
centre), and, per other method, the paired difference of ``gap_closed`` over patients
(the seeds averaged per patient) with its 95 % t-interval.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from itertools import cycle
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: a trained model's seed folder in a policy spec
SEED_PART = re.compile(r"(?<=[/\\])seed_(\d+)(?=[/\\])")
#: the bootstrap's repetitions (rliable's examples use 50 000; 2 000 keeps the interval's
#: ends to about 0.01 here)
BOOTSTRAP_REPS = 2000


@contextmanager
def _global_seed(seed: int) -> Iterator[None]:
    """rliable's bootstraps draw their indices from NumPy's global generator (whatever
    ``random_state`` says): seed it for a reproducible interval, then put it back."""
    outer = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(outer)  # noqa: NPY002


def method_of(spec: str) -> tuple[str, int | None]:
    """The method a policy spec belongs to and its seed: ``ppo:m/seed_2/best.zip`` is
    seed 2 of ``ppo:m/seed_*/best.zip``; a spec without a seed folder is its own method."""
    found = SEED_PART.findall(spec)
    if not found:
        return spec, None
    if len(found) > 1:
        raise ValueError(f"policy {spec!r} has more than one seed_<s> folder")
    return SEED_PART.sub("seed_*", spec), int(found[0])


def seed_groups(episodes: Sequence[Mapping[str, Any]]) -> dict[str, NDArray[np.float64]]:
    """Per method, ``gap_closed`` as runs x patients (runs ordered by seed, patients in
    the order they first appear), from a comparison's episode rows; patients with no
    ``gap_closed`` are dropped for all methods."""
    patients = list(dict.fromkeys(str(e["patient"]) for e in episodes))
    undefined = {str(e["patient"]) for e in episodes if e["gap_closed"] is None}
    kept = [p for p in patients if p not in undefined]
    runs: dict[str, dict[int | None, dict[str, float]]] = {}
    for e in episodes:
        method, seed = method_of(str(e.get("policy_spec", e["policy"])))
        cells = runs.setdefault(method, {}).setdefault(seed, {})
        if str(e["patient"]) in cells:
            raise ValueError(f"{method}: patient {e['patient']} appears twice for seed {seed}")
        if e["gap_closed"] is not None:
            cells[str(e["patient"])] = float(e["gap_closed"])
    out = {}
    for method, by_seed in runs.items():
        seeds = sorted(by_seed, key=lambda s: -1 if s is None else s)
        missing = [(s, p) for s in seeds for p in kept if p not in by_seed[s]]
        if missing:
            s, p = missing[0]
            raise ValueError(f"{method}: seed {s} has no session of patient {p}")
        out[method] = np.array([[by_seed[s][p] for p in kept] for s in seeds], dtype=float)
    return out


def aggregate(
    scores: Mapping[str, NDArray[np.float64]], reps: int = BOOTSTRAP_REPS, seed: int = 0
) -> dict[str, dict[str, Any]]:
    """IQM and mean of each method's runs x patients scores with 95 % stratified-
    bootstrap intervals (module docstring), and each run's mean over patients."""
    from rliable import library as rly
    from rliable import metrics

    def both(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

    with _global_seed(seed):
        point, interval = rly.get_interval_estimates(
            dict(scores), both, reps=reps, confidence_interval_size=0.95, task_bootstrap=True
        )
    out = {}
    for method, x in scores.items():
        lo, hi = interval[method]
        out[method] = {
            "runs": int(x.shape[0]),
            "patients": int(x.shape[1]),
            "iqm": float(point[method][0]),
            "iqm_ci95": [float(lo[0]), float(hi[0])],
            "mean": float(point[method][1]),
            "mean_ci95": [float(lo[1]), float(hi[1])],
            "run_means": [float(v) for v in x.mean(axis=1)],
        }
    return out


def plot_performance_profiles(
    scores: Mapping[str, NDArray[np.float64]], path: Path, reps: int = BOOTSTRAP_REPS
) -> None:
    """rliable's performance profiles of ``gap_closed`` (fraction of runs x patients
    above each threshold, with 95 % bands), written to ``path`` (atomically, as every
    figure of :mod:`rehab_gym.plots`)."""
    from rehab_gym.plots import save_figure

    save_figure(performance_profile_figure(scores, reps), path)


def performance_profile_figure(
    scores: Mapping[str, NDArray[np.float64]], reps: int = BOOTSTRAP_REPS
) -> Any:
    """The figure :func:`plot_performance_profiles` writes (a matplotlib ``Figure``)."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from rliable import library as rly
    from rliable import plot_utils

    import rehab_gym.plots  # noqa: F401  (headless: the figures' backend)

    low = min(-0.5, float(min(np.min(x) for x in scores.values())))
    taus = np.linspace(low, 1.05, 121)
    with _global_seed(0):
        profiles, cis = rly.create_performance_profile(dict(scores), taus, reps=reps)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    # the colour cycle's colours in turn, round again past its end (more methods than colours)
    palette = cycle(plt.rcParams["axes.prop_cycle"].by_key()["color"])
    colors = dict(zip(scores, palette, strict=False))
    plot_utils.plot_performance_profiles(
        profiles, taus, performance_profile_cis=cis, colors=colors,
        xlabel=r"gap_closed $\tau$", ylabel=r"fraction of runs x patients with gap_closed > $\tau$",
        ax=ax, labelsize="medium", ticklabelsize="small",
    )  # fmt: skip
    ax.axvline(0.0, color="0.6", lw=0.8, ls=":")
    ax.axvline(1.0, color="0.6", lw=0.8, ls=":")
    handles = [Line2D([0], [0], color=colors[m], lw=2) for m in scores]
    ax.legend(handles, list(scores), loc="lower left", fontsize="small", frameon=False)
    ax.set_title("performance profiles (0: the fixed circle, 1: the oracle)", fontsize="medium")
    fig.tight_layout()
    return fig


def adaptation(
    episodes: Sequence[Mapping[str, Any]], reference: str = "PopulationCircle"
) -> dict[str, dict[str, Any]]:
    """Per method (:func:`method_of`): the mean final-centre error (mm), the share of
    runs x patients whose ``effort_truth`` is below ``reference``'s on the same patient
    (``None`` without the reference), how far it moved toward this patient's oracle
    from the reference's centre, and, against every other method, the mean paired
    difference of ``gap_closed`` over patients with its 95 % t-interval (the method's
    seeds averaged per patient first; patients without ``gap_closed`` left out).

    Moving toward the oracle, per run and patient, with ``c`` the method's final
    centre, ``p`` the reference's and ``o`` the oracle's: ``toward_oracle_mm`` is the
    mean of ``(c - p) . (o - p) / |o - p|`` (mm; patients whose oracle is the
    reference's centre left out; ``toward_oracle_mm_runs`` the same per seed), and
    ``closer_than_reference`` the share of runs x patients with ``|c - o| < |p - o|``.
    Read them against a constant circle's (the fixed circle's): a shift common to every
    patient moves toward some oracles and away from others, and scores only as far as
    the oracles lie to one side of the reference. They are ``None`` without the
    reference or the centres."""
    from rehab_gym.agents.compare import mean_ci95

    cells: dict[str, dict[str, list[Mapping[str, Any]]]] = {}
    names: dict[str, str] = {}
    for e in episodes:
        method, _ = method_of(str(e.get("policy_spec", e["policy"])))
        cells.setdefault(method, {}).setdefault(str(e["patient"]), []).append(e)
        names.setdefault(str(e["policy"]), method)
    ref = names.get(reference)
    ref_effort = (
        {p: float(rows[0]["effort_truth"]) for p, rows in cells[ref].items()}
        if ref is not None
        else None
    )
    ref_center = (
        {p: rows[0].get("final_center_m") for p, rows in cells[ref].items()}
        if ref is not None
        else {}
    )
    gaps = {
        m: {
            p: float(np.mean([r["gap_closed"] for r in rows]))
            for p, rows in by_patient.items()
            if all(r["gap_closed"] is not None for r in rows)
        }
        for m, by_patient in cells.items()
    }
    out: dict[str, dict[str, Any]] = {}
    for method, by_patient in cells.items():
        rows = [r for rs in by_patient.values() for r in rs]
        entry: dict[str, Any] = {
            "final_center_error_mm": float(np.mean([r["final_center_error_mm"] for r in rows])),
            "beats_reference": None,
            "reference": reference if ref is not None else None,
            "paired_gap_closed": {},
        }
        if ref_effort is not None and method != ref:
            wins = [float(r["effort_truth"]) < ref_effort[p] for p, rs in by_patient.items()
                    if p in ref_effort for r in rs]  # fmt: skip
            entry["beats_reference"] = float(np.mean(wins))
        entry.update(_toward_oracle(by_patient, ref_center) if method != ref else {})
        entry.setdefault("toward_oracle_mm", None)
        entry.setdefault("toward_oracle_mm_runs", None)
        entry.setdefault("closer_than_reference", None)
        for other in cells:
            if other == method:
                continue
            common = [p for p in gaps[method] if p in gaps[other]]
            if len(common) < 2:
                continue
            mean, ci = mean_ci95([gaps[method][p] - gaps[other][p] for p in common])
            entry["paired_gap_closed"][other] = {"mean": mean, "ci95": list(ci), "n": len(common)}
        out[method] = entry
    return out


def _toward_oracle(
    by_patient: Mapping[str, Sequence[Mapping[str, Any]]], ref_center: Mapping[str, Any]
) -> dict[str, float]:
    """:func:`adaptation`'s ``toward_oracle_mm`` and ``closer_than_reference`` of one
    method's sessions; empty where no session has the three centres."""
    moves, closer = [], []
    by_run: dict[int | None, list[float]] = {}
    for p, rows in by_patient.items():
        if ref_center.get(p) is None:
            continue
        ref = np.asarray(ref_center[p], dtype=float)
        for r in rows:
            if r.get("final_center_m") is None or r.get("oracle_center_m") is None:
                continue
            c = np.asarray(r["final_center_m"], dtype=float)
            o = np.asarray(r["oracle_center_m"], dtype=float)
            closer.append(float(np.linalg.norm(c - o) < np.linalg.norm(ref - o)))
            u = o - ref
            if np.linalg.norm(u) > 0:
                moves.append(1e3 * float(np.dot(c - ref, u / np.linalg.norm(u))))
                _, seed = method_of(str(r.get("policy_spec", r["policy"])))
                by_run.setdefault(seed, []).append(moves[-1])
    if not closer:
        return {}
    return {
        "toward_oracle_mm": float(np.mean(moves)) if moves else None,  # type: ignore[dict-item]
        # each run's (seed's) own mean, in the order of the seeds
        "toward_oracle_mm_runs": [  # type: ignore[dict-item]
            float(np.mean(by_run[k])) for k in sorted(by_run, key=lambda k: (k is None, k or 0))
        ],
        "closer_than_reference": float(np.mean(closer)),
    }
