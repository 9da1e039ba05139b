"""Convert a lab session recorded as XDF (Lab Streaming Layer) into a recording (.npz).

Reads the file with pyxdf, applies the recorded clock offsets, picks the EMG stream (by
default the stream of type EMG with 8 channels) and the position stream (by default the
one with 3 channels), converts the positions to the device frame in metres (--frame,
--position-unit) and writes the project's recording format with the source streams'
names in its metadata. Time stamps are kept as recorded (no dejittering); the gaps of
each stream are reported. Samples holding NaN or inf are left out as lost samples (gaps)
and counted in a warning. Positions in mm, cm or m (the channels' unit or
--position-unit); positions that never leave 1 mm of the origin (metres labelled mm) or
leave the device's reach (millimetres labelled m) are refused. `rehab-gym characterize
SESSION.xdf` does the same in one step.
Frames: sdk (OpenHaptics: x right, y up, z toward the user; the device frame) and ros
(the ROS Omni/Touch drivers' pose: x right, y away from the user, z up; device (x, y, z)
= (x_ros, z_ros, -y_ros)).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rehab_gym.cli.common import (
    UserError,
    add_output_arguments,
    check_not_input,
    check_output_file,
    emit_json,
    make_parent_folder,
    table,
    warn,
)

if TYPE_CHECKING:
    from rehab_gym.recording import Recording
    from rehab_gym.xdf import XdfConversion

NAME = "convert"
HELP = "convert an XDF session (EMG + device position streams) into a recording (.npz)"
DEFAULT_FRAME = "sdk"


def _channel_list(text: str) -> list[str]:
    """``--position-channels``: three channels, comma-separated."""
    channels = [c.strip() for c in text.split(",")]
    if len(channels) != 3 or not all(channels):
        raise argparse.ArgumentTypeError(
            f"needs 3 channels, x, y, z, comma-separated; got {text!r}"
        )
    return channels


def add_stream_arguments(p: argparse.ArgumentParser) -> None:
    """The XDF stream-choice options, shared with ``characterize``."""
    p.add_argument(
        "--emg-stream",
        metavar="NAME",
        help="EMG stream, by name or type (default: the type-EMG stream with 8 channels)",
    )
    p.add_argument(
        "--position-stream",
        metavar="NAME",
        help="position stream, by name or type (default: the stream with 3 channels, or "
        "a pose whose channels are labelled x, y, z)",
    )
    p.add_argument(
        "--position-channels",
        type=_channel_list,
        metavar="X,Y,Z",
        help="the position stream's x, y, z channels, by label or number from 1 (default: "
        "all three of a 3-channel stream, the ones labelled x, y, z of a pose)",
    )
    p.add_argument(
        "--position-unit",
        choices=("mm", "cm", "m"),
        help="unit of the position stream (default: the unit its channels declare)",
    )
    p.add_argument(
        "--frame",
        choices=("sdk", "ros"),
        default=None,
        help="frame of the position stream: sdk (OpenHaptics: x right, y up, z toward the "
        "user; default) or ros (the ROS Omni/Touch drivers: x right, y away from the "
        "user, z up)",
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, metavar="SESSION.xdf", help="XDF file (.xdf, .xdfz)")
    p.add_argument("--out", type=Path, required=True, metavar="REC.npz", help="recording to write")
    add_stream_arguments(p)
    add_output_arguments(p, plot=False)


def _xdf_options_given(args: argparse.Namespace) -> list[str]:
    names = ("emg_stream", "position_stream", "position_unit", "frame", "position_channels")
    return ["--" + n.replace("_", "-") for n in names if getattr(args, n, None) is not None]


def check_input(path: Path) -> None:
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a recording")


def load_recording(path: Path, args: argparse.Namespace) -> tuple[Recording, XdfConversion | None]:
    """A recording from ``path``: an XDF session (converted) or the project's ``.npz``."""
    from rehab_gym.recording import Recording
    from rehab_gym.xdf import is_xdf, recording_from_xdf

    check_input(path)
    if is_xdf(path):
        conv = recording_from_xdf(
            path,
            emg_stream=args.emg_stream,
            position_stream=args.position_stream,
            position_unit=args.position_unit,
            frame=args.frame or DEFAULT_FRAME,
            position_channels=args.position_channels,
        )
        return conv.recording, conv
    given = _xdf_options_given(args)
    if given:
        raise UserError(f"{', '.join(given)}: for XDF input only; {path} is not an XDF file")
    return Recording.load(path), None


def conversion_warnings(conv: XdfConversion) -> list[str]:
    return [*conv.notes, *(f"pyxdf: {m}" for m in conv.reader_messages)]


def conversion_json(conv: XdfConversion) -> dict[str, Any]:
    """What the ``--json`` documents say of an XDF conversion."""
    rec = conv.recording
    xdf = rec.metadata["xdf"]
    return {
        "emg_stream": conv.emg.to_dict(),
        "position_stream": conv.position.to_dict(),
        "other_streams": [s.to_dict() for s in conv.others],
        "clock_offsets": xdf["clock_offsets"],
        "position_channels": xdf["position_channels"],
        "position_unit": conv.position_unit,
        "position_unit_from": conv.position_unit_from,
        "frame": conv.frame,
        "frame_mapping": xdf["frame_mapping"],
        "trimmed_samples": conv.trimmed,
        "lost_samples": dict(conv.lost or {}),
    }


def gaps_json(rec: Recording) -> dict[str, Any]:
    return {"emg": rec.emg_gaps.to_dict(), "device": rec.device_gaps.to_dict()}


def conversion_rows(conv: XdfConversion) -> list[tuple[str, str]]:
    """Table rows describing an XDF conversion."""
    xdf = conv.recording.metadata["xdf"]
    offsets = xdf["clock_offsets"]
    tr = conv.trimmed
    picked = ""
    numbers = [str(c) for c in xdf["position_channel_numbers"]]
    if conv.position.channel_count != 3 or numbers != ["1", "2", "3"]:  # a pose, or reordered
        labels = xdf["position_channels"]
        named = f" (labelled {', '.join(labels)})" if labels != numbers else ""
        picked = f"x, y, z from channels {', '.join(numbers)}{named}; "
    rows = [
        ("EMG stream", f"{conv.emg.describe()}, {offsets['emg']} clock offsets"),
        (
            "position stream",
            f"{conv.position.describe()}, {offsets['position']} clock offsets; {picked}"
            f"{conv.position_unit} ({conv.position_unit_from}), frame {conv.frame}: "
            f"{xdf['frame_mapping']}",
        ),
    ]
    if conv.others:
        rows.append(("other streams", ", ".join(s.describe() for s in conv.others)))
    rows.append(
        (
            "trimmed",
            f"{tr['emg_before']} EMG samples before and {tr['emg_after']} after the "
            "position stream's span",
        )
    )
    return rows


def gap_rows(rec: Recording) -> list[tuple[str, str]]:
    return [
        ("EMG gaps", rec.emg_gaps.describe()),
        ("device gaps", rec.device_gaps.describe()),
    ]


def run(args: argparse.Namespace) -> int:
    from rehab_gym.characterization import workspace_warning
    from rehab_gym.xdf import is_xdf

    check_input(args.file)
    if not is_xdf(args.file):
        raise UserError(f"{args.file}: not an XDF file (.xdf, .xdfz, or one that starts XDF:)")
    out_path: Path = args.out
    check_output_file(out_path, "--out", (".npz",))
    check_not_input(out_path, "--out", args.file)
    rec, conv = load_recording(args.file, args)
    assert conv is not None
    make_parent_folder(out_path)
    rec.save(out_path)
    span = {
        "emg_span_s": [float(rec.emg_time_s[0]), float(rec.emg_time_s[-1])],
        "device_span_s": [float(rec.device_time_s[0]), float(rec.device_time_s[-1])],
    }
    notes = conversion_warnings(conv)
    frame = workspace_warning(rec)
    if frame is not None:
        notes.append(frame)
    if args.json:
        emit_json(
            {
                "file": str(args.file),
                "out": str(out_path),
                **conversion_json(conv),
                "emg_samples": int(rec.emg_time_s.size),
                "device_samples": int(rec.device_time_s.size),
                "emg_rate_hz": rec.emg_rate_hz,
                "device_rate_hz": rec.device_rate_hz,
                **span,
                "gaps": gaps_json(rec),
                "warnings": notes,
            }
        )
    else:
        e0, e1 = span["emg_span_s"]
        rows = [
            ("file", f"{args.file} (XDF, {1 + 1 + len(conv.others)} streams)"),
            *conversion_rows(conv),
            (
                "recording",
                f"{rec.emg_time_s.size} EMG samples at {rec.emg_rate_hz:g} Hz and "
                f"{rec.device_time_s.size} positions at {rec.device_rate_hz:g} Hz over "
                f"{e1 - e0:.2f} s (EMG {e0:.3f}..{e1:.3f} s on the recorder's clock)",
            ),
            *gap_rows(rec),
            ("written", str(out_path)),
        ]
        print(table(rows), flush=True)
    for message in notes:
        warn(message)
    return 0
