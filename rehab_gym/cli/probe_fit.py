"""Fit the probe policy's model: from a probe's features to the patient's effort map.

Plays the probe of ``ProbeAndVerify`` (travel to the population centre, dwell
``--probe-s``) on every ``train`` patient, ``--seeds`` sessions each, computes the
features of each probe and fits the regression (``--model``: kernel ridge, by default,
or linear ridge) from them to the patients' ground-truth effort maps (the maps of
``rehab-gym population``, from the oracle cache).
Only train patients may be used. Writes the model as JSON (by default the committed
``rehab_gym/data/probe_v1.json``), with a leave-one-patient-out check: the share of
each held-out patient's map gap (origin to least effort) that the best predicted
centre closes. ``--check-sessions`` plays it out: each train patient's session with a
model fitted without it, scored as ``compare`` scores it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rehab_gym.cli.common import (
    UserError,
    add_oracle_cache_argument,
    check_output_file,
    emit_json,
    make_parent_folder,
    seed_list,
    table,
)

NAME = "probe-fit"
HELP = "fit the probe policy's model (probe features to effort maps) on the train patients"
#: the penalty of each kind of model, chosen by the leave-one-out check (README)
DEFAULT_ALPHA = {"kernel": 1.0, "ridge": 30.0}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rehab_gym.agents.probe import PROBE_MODEL_FILE

    p.add_argument("--patients", default="train", help="train, or train patient ids (comma list)")
    p.add_argument(
        "--seeds", default="0,1,2,3,4,5", help="probe sessions per patient (0,1,2,3,4,5)"
    )
    p.add_argument("--probe-s", type=float, default=4.5, help="the probe's dwell, s (4.5)")
    p.add_argument(
        "--model", choices=("kernel", "ridge"), default="kernel",
        help="kernel ridge with a Gaussian kernel (default), or linear ridge",
    )  # fmt: skip
    p.add_argument(
        "--alpha", type=float, default=None,
        help=f"the penalty (default {DEFAULT_ALPHA['kernel']:g} for kernel, "
        f"{DEFAULT_ALPHA['ridge']:g} for ridge)",
    )  # fmt: skip
    p.add_argument(
        "--gamma", type=float, default=0.3,
        help="the kernel's width per standardised feature (0.3; kernel only)",
    )  # fmt: skip
    p.add_argument(
        "--check-sessions", action="store_true",
        help="also play each train patient's session with a model fitted without it "
        "(minutes; the session oracles of train patients are added to the cache)",
    )  # fmt: skip
    p.add_argument(
        "--margin", type=float, default=None,
        help="the policy's margin in --check-sessions (default: the policy's, 0.05)",
    )  # fmt: skip
    p.add_argument(
        "--min-gain", type=float, default=None,
        help="the policy's min_gain in --check-sessions (default: the policy's)",
    )  # fmt: skip
    p.add_argument("--jobs", type=int, default=2, help="processes for missing maps (2)")
    add_oracle_cache_argument(p)
    p.add_argument(
        "--out", type=Path, default=PROBE_MODEL_FILE, metavar="FILE",
        help="where to write the model (default: the committed probe_v1.json)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from rehab_gym.agents.policies import load_population
    from rehab_gym.agents.probe import (
        ProbeAndVerify,
        fit_probe_model,
        leave_one_out,
        probe_features,
        probe_rows,
        skeleton_model,
    )
    from rehab_gym.agents.registry import effort_map_table
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env
    from rehab_gym.io_utils import atomic_write_text
    from rehab_gym.oracle import SESSION_ORACLE_GRID
    from rehab_gym.physiology.patient import resolve_patients
    from rehab_gym.sources import simulator_hash

    for flag, value in (("--margin", args.margin), ("--min-gain", args.min_gain)):
        if value is not None and not args.check_sessions:
            raise UserError(f"{flag} is for --check-sessions only")
        if value is not None and not value >= 0:
            raise UserError(f"{flag} must be >= 0, got {value:g}")
    if args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    seeds = seed_list(args.seeds)
    check_output_file(args.out, "--out")  # before the probes run, not after
    if args.alpha is None:
        args.alpha = DEFAULT_ALPHA[args.model]
    if not args.alpha > 0:
        raise UserError(f"--alpha must be > 0, got {args.alpha}")
    if not args.gamma > 0:
        raise UserError(f"--gamma must be > 0, got {args.gamma}")
    if not 1.0 <= args.probe_s <= 30.0:
        raise UserError(f"--probe-s must be 1-30 s, got {args.probe_s}")
    try:
        patients = [p for s in args.patients.split(",") for p in resolve_patients(s.strip())]
    except ValueError as e:
        raise UserError(str(e)) from None
    bad = [p.patient_id for p in patients if not p.patient_id.startswith("train-")]
    if bad:
        raise UserError(f"the probe model is fitted on train patients only, not {', '.join(bad)}")
    if len(patients) < 3:
        raise UserError(f"the fit needs at least 3 train patients, got {len(patients)}")
    maps = effort_map_table(
        patients, args.oracle_cache, grid=SESSION_ORACLE_GRID, refine=False, jobs=args.jobs
    )
    ids = [p.patient_id for p in patients]
    axes = maps[ids[0]]["grid_axes_m"]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    flat = {i: np.asarray(maps[i]["grid_effort"], dtype=float).ravel() for i in ids}
    population = load_population()["center_m"]
    features: dict[str, list] = {}
    decision_s = None
    for pid in ids:
        env = RehabCircleV1Env(patients=pid)
        decision_s = float(env.decision_s)
        policy = ProbeAndVerify(
            env, model=skeleton_model(population, args.probe_s, grid), candidates=0
        )
        features[pid] = [probe_features(probe_rows(env, policy, s)) for s in seeds]
        env.close()
    fit = {"alpha": args.alpha, "kind": args.model, "gamma": args.gamma}
    model = fit_probe_model(features, flat, grid, **fit)
    check = leave_one_out(features, flat, grid, **fit)
    command = (
        f"rehab-gym probe-fit --patients {args.patients} --seeds "
        f"{','.join(map(str, seeds))} --probe-s {args.probe_s:g} --model {args.model} "
        f"--alpha {args.alpha:g}" + (f" --gamma {args.gamma:g}" if args.model == "kernel" else "")
    )
    result = {
        "probe_s": args.probe_s,
        "decision_s": decision_s,
        "population_center_m": [float(v) for v in population],
        "patients": ids,
        "seeds": seeds,
        "leave_one_out": check,
        "simulator": simulator_hash("session"),
        "command": command,
        "model": model,
    }
    if args.check_sessions:
        from rehab_gym.agents.probe import leave_one_out_sessions

        played = leave_one_out_sessions(
            patients, features, flat, grid,
            skeleton_model(population, args.probe_s, grid, decision_s), fit,
            args.oracle_cache, jobs=args.jobs,
            policy_kwargs={
                k: v for k, v in (("margin", args.margin), ("min_gain", args.min_gain))
                if v is not None
            },
        )  # fmt: skip
    make_parent_folder(args.out)
    atomic_write_text(args.out, json.dumps(result, indent=0))
    if args.json:
        printed = {k: v for k, v in result.items() if k != "model"}
        emit_json({**printed, "sessions": played} if args.check_sessions else printed)
    else:
        print(
            table(
                [
                    ("patients x probes", f"{len(ids)} x {len(seeds)}"),
                    ("probe", f"{args.probe_s:g} s at the population centre"),
                    (
                        "model",
                        f"{args.model}, penalty {args.alpha:g}"
                        + (f", width {args.gamma:g}" if args.model == "kernel" else ""),
                    ),
                    ("leave-one-out: map gap closed, mean", f"{check['gap_closed_mean']:+.3f}"),
                    ("  median", f"{check['gap_closed_median']:+.3f}"),
                    ("  the population centre's mean", f"{check['population_mean']:+.3f}"),
                    *(
                        [
                            ("sessions, each with a model fitted without its patient:", ""),
                            (
                                "  gap_closed mean / median / IQM",
                                "{gap_closed_mean:+.3f} / {gap_closed_median:+.3f} / "
                                "{gap_closed_iqm:+.3f}".format(**played),
                            ),
                            (
                                "  the population centre's",
                                "{population_mean:+.3f} / {population_median:+.3f} / "
                                "{population_iqm:+.3f}".format(**played),
                            ),
                            (
                                "  beats the population centre on",
                                f"{played['beats_population']:.0%} of {played['patients']}",
                            ),
                        ]
                        if args.check_sessions
                        else []
                    ),
                    ("written to", str(args.out)),
                ]
            )
        )
    return 0
