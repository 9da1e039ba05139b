"""Do two multi-seed training runs learn alike? Printed, never asserted (on demand).

    .venv/bin/python scripts/learning_curves.py RUN_A RUN_B [--plot out.png] [--json]

Each ``RUN`` is a folder of ``rehab-gym train --seeds ...``: one ``seed_<s>`` folder per
seed, each with its ``eval/evaluations.npz``, with returns on one scale (the same reward
and session length; refused otherwise). The question is whether two settings (a
config's ``n_envs`` and ``n_steps`` with the same decisions per update, say) differ by
more than each one's seeds differ among themselves. Printed:

* at every evaluation that every seed of both runs reached (any other is listed as left
  out: a seed still training, say), each run's mean validation return over its seeds
  with the [min .. max] of the seeds, the difference of the means, and Welch's t-test's
  two-sided p-value for it (a description point by point, not a test of the whole curve);
* per seed, over those evaluations, the two summaries a run is judged by: its best
  evaluation (with every evaluation shared, the model ``rehab-gym train`` keeps) and the
  mean of its evaluations (the curve's height as a whole), with an exact permutation
  test of the difference of the runs' means of each: every split of the pooled seeds
  into two groups of the runs' sizes. With three seeds a run, the smallest two-sided
  p-value it can give is 0.1 (with five, 0.008): a difference is found only when it is
  large against the seeds' own spread, and none found is not a proof of none.

``--plot`` draws both runs' curves, each seed faint and the mean bold
(:func:`rehab_gym.plots.learning_curve.plot_learning_curve`).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from rehab_gym.plots.learning_curve import learning_curves, plot_learning_curve

#: the most splits the exact permutation test enumerates (10 seeds a run: 184 756)
MAX_SPLITS = 2_000_000


def _seeds(run: Path) -> tuple[dict[str, dict[int, float]], set[Any]]:
    """Each seed's evaluations of ``run`` (``seed name -> {decisions: mean return}``) and
    what its returns are in (the reward kind and the evaluation sessions' decisions)."""
    curves = learning_curves(run)["runs"]
    if len(curves) < 2:
        raise ValueError(f"{run}: needs at least two seeds (seed_<s> folders), found {len(curves)}")
    seeds = {}
    for name, c in curves.items():
        if not np.all(np.isfinite(c["mean_return"])):
            raise ValueError(f"{run}/{name}: an evaluation's mean return is not finite")
        seeds[name] = dict(zip(c["timesteps"], c["mean_return"], strict=True))
    return seeds, {(c["reward"], c["decisions"]) for c in curves.values()}


def permutation_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided exact permutation p-value of ``mean(a) - mean(b)``: the share of all
    splits of the pooled values into groups of ``len(a)`` and ``len(b)`` whose difference
    is at least as large in size (the observed split among them; equal up to rounding
    counts as equal)."""
    pooled = np.concatenate([a, b]).astype(float)
    if not np.all(np.isfinite(pooled)):
        raise ValueError(f"permutation test of non-finite values: {a.tolist()} and {b.tolist()}")
    splits = math.comb(len(pooled), len(a))
    if splits > MAX_SPLITS:
        raise ValueError(
            f"{len(a)} and {len(b)} seeds make {splits:,} splits, more than the exact "
            f"permutation test here enumerates ({MAX_SPLITS:,}); compare fewer seeds"
        )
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
    """The statistics printed by :func:`main`, as a dict: ``points`` (one per evaluation
    every seed of both runs reached), ``summaries`` (per seed, over those evaluations),
    ``left_out`` (evaluations some seed did not reach: a run still going, say)."""
    (seeds_a, kind_a), (seeds_b, kind_b) = _seeds(run_a), _seeds(run_b)
    if run_a.name == run_b.name:
        raise ValueError(f"the two runs need different folder names, got {run_a.name} twice")
    if len(kind_a | kind_b) > 1:
        raise ValueError(
            "the runs' returns are not on one scale (reward kind, decisions a session): "
            f"{run_a.name} {sorted(kind_a, key=str)}, {run_b.name} {sorted(kind_b, key=str)}"
        )
    every = [set(c) for c in (*seeds_a.values(), *seeds_b.values())]
    steps = sorted(set.intersection(*every))
    if not steps:
        raise ValueError("the runs share no evaluation step")
    left_out = sorted(int(t) for t in set.union(*every) - set(steps))
    a = np.array([[c[t] for t in steps] for c in seeds_a.values()])
    b = np.array([[c[t] for t in steps] for c in seeds_b.values()])
    names = (run_a.name, run_b.name)
    points = []
    for k, t in enumerate(steps):
        p = float(stats.ttest_ind(a[:, k], b[:, k], equal_var=False).pvalue)
        points.append({
            "decisions": int(t),
            "runs": {n: [float(x[:, k].mean()), float(x[:, k].min()), float(x[:, k].max())]
                     for n, x in zip(names, (a, b), strict=True)},
            "difference": float(a[:, k].mean() - b[:, k].mean()),
            "welch_p": p,
        })  # fmt: skip
    summaries = {}
    for label, fn in (("best", np.max), ("mean_of_evaluations", np.mean)):
        sa, sb = fn(a, axis=1), fn(b, axis=1)
        summaries[label] = {
            "runs": {run_a.name: sa.tolist(), run_b.name: sb.tolist()},
            "difference": float(sa.mean() - sb.mean()), "permutation_p": permutation_p(sa, sb),
        }  # fmt: skip
    return {
        "seeds": {run_a.name: list(seeds_a), run_b.name: list(seeds_b)},
        "points": points,
        "summaries": summaries,
        "left_out": left_out,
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
    print(f"{a}: {', '.join(result['seeds'][a])}; {b}: {', '.join(result['seeds'][b])}")
    if result["left_out"]:
        print(f"left out (not reached by every seed): {result['left_out']} decisions")
    print(f"{'decisions':>9}  {a + ' mean [min .. max]':>28}  {b + ' mean [min .. max]':>28}"
          f"  {'difference':>10}  Welch p")  # fmt: skip
    for p in result["points"]:
        print(f"{p['decisions']:>9}  {_range(p['runs'][a]):>28}  {_range(p['runs'][b]):>28}"
              f"  {p['difference']:>10.1f}  {p['welch_p']:.2f}")  # fmt: skip
    for label, s in result["summaries"].items():
        va = ", ".join(f"{x:.1f}" for x in s["runs"][a])
        vb = ", ".join(f"{x:.1f}" for x in s["runs"][b])
        print(f"{label}: {a} {va}; {b} {vb}; difference of means {s['difference']:.1f}, "
              f"permutation p {s['permutation_p']:.2f}")  # fmt: skip
    if "plot" in result:
        print(f"plot: {result['plot']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
