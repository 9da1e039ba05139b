"""Map a patient's ground-truth effort over circle centres and find the oracle.

For every centre whose whole circle (horizontal, radius --radius, 10 rad/s) lies in
the paper's admissible box, the simulator guides the patient round it and measures the
mean squared muscle activation; a compass search refines the best grid point. Reports
the least-effort centre (the oracle), its effort, the efforts at the origin and at the
worst centre, and the observed N_EMG at the same centres.
"""

from __future__ import annotations

import argparse

import numpy as np

from rehab_gym.cli.common import (
    UserError,
    add_output_arguments,
    check_plot_path,
    emit_json,
    positive_float,
    seed,
    table,
)

NAME = "effort-map"
HELP = "ground-truth effort of the prescribed circle over the admissible centres; the oracle"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--patient", default="default", metavar="ID", help="default, test-NNN, ...")
    p.add_argument("--radius", type=positive_float, default=0.05, metavar="M", help="default 0.05")
    p.add_argument("--omega", type=positive_float, default=10.0, metavar="RAD_S", help="default 10")
    p.add_argument(
        "--grid",
        type=int,
        nargs=3,
        default=(3, 6, 3),
        metavar=("NX", "NY", "NZ"),
        help="coarse grid points per axis (default 3 6 3)",
    )
    p.add_argument("--seed", type=seed, default=0, help="noise seed shared by every circle")
    add_output_arguments(p)


def check_radius_fits(radius: float) -> None:
    """Refuse a ``--radius`` whose horizontal circle fits nowhere in the admissible box."""
    from rehab_gym import paper

    box = paper.admissible_box()
    widest = 0.5 * float(min(box.hi[0] - box.lo[0], box.hi[2] - box.lo[2]))
    if radius > widest:
        raise UserError(
            f"--radius {radius} m: a horizontal circle that large does not fit in the "
            f"admissible box (x {1e3 * box.lo[0]:+.0f}..{1e3 * box.hi[0]:+.0f} mm, "
            f"z {1e3 * box.lo[2]:+.0f}..{1e3 * box.hi[2]:+.0f} mm): at most {widest} m"
        )


def _circle_json(c) -> dict[str, object]:  # type: ignore[no-untyped-def]
    return {
        "center_m": list(c.center),
        "effort_truth": c.effort_truth,
        "n_emg": c.n_emg,
        "rmse_mm": c.rmse_mm,
    }


def run(args: argparse.Namespace) -> int:
    from rehab_gym.oracle import CircleEvaluator, effort_map
    from rehab_gym.physiology.patient import get_patient
    from rehab_gym.progress import progress

    check_plot_path(args.plot)
    check_radius_fits(args.radius)
    patient = get_patient(args.patient)
    ev = CircleEvaluator(patient, radius=args.radius, omega=args.omega, seed=args.seed)
    grid = tuple(args.grid)
    # the grid, the origin and about two dozen compass steps
    with progress(int(np.prod(grid)) + 25, f"effort map of {patient.patient_id}", "circle") as bar:

        def counted(center):  # type: ignore[no-untyped-def]
            return bar.advance(ev(center))

        emap = effort_map(patient, radius=args.radius, omega=args.omega, grid=grid,
                          seed=args.seed, evaluator=counted)  # fmt: skip
    best, worst = emap.oracle, emap.worst
    origin = emap.at((0.0, 0.0, 0.0))
    assert origin is not None
    out: dict[str, object] = {
        "patient": patient.patient_id,
        "radius_m": args.radius,
        "omega_rad_s": args.omega,
        "center_region_m": {
            a: [emap.region.lower[i], emap.region.upper[i]] for i, a in enumerate("xyz")
        },
        "oracle": _circle_json(best),
        "oracle_distance_from_origin_mm": float(np.linalg.norm(best.center) * 1e3),
        "origin": _circle_json(origin),
        "worst": _circle_json(worst),
        "worst_to_best_effort_ratio": worst.effort_truth / best.effort_truth,
        "circles_evaluated": len(emap.circles),
        "circles": [_circle_json(c) for c in emap.circles],
    }
    if args.plot is not None:
        from rehab_gym.plots.effort_map import plot_effort_map

        plot_effort_map(emap, args.plot)
        out["plot"] = str(args.plot)
    if args.json:
        emit_json(out)
        return 0

    def mm(c) -> str:  # type: ignore[no-untyped-def]
        return "(" + ", ".join(f"{1e3 * v:+.1f}" for v in c.center) + ") mm"

    rows = [
        ("patient", patient.patient_id),
        ("circle", f"r = {1e3 * args.radius:.1f} mm at {args.omega} rad/s, horizontal"),
        (
            "centres searched",
            f"{len(emap.circles)} in "
            + ", ".join(
                f"{a} {1e3 * emap.region.lower[i]:+.1f}..{1e3 * emap.region.upper[i]:+.1f}"
                for i, a in enumerate("xyz")
            )
            + " mm",
        ),
        ("oracle centre (x, y, z)", mm(best)),
        ("oracle distance from origin", f"{out['oracle_distance_from_origin_mm']:.1f} mm"),
        (
            "effort_truth: oracle / origin / worst",
            f"{best.effort_truth:.4f} / {origin.effort_truth:.4f} / {worst.effort_truth:.4f}",
        ),
        ("worst centre", mm(worst)),
        ("effort_truth worst / best", f"{out['worst_to_best_effort_ratio']:.2f}"),
        (
            "N_EMG (counts): oracle / origin / worst",
            f"{best.n_emg:.1f} / {origin.n_emg:.1f} / {worst.n_emg:.1f}",
        ),
    ]
    if "plot" in out:
        rows.append(("plot", str(out["plot"])))
    print(table(rows))
    return 0
