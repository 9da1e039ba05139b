"""Aggregate a comparison's trained agents over their training seeds with rliable.

Reads the JSON that `rehab-gym compare --out FILE` wrote. The models of one
configuration trained with `rehab-gym train --seeds` (`ALGO:.../seed_<s>/...`) form one
method whose runs are the seeds; every other policy is one run. Prints, per method, the
interquartile mean (IQM) and the mean of gap_closed over runs x patients with 95 %
stratified-bootstrap intervals (patients resampled too) and each seed's own mean;
--plot writes rliable's performance profiles. Then, per method, the evidence of
adaptation: the final centre's distance from the oracle's, the share of runs x patients
on which it beat the population centre, how far it moved from the population centre
toward each patient's oracle (and how often it ended closer to it), and its paired
gap_closed differences.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rehab_gym.agents.aggregate import BOOTSTRAP_REPS
from rehab_gym.cli.common import (
    UserError,
    add_output_arguments,
    check_plot_path,
    emit_json,
    positive_int,
)

NAME = "aggregate"
HELP = "gap_closed over training seeds x patients (IQM, bootstrap CIs, profiles)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("comparison", type=Path, metavar="COMPARE.json", help="compare --out FILE")
    p.add_argument("--faults", action="store_true", help="the sessions with sensor faults")
    p.add_argument(
        "--reps", type=positive_int, default=BOOTSTRAP_REPS, metavar="N",
        help=f"bootstrap repetitions (default {BOOTSTRAP_REPS})",
    )  # fmt: skip
    add_output_arguments(p)


def run(args: argparse.Namespace) -> int:
    from rehab_gym.agents.aggregate import (
        adaptation,
        aggregate,
        plot_performance_profiles,
        seed_groups,
    )

    check_plot_path(args.plot)
    try:
        data = json.loads(args.comparison.read_text("utf-8"))
    except json.JSONDecodeError as err:
        raise UserError(f"{args.comparison} is not JSON: {err}") from None
    source = data.get("faults") if args.faults else data
    if not isinstance(source, dict) or not isinstance(source.get("episodes"), list):
        what = "sessions with faults (compare --faults)" if args.faults else "episodes"
        raise UserError(f"{args.comparison}: no {what}; write it with rehab-gym compare --out")
    scores = seed_groups(source["episodes"])
    if not scores or min(x.shape[1] for x in scores.values()) == 0:
        raise UserError(f"{args.comparison}: no patient with a defined gap_closed")
    result = {
        "comparison": str(args.comparison),
        "methods": aggregate(scores, args.reps),
        "adaptation": adaptation(source["episodes"]),
    }
    if args.plot is not None:
        plot_performance_profiles(scores, args.plot, args.reps)
        result["plot"] = str(args.plot)
    if args.json:
        emit_json(result)
        return 0
    print(
        "gap_closed over runs x patients: IQM and mean [95 % stratified-bootstrap CI], "
        "then each run's mean"
    )
    width = max(len(m) for m in result["methods"])
    for method, r in result["methods"].items():
        (ilo, ihi), (mlo, mhi) = r["iqm_ci95"], r["mean_ci95"]
        runs = " ".join(f"{v:+.3f}" for v in r["run_means"])
        print(
            f"  {method:<{width}}  {r['runs']} run{'s' if r['runs'] > 1 else ' '} x "
            f"{r['patients']}  IQM {r['iqm']:+.3f} [{ilo:+.3f}, {ihi:+.3f}]  "
            f"mean {r['mean']:+.3f} [{mlo:+.3f}, {mhi:+.3f}]  runs: {runs}"
        )
    print(
        "adaptation: final centre's distance from the oracle's (mm), share of runs x "
        "patients below the population centre's effort_truth, mean move from the "
        "population centre toward the patient's oracle (mm) and share ending closer to it"
    )
    for method, a in result["adaptation"].items():
        share = a["beats_reference"]
        beats = "" if share is None else f"  beats population {share:.0%}"
        if a.get("toward_oracle_mm") is not None:
            beats += f"  toward oracle {a['toward_oracle_mm']:+5.1f} mm"
            runs = a.get("toward_oracle_mm_runs") or []
            if len(runs) > 1:
                beats += " (runs " + " ".join(f"{v:+.1f}" for v in runs) + ")"
        if a.get("closer_than_reference") is not None:
            beats += f"  closer {a['closer_than_reference']:.0%}"
        print(f"  {method:<{width}}  centre err {a['final_center_error_mm']:5.1f} mm{beats}")
    learned = [m for m, r in result["methods"].items() if r["runs"] > 1]
    for method in learned:
        print(f"paired gap_closed, {method} - other, mean [95 % t-CI] over patients:")
        for other, d in result["adaptation"][method]["paired_gap_closed"].items():
            lo, hi = d["ci95"]
            print(f"  {other:<{width}}  {d['mean']:+.3f} [{lo:+.3f}, {hi:+.3f}]")
    if args.plot is not None:
        print(f"performance profiles: {args.plot}")
    return 0
