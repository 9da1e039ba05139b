"""Do two multi-seed training runs learn alike? Printed, never asserted (on demand).

    .venv/bin/python scripts/learning_curves.py RUN_A RUN_B [--plot out.png] [--json]

Each ``RUN`` is a folder of ``rehab-gym train --seeds ...``: one ``seed_<s>`` folder per
seed, each with its ``eval/evaluations.npz``. Two runs of different settings (a config's
``n_envs`` and ``n_steps`` with the same decisions per update, say) learn "the same curve
within seed noise" when the difference between their seeds is no larger than the
difference among each one's own seeds. Printed:

* at every evaluation both runs reached, each run's mean validation return over its seeds
  with the [min .. max] of the seeds, the difference of the means, and Welch's t-test's
  two-sided p-value for it (a description point by point, not a test of the whole curve);
* per seed, the two summaries a run is judged by: its best evaluation (the model
  ``rehab-gym train`` keeps) and the mean of all its evaluations (the curve's height as a
  whole), with an exact permutation test of the difference of the runs' means of each:
  every split of the pooled seeds into two groups of the runs' sizes. With three seeds a
  run, the smallest two-sided p-value it can give is 0.1: a difference is found only when
  it is large against the seeds' own spread.

``--plot`` draws both runs' curves, each seed faint and the mean bold
(:func:`rehab_gym.plots.learning_curve.plot_learning_curve`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from rehab_gym.plots.learning_curve import learning_curves, plot_learning_curve


def _seeds(run: Path) -> dict[str, dict[int, float]]:
    """Each seed's evaluations of ``run``: ``seed name -> {decisions: mean return}``."""
    curves = learning_curves(run)["runs"]
    if len(curves) < 2:
        raise ValueError(f"{run}: needs at least two seeds (seed_<s> folders), found {len(curves)}")
    return {
        name: dict(zip(c["timesteps"], c["mean_return"], strict=True)) for name, c in curves.items()
    }


def permutation_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided exact permutation p-value of ``mean(a) - mean(b)``: the share of all
    splits of the pooled values into groups of ``len(a)`` and ``len(b)`` whose difference
    is at least as large in size (the observed split among them)."""
    pooled = np.concatenate([a, b])
    observed = abs(a.mean() - b.mean())
    extreme = total = 0
    for idx in itertools.combinations(range(len(pooled)), len(a)):
        mask = np.zeros(len(pooled), bool)
        mask[list(idx)] = True
        diff = abs(pooled[mask].mean() - pooled[~mask].mean())
        extreme += diff >= observed - 1e-12 * max(1.0, observed)
        total += 1
    return extreme / total


def compare_runs(run_a: Path, run_b: Path) -> dict[str, Any]:
    """The statistics printed by :func:`main`, as a dict."""
    seeds = {run_a.name: _seeds(run_a), run_b.name: _seeds(run_b)}
    if len(seeds) != 2:
        raise ValueError(f"the two runs need different folder names, got {run_a.name} twice")
    steps = sorted(set.intersection(*(set(c) for runs in seeds.values() for c in runs.values())))
    if not steps:
        raise ValueError("the runs share no evaluation step")
    table = {name: np.array([[c[t] for t in steps] for c in runs.values()])
             for name, runs in seeds.items()}  # fmt: skip
    a, b = table[run_a.name], table[run_b.name]
    points = []
    for k, t in enumerate(steps):
        p = float(stats.ttest_ind(a[:, k], b[:, k], equal_var=False).pvalue)
        points.append({
            "decisions": int(t),
            run_a.name: [float(a[:, k].mean()), float(a[:, k].min()), float(a[:, k].max())],
            run_b.name: [float(b[:, k].mean()), float(b[:, k].min()), float(b[:, k].max())],
            "difference": float(a[:, k].mean() - b[:, k].mean()),
            "welch_p": p,
        })  # fmt: skip
    summaries = {}
    for label, fn in (("best", np.max), ("mean_of_evaluations", np.mean)):
        sa, sb = fn(a, axis=1), fn(b, axis=1)
        summaries[label] = {
            run_a.name: sa.tolist(), run_b.name: sb.tolist(),
            "difference": float(sa.mean() - sb.mean()), "permutation_p": permutation_p(sa, sb),
        }  # fmt: skip
    return {
        "runs": {n: list(r) for n, r in seeds.items()},
        "points": points,
        "summaries": summaries,
    }


def _range(v: list[float]) -> str:
    return f"{v[0]:8.1f} [{v[1]:7.1f} .. {v[2]:7.1f}]"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_a", type=Path)
    parser.add_argument("run_b", type=Path)
    parser.add_argument("--plot", type=Path, help="draw both runs' curves into this PNG")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    try:
        result = compare_runs(args.run_a, args.run_b)
        if args.plot is not None:
            plot_learning_curve([args.run_a, args.run_b], {}, args.plot)
            result["plot"] = str(args.plot)
    except (ValueError, OSError) as exc:
        print(f"learning_curves: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    a, b = args.run_a.name, args.run_b.name
    print(f"{a}: {', '.join(result['runs'][a])}; {b}: {', '.join(result['runs'][b])}")
    print(f"{'decisions':>9}  {a + ' mean [min .. max]':>28}  {b + ' mean [min .. max]':>28}"
          f"  {'difference':>10}  Welch p")  # fmt: skip
    for p in result["points"]:
        print(f"{p['decisions']:>9}  {_range(p[a]):>28}  {_range(p[b]):>28}"
              f"  {p['difference']:>10.1f}  {p['welch_p']:.2f}")  # fmt: skip
    for label, s in result["summaries"].items():
        va = ", ".join(f"{x:.1f}" for x in s[a])
        vb = ", ".join(f"{x:.1f}" for x in s[b])
        print(f"{label}: {a} {va}; {b} {vb}; difference of means {s['difference']:.1f}, "
              f"permutation p {s['permutation_p']:.2f}")  # fmt: skip
    if "plot" in result:
        print(f"plot: {result['plot']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
