"""Compute the population centre: the best single circle centre for the train patients.

Maps every ``train`` patient's ground-truth effort over the centres of the prescribed
circle (a grid of the centre region, steady circles, one noise seed: the same maps the
v1 oracle's search starts from, kept in the oracle cache), averages the maps and takes
the grid point of least mean effort. ``population`` (``PopulationCircle``) holds that
centre all session: the bar for "adapts to this patient". Only train patients may be
used; the result is written as JSON (by default the committed
``rehab_gym/data/population.json``).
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
    table,
)

NAME = "population"
HELP = "the centre of least mean effort over the train patients (the population policy)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rehab_gym.agents.policies import POPULATION_FILE

    p.add_argument("--patients", default="train", help="train, or train patient ids (comma list)")
    p.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    add_oracle_cache_argument(p)
    p.add_argument(
        "--out", type=Path, default=POPULATION_FILE, metavar="FILE",
        help="where to write the centre (default: the committed population.json)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    from rehab_gym.agents.registry import effort_map_table
    from rehab_gym.io_utils import atomic_write_text
    from rehab_gym.oracle import SESSION_ORACLE_GRID, population_center
    from rehab_gym.physiology.patient import resolve_patients
    from rehab_gym.sources import simulator_hash

    if args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, got {args.jobs}")
    check_output_file(args.out, "--out")
    patients = [p for spec in args.patients.split(",") for p in resolve_patients(spec.strip())]
    bad = [p.patient_id for p in patients if not p.patient_id.startswith("train-")]
    if bad:
        raise UserError(
            f"the population centre is computed from train patients only, not {', '.join(bad)}"
        )
    maps = effort_map_table(
        patients, args.oracle_cache, grid=SESSION_ORACLE_GRID, refine=False, jobs=args.jobs
    )
    ids = [p.patient_id for p in patients]
    axes = maps[ids[0]]["grid_axes_m"]
    pc = population_center(axes, [maps[i]["grid_effort"] for i in ids], ids)
    result = {
        "center_m": list(pc.center),
        "mean_effort_truth": pc.mean_effort,
        "origin_mean_effort_truth": pc.origin_effort,
        "patients": ids,
        "grid": list(SESSION_ORACLE_GRID),
        "radius_m": 0.05,
        "omega_rad_s": 10.0,
        "simulator": simulator_hash("physics"),
        "command": f"rehab-gym population --patients {args.patients}",
    }
    make_parent_folder(args.out)
    atomic_write_text(args.out, json.dumps(result, indent=1))
    if args.json:
        emit_json(result)
    else:
        c = ", ".join(f"{v * 1e3:+.1f}" for v in pc.center)
        effort = f"{pc.mean_effort:.4f} / {pc.origin_effort:.4f}"
        print(
            table(
                [
                    ("patients", f"{len(ids)} ({ids[0]} .. {ids[-1]})"),
                    ("population centre (x, y, z)", f"({c}) mm"),
                    ("mean effort there / at origin", effort),
                    ("written to", str(args.out)),
                ]
            )
        )
    return 0
