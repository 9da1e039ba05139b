"""Run the paper's vertical-spiral assessment with a simulated patient and record it.

The device guides the patient round the exploratory spiral (seven 8 s levels) while
the simulated armband records 8 raw EMG channels at 200 Hz; the tip position is kept
at the device's 1 kHz. The file has the format a real session would have
(``rehab_gym.recording``), so ``rehab-gym characterize`` reads either. ``--faults``
makes the sensors fail as a real armband's do (``rehab_gym.faults``): lost packets and
tip dropouts are gaps in the file, a lifted or saturated channel reads accordingly.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rehab_gym.cli.common import (
    add_output_arguments,
    check_output_file,
    emit_json,
    make_parent_folder,
    positive_float,
    seed,
    table,
)

NAME = "assess"
HELP = "record the vertical-spiral assessment of a simulated patient"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--patient", default="default", metavar="ID", help="default, train-NNN, ...")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="recording (.npz)")
    p.add_argument("--seed", type=seed, default=0, help="episode seed (noise, EMG)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="default: 56 s")
    p.add_argument(
        "--faults",
        default="off",
        choices=("off", "mild", "moderate", "severe"),
        help="sensor faults (rehab_gym.faults presets; drawn from the seed): lost EMG "
        "packets, a lifted or saturated electrode, tip dropouts",
    )
    add_output_arguments(p, plot=False)


def run(args: argparse.Namespace) -> int:
    from rehab_gym.assessment import run_assessment
    from rehab_gym.physiology.patient import get_patient

    check_output_file(args.out, "--out", (".npz",))
    patient = get_patient(args.patient)
    rec = run_assessment(patient, seed=args.seed, duration=args.duration, faults=args.faults)
    make_parent_folder(args.out)
    rec.save(args.out)
    out = {
        "patient": patient.patient_id,
        "out": str(args.out),
        "duration_s": rec.metadata["duration_s"],
        "device_samples": int(rec.device_time_s.size),
        "emg_samples": int(rec.emg_time_s.size),
        "seed": args.seed,
        "effort_truth": rec.metadata["effort_truth_mean"],
    }
    if "faults" in rec.metadata:
        out["faults"] = args.faults
        out.update({k: v for k, v in rec.metadata["faults"].items() if k != "settings"})
    if args.json:
        emit_json(out)
    else:
        rows = [(k, f"{v:.4g}" if isinstance(v, float) else str(v)) for k, v in out.items()]
        rows = [
            (f"{k} (mean squared activation)", v) if k == "effort_truth" else (k, v)
            for k, v in rows
        ]
        print(table(rows))
    return 0
