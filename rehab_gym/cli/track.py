"""Simulate the free device tracking one of the paper's trajectories under PD+G.

Reports tracking RMSE per axis and overall (mm) after the settle time, the maximum
error, peak and RMS tip force F = J^-T tau (eq. 26), and the fraction of time any
actuator saturates at its 0.4455 N m peak torque (3.3 N at a 0.135 m lever).
"""

from __future__ import annotations

import argparse

from rehab_gym.cli.common import (
    add_output_arguments,
    check_plot_path,
    emit_json,
    nonnegative_float,
    positive_float,
    seed,
    table,
)

NAME = "track"
HELP = "PD+G tracking of the paper's circle or spirals by the simulated device"
CHOICES = ("circle", "horizontal-spiral", "vertical-spiral")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--trajectory", choices=CHOICES, default="circle", help="default: circle")
    p.add_argument(
        "--duration",
        type=positive_float,
        metavar="S",
        help="simulated seconds (default: the trajectory's own: 10, 3.5, 56)",
    )
    p.add_argument(
        "--patient",
        metavar="ID",
        help="a simulated patient holding the stylus (default, train-NNN, test-NNN, ...)",
    )
    p.add_argument("--seed", type=seed, default=0, help="episode seed (patient noise, EMG)")
    p.add_argument(
        "--settle",
        type=nonnegative_float,
        default=1.0,
        metavar="S",
        help="seconds excluded from the scores while the tip leaves home (default 1)",
    )
    add_output_arguments(p)


def run(args: argparse.Namespace) -> int:
    from rehab_gym.physiology.patient import get_patient
    from rehab_gym.tracking import track
    from rehab_gym.trajectories import make_trajectory

    check_plot_path(args.plot)
    patient = None if args.patient is None else get_patient(args.patient)
    result = track(
        make_trajectory(args.trajectory), duration=args.duration, patient=patient, seed=args.seed
    )
    metrics = result.metrics(args.settle)
    if args.plot is not None:
        from rehab_gym.plots.tracking import plot_tracking

        plot_tracking(result, args.plot, settle_time=args.settle)
        metrics["plot"] = str(args.plot)
    if args.json:
        emit_json(metrics)
        return 0
    rmse = metrics["rmse_mm"]
    assert isinstance(rmse, dict)
    rows = [
        ("trajectory", args.trajectory),
        ("patient", args.patient or "none (free device)"),
        ("duration", f"{metrics['duration_s']:.1f} s (scores after {args.settle:g} s)"),
        (
            "RMSE x / y / z",
            f"{rmse['x']:.3f} / {rmse['y']:.3f} / {rmse['z']:.3f} mm",
        ),
        ("RMSE total", f"{rmse['total']:.3f} mm"),
        ("max error", f"{metrics['max_error_mm']:.3f} mm"),
        ("tip force peak / RMS", f"{metrics['peak_force_n']:.3f} / {metrics['rms_force_n']:.3f} N"),
        ("peak joint torque", f"{metrics['peak_torque_nm']:.4f} N m"),
        ("time saturated", f"{100 * metrics['saturation_fraction']:.2f} %"),
        ("time saturated incl. settle", f"{100 * metrics['saturation_fraction_all']:.2f} %"),
        ("time above continuous rating", f"{100 * metrics['above_continuous_fraction']:.2f} %"),
    ]
    if patient is not None:
        rows.append(("effort_truth (mean squared activation)", f"{metrics['effort_truth']:.4f}"))
        rows.append(("N_EMG mean (counts)", f"{metrics['n_emg_mean']:.1f}"))
    if "plot" in metrics:
        rows.append(("plot", str(metrics["plot"])))
    print(table(rows))
    return 0
