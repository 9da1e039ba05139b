"""Run the paper's offline workflow on a recording (simulated or from a real device).

Filters the 8 EMG channels (eq. 1-4), forms N_EMG (eq. 33), aligns the positions to the
EMG samples (MC, eq. 37), fits the nested polynomial (degree per dimension, default 2;
--dims xz fits the 2-D x-z polynomial of eq. 36 for horizontal recordings), lists every
critical point in the explored box (the recorded positions' bounding box) with its
Sylvester kind, the least-effort point (interior or box-constrained) and the adapted
circle: the paper's section 6 rules and, beside it, the improved largest-fit variant.
Warnings (stderr) flag a poor fit (cross-validated R² < 0.3), a minimum that is not
interior, on the box boundary, or far from any recorded position, gaps that cost more
than 10 % of the EMG samples, a flat (dead) EMG channel, tip positions mostly outside the
device's workspace (a frame or origin mistake), and the default Ts at an EMG rate other
than 200 Hz (with the --ts that keeps 50 ms). FILE is a recording (.npz) or an XDF
session, which is converted first as `rehab-gym convert` does (--emg-stream,
--position-stream, --position-channels, --position-unit, --frame). Gaps: an EMG gap
longer than Ts / 2 samples restarts the filter, whose warm-up rows are then dropped;
rows whose time the device stream does not cover are dropped; EMG is never interpolated.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rehab_gym.cli.common import (
    UserError,
    add_output_arguments,
    check_not_input,
    check_output_file,
    check_plot_path,
    emit_json,
    make_parent_folder,
    positive_float,
    table,
    warn,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from rehab_gym.adaptation import AdaptationStep, AdaptedCircle
    from rehab_gym.characterization import Characterization
    from rehab_gym.recording import Recording

NAME = "characterize"
HELP = "fit the effort polynomial to a recording; critical points, minimum, adapted circle"
MAX_DEGREE = 6
"""Largest degree per dimension accepted (7^3 = 343 coefficients in 3-D)."""


def _degree(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 1 <= value <= MAX_DEGREE:
        raise argparse.ArgumentTypeError(f"must be 1..{MAX_DEGREE}, got {value}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    from rehab_gym.cli.convert import add_stream_arguments
    from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES

    p.add_argument(
        "file",
        type=Path,
        metavar="FILE",
        help="recording (.npz, rehab_gym.recording) or XDF session (.xdf, .xdfz)",
    )
    p.add_argument("--degree", type=_degree, default=2, help="degree per dimension (default 2)")
    p.add_argument(
        "--dims",
        choices=("xzy", "xz"),
        default="xzy",
        help="xzy: 3-D p(x, z, y) (default); xz: 2-D p(x, z) for horizontal recordings",
    )
    p.add_argument(
        "--ts",
        type=positive_float,
        default=None,
        metavar="SAMPLES",
        help=f"kernel time constant Ts in EMG samples (default {DEFAULT_TS_SAMPLES:g}: the "
        "paper's 50 ms at the Myo's 200 Hz; at another EMG rate a warning gives the --ts "
        "that keeps 50 ms)",
    )
    p.add_argument(
        "--save-polynomial",
        type=Path,
        metavar="PATH",
        help="write the fitted polynomial (JSON, .json)",
    )
    add_stream_arguments(p)
    add_output_arguments(p)


def _circle_json(c: AdaptedCircle) -> dict[str, Any]:
    return {
        "method": c.method,
        "center_m": list(c.center),
        "center_xzy_m": list(c.center_xzy),
        "radius_m": c.radius,
        "fits": c.fits,
        "requested_center_m": list(c.requested_center),
        "steps": [
            {
                "rule": s.rule,
                "axis": s.axis,
                "count": s.count,
                "delta_m": s.delta,
                "center_m": list(s.center),
                "radius_m": s.radius,
                "description": s.description,
            }
            for s in c.steps
        ],
    }


def characterization_json(c: Characterization) -> dict[str, Any]:
    """The ``--json`` document of a :class:`~rehab_gym.characterization.Characterization`."""
    from rehab_gym.characterization import CV_BLOCK_S, CV_FOLDS, POOR_FIT_CV_R2
    from rehab_gym.effort import polynomial_to_dict

    report = c.polynomial.fit_report
    assert report is not None

    def named(p: ArrayLike) -> dict[str, float]:
        return {v: float(x) for v, x in zip(c.variables, np.asarray(p), strict=True)}

    use = c.data_use
    return {
        "dims": c.dims,
        "variables": list(c.variables),
        "degrees": list(c.degrees),
        "ts_samples": c.ts,
        "ts_s": c.ts / c.emg_rate_hz,
        "warmup_samples": c.warmup,
        "emg_samples": c.emg_samples,
        "training_samples": int(c.training.shape[0]),
        "data_use": None if use is None else use.to_dict(),
        "n_emg_unit": c.n_emg_unit,
        "n_emg_range": [float(c.training[:, 3].min()), float(c.training[:, 3].max())],
        "explored_box_m": {
            v: [float(a), float(b)]
            for v, a, b in zip(c.variables, c.box_lower, c.box_upper, strict=True)
        },
        "fit": {
            "r2": report.to_dict()["r2"],
            "cv_r2": None if math.isnan(c.cv_r2) else c.cv_r2,
            "cv_tested_fraction": c.cv_tested_fraction,
            "cv_folds": CV_FOLDS,
            "cv_block_s": CV_BLOCK_S,
            "poor_fit_cv_r2_threshold": POOR_FIT_CV_R2,
            "residual_rms_n_emg": report.residual_rms,
            "condition_number": report.condition_number,
            "n_coefficients": report.n_coefficients,
        },
        "polynomial": polynomial_to_dict(c.polynomial),
        "critical_point_search_complete": c.search_complete,
        "critical_points": [
            {
                "kind": p.kind,
                "point_m": named(p.point),
                "n_emg": p.value,
                "hessian_eigenvalues_n_emg_per_m2": p.eigenvalues.tolist(),
                "leading_principal_minors": list(p.minors),
                "certified": p.certified,
            }
            for p in c.critical_points
        ],
        "minimum": {
            "point_m": named(c.minimum.point),
            "n_emg": c.minimum.value,
            "interior": c.minimum.interior,
            "source": c.minimum.source,
            "on_boundary": c.minimum.on_boundary,
            "nearest_sample_m": c.nearest_sample_m,
        },
        "circle_height_m": c.circle_height_m,
        "circle_height_from": "minimum" if "y" in c.variables else "mean recorded y",
        "circles": {
            "paper_section6": _circle_json(c.circle),
            "largest_fit_improved": _circle_json(c.circle_improved),
        },
        "warnings": list(c.warnings),
    }


def _mm(point: ArrayLike, names: Sequence[str]) -> str:
    return (
        f"({', '.join(names)}) = ("
        + ", ".join(f"{1e3 * v:+.1f}" for v in np.asarray(point))
        + ") mm"
    )


def _step_text(s: AdaptationStep) -> str:
    if s.rule == "reduce_radius":
        return f"circle left the box: radius reduced to {1e3 * s.radius:.0f} mm"
    if s.rule == "set_min_radius":
        return f"centre was outside the box: radius set to {1e3 * s.radius:.0f} mm"
    j = "xyz".index(s.axis or "x")
    why = {
        "move_center": f"centre outside the box: {s.count} x 1 mm steps",
        "extension_move_center": "extension of the paper's rules, so the circle fits",
        "project_center": "moved to the nearest admissible point",
    }.get(s.rule, s.rule)
    return f"{s.axis} {1e3 * s.delta:+.1f} mm to {1e3 * s.center[j]:+.1f} mm ({why})"


def default_ts_warning(emg_rate_hz: float) -> str | None:
    """The warning for the default Ts at an EMG rate other than the Myo's 200 Hz, where
    its 10 samples are not the paper's 50 ms; ``None`` within 5 % of 50 ms."""
    from rehab_gym.paper import EMG_SAMPLE_RATE_HZ
    from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES
    from rehab_gym.recording import RATE_REL_TOL

    paper_s = DEFAULT_TS_SAMPLES / EMG_SAMPLE_RATE_HZ
    here_s = DEFAULT_TS_SAMPLES / emg_rate_hz
    if abs(here_s / paper_s - 1.0) <= RATE_REL_TOL:
        return None
    return (
        f"Ts is the default {DEFAULT_TS_SAMPLES:g} samples, which is {1e3 * here_s:.4g} ms at "
        f"this recording's {emg_rate_hz:g} Hz EMG, not the paper's {1e3 * paper_s:g} ms (at "
        f"the Myo's {EMG_SAMPLE_RATE_HZ:g} Hz): give --ts {paper_s * emg_rate_hz:.4g} to "
        f"keep {1e3 * paper_s:g} ms"
    )


def _span(t: Any) -> float:
    return float(t[-1] - t[0])


def _human(
    c: Characterization,
    path: Path,
    rec: Recording,
    extra: list[tuple[str, str]],
    extra_head: list[tuple[str, str]],
) -> str:
    from rehab_gym.characterization import CV_BLOCK_S, CV_FOLDS

    report = c.polynomial.fit_report
    assert report is not None
    names = c.variables
    md = rec.metadata
    labels = {"patient_id": "patient", "trajectory": "trajectory"}
    who = ", ".join(f"{label} {md[key]}" for key, label in labels.items() if key in md)
    use = c.data_use
    streams = (
        f"{c.emg_samples} EMG at {c.emg_rate_hz:g} Hz over {_span(rec.emg_time_s):.1f} s, "
        f"{rec.device_time_s.size} positions at {rec.device_rate_hz:g} Hz over "
        f"{_span(rec.device_time_s):.1f} s"
    )
    samples = f"{streams}; first {c.warmup} dropped (filter warm-up)"
    if use is not None and (use.segments > 1 or use.no_position_rows):
        samples = (
            f"{streams}; {use.training_rows} used: {use.warmup_rows} dropped as filter "
            f"warm-up ({use.segments} filter runs), {use.no_position_rows} without a device "
            "position"
        )
    restart = f"{1e3 * use.restart_gap_s:g} ms" if use is not None else "-"
    rows = [
        ("file", f"{path} ({md['source']}{', ' + who if who else ''})"),
        *extra_head,
        ("samples", samples),
        (
            "gaps",
            f"EMG {rec.emg_gaps.describe()}; device {rec.device_gaps.describe()}; "
            f"the filter restarts after EMG gaps > {restart}",
        ),
        ("filter", f"Ts = {c.ts:g} samples ({1e3 * c.ts / c.emg_rate_hz:g} ms)"),
        (
            "polynomial",
            f"degrees {tuple(c.degrees)} in ({', '.join(names)}), "
            f"{report.n_coefficients} coefficients",
        ),
        (
            "fit",
            f"R² {report.r2:.3f}, cross-validated R² {c.cv_r2:.3f} "
            f"({CV_FOLDS} folds of interleaved {CV_BLOCK_S:g} s blocks, "
            f"{c.cv_tested_fraction:.0%} of the rows inside the other folds' range), "
            f"residual RMS {report.residual_rms:.4g} {c.n_emg_unit}, "
            f"condition number {report.condition_number:.3g}",
        ),
        (
            "explored box",
            ", ".join(
                f"{v} {1e3 * a:+.1f}..{1e3 * b:+.1f}"
                for v, a, b in zip(names, c.box_lower, c.box_upper, strict=True)
            )
            + " mm",
        ),
        (
            "critical points",
            f"{len(c.critical_points)} in the box"
            + ("" if c.search_complete else " (search not proved complete)"),
        ),
    ]
    for p in c.critical_points:
        rows.append((f"  {p.kind}", f"{_mm(p.point, names)}, N_EMG {p.value:.4g}"))
    m = c.minimum
    how = "interior minimum" if m.interior else "box-constrained minimum (no interior one)"
    rows.append(("least-effort point", f"{_mm(m.point, names)}, N_EMG {m.value:.4g}, {how}"))
    if "y" not in names:
        rows.append(("circle height", f"y = {1e3 * c.circle_height_m:+.1f} mm (mean recorded)"))
    for label, circ in (
        ("circle (paper, sec. 6)", c.circle),
        ("circle (improved)", c.circle_improved),
    ):
        rows.append(
            (
                label,
                f"centre {_mm(circ.center, ('x', 'y', 'z'))}, r = {1e3 * circ.radius:.0f} mm"
                + ("" if circ.fits else " (does not fit the box)"),
            )
        )
        rows.extend(("  step", _step_text(s)) for s in circ.steps)
    return table(rows + extra)


def run(args: argparse.Namespace) -> int:
    from rehab_gym.characterization import characterize
    from rehab_gym.cli.convert import (
        check_input,
        conversion_json,
        conversion_rows,
        conversion_warnings,
        gaps_json,
        load_recording,
    )
    from rehab_gym.effort import save_polynomial
    from rehab_gym.physiology.emg_filter import DEFAULT_TS_SAMPLES

    check_input(args.file)
    save = args.save_polynomial
    check_not_input(args.plot, "--plot", args.file)
    check_not_input(save, "--save-polynomial", args.file)
    check_plot_path(args.plot)
    if save is not None:
        check_output_file(save, "--save-polynomial")  # a folder is named as such
        if save.suffix.lower() != ".json":
            raise UserError(f"--save-polynomial {save}: use a .json file name")
    rec, conv = load_recording(args.file, args)
    ts = DEFAULT_TS_SAMPLES if args.ts is None else args.ts
    c = characterize(rec, degree=args.degree, dims=args.dims, ts=ts)
    ts_note = default_ts_warning(rec.emg_rate_hz) if args.ts is None else None
    out = {
        "file": str(args.file),
        "source": rec.metadata["source"],
        **characterization_json(c),
        "gaps": gaps_json(rec),
    }
    head: list[tuple[str, str]] = []
    notes: list[str] = []
    if conv is not None:
        out["xdf"] = conversion_json(conv)
        head = conversion_rows(conv)
        notes = conversion_warnings(conv)
    if ts_note is not None:
        notes.append(ts_note)
    extra: list[tuple[str, str]] = []
    if save is not None:
        make_parent_folder(save)
        save_polynomial(c.polynomial, save)
        out["polynomial_file"] = str(save)
        extra.append(("polynomial saved", str(save)))
    if args.plot is not None:
        from rehab_gym.plots.characterization import plot_characterization

        plot_characterization(c, args.plot, title=args.file.name)
        out["plot"] = str(args.plot)
        extra.append(("plot", str(args.plot)))
    out["warnings"] = [*notes, *c.warnings]
    if args.json:
        emit_json(out)
    else:
        print(_human(c, args.file, rec, extra, head), flush=True)
    for message in out["warnings"]:
        warn(message)
    return 0
