"""Map the device model's manipulability and compare its admissible region with Table 4.

A point is admissible when the elbow-up inverse kinematics reaches it inside the joint
ranges (with a margin) and its manipulability sqrt(det(J J^T)) (eq. 42) is at least a
fraction of the home position's.
"""

from __future__ import annotations

import argparse

from rehab_gym.cli.common import (
    add_output_arguments,
    check_plot_path,
    emit_json,
    positive_float,
    table,
)
from rehab_gym.workspace import DEFAULT_JOINT_MARGIN_RAD, DEFAULT_MIN_RELATIVE_MANIPULABILITY

NAME = "workspace"
HELP = "manipulability map of the device and its admissible region vs the paper's box"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--resolution", type=positive_float, default=0.005, metavar="M", help="grid step (m)"
    )
    p.add_argument(
        "--min-relative-manipulability",
        type=float,
        default=DEFAULT_MIN_RELATIVE_MANIPULABILITY,
        metavar="F",
        help=f"admissible: M >= F * M(home) (default {DEFAULT_MIN_RELATIVE_MANIPULABILITY})",
    )
    p.add_argument(
        "--joint-margin",
        type=float,
        default=DEFAULT_JOINT_MARGIN_RAD,
        metavar="RAD",
        help=f"admissible: this far from joint limits (default {DEFAULT_JOINT_MARGIN_RAD})",
    )
    add_output_arguments(p)


def run(args: argparse.Namespace) -> int:
    from rehab_gym import paper
    from rehab_gym.workspace import manipulability_map

    check_plot_path(args.plot)
    if not 0 <= args.min_relative_manipulability < 1:
        raise ValueError(
            f"--min-relative-manipulability must be in [0, 1), got "
            f"{args.min_relative_manipulability:g}"
        )
    try:
        wmap = manipulability_map(
            resolution=args.resolution,
            min_relative=args.min_relative_manipulability,
            joint_margin=args.joint_margin,
        )
    except ValueError as exc:  # the library's names, as the flags are
        message = str(exc).replace("joint_margin", "--joint-margin")
        raise ValueError(message.replace("min_relative", "--min-relative-manipulability")) from None
    box = paper.admissible_box()
    out: dict[str, object] = {
        "resolution_m": args.resolution,
        "min_relative_manipulability": args.min_relative_manipulability,
        "joint_margin_rad": args.joint_margin,
        "home_manipulability_m3": wmap.home_manipulability,
        "table4_box_m": {
            "x": [box.lower[0], box.upper[0]],
            "y": [box.lower[1], box.upper[1]],
            "z": [box.lower[2], box.upper[2]],
        },
        **wmap.compare_with_box(box),
    }
    if args.plot is not None:
        from rehab_gym.plots.workspace import plot_workspace

        plot_workspace(wmap, box, args.plot)
        out["plot"] = str(args.plot)
    if args.json:
        emit_json(out)
        return 0
    ext = out["admissible_extent_through_origin_m"]
    assert isinstance(ext, dict)
    rows = [
        ("home manipulability", f"{wmap.home_manipulability:.3e} m^3"),
        (
            "admissible",
            f"reachable, {args.joint_margin} rad from limits, "
            f"M >= {args.min_relative_manipulability} M(home)",
        ),
        ("Table 4 box admissible", f"{100 * out['box_admissible_fraction']:.1f} % of its volume"),
        ("Table 4 box reachable", f"{100 * out['box_reachable_fraction']:.1f} %"),
        ("Table 4 corners reachable", f"{out['box_corners_reachable']} of 8"),
        ("min M in box / M(home)", f"{out['box_min_relative_manipulability']:.3f}"),
    ]
    for axis in ("x", "y", "z"):
        lo, hi = ext[axis]
        blo, bhi = out["table4_box_m"][axis]  # type: ignore[index]
        rows.append(
            (
                f"admissible {axis} through origin",
                f"[{lo:+.3f}, {hi:+.3f}] m   (Table 4: [{blo:+.3f}, {bhi:+.3f}])",
            )
        )
    if "plot" in out:
        rows.append(("plot", str(out["plot"])))
    print(table(rows))
    return 0
