"""Import a lab session recorded as XDF (Lab Streaming Layer's format) into a recording.

:func:`recording_from_xdf` reads the file with pyxdf, picks an EMG stream and a position
stream, and returns a :class:`~rehab_gym.recording.Recording` (``source`` ``"real"``)
with the source streams named in its metadata (``emg_stream``, ``position_stream``; the
conversion's details under ``xdf``).

Stream choice. A stream is chosen by name or by type (a name matches first, exactly; a
type matches case-insensitively). Without a choice, the EMG stream is the numeric stream
of type ``EMG`` with 8 channels, and the position stream the numeric stream other than
it whose x, y, z channels are known (:func:`position_columns`: by their labels, in any
order; a 3-channel stream whose labels name no axis in order) or whose type is in
:data:`POSITION_TYPES` (a pose without labels: ``position_channels`` names its
channels); a stream of a type in :data:`NOT_POSITION_TYPES` (an armband's accelerometer)
is chosen only by name. When several remain, the one whose type is in
:data:`POSITION_TYPES` or whose channel labels are x, y, z. No EMG stream, a wrong
channel count, an ambiguous choice (the message lists the candidates) and streams that
do not overlap in time raise :class:`XdfError`, with one line naming the problem.

Time. pyxdf applies the clock offsets the recorder measured for each stream (its clock
synchronisation, a robust linear fit of offset against time, with clock-reset
handling), so both streams end on the recorder's clock. The time stamps are otherwise
kept as recorded: pyxdf's dejittering is off, because it fits one line through each
stretch of samples it does not split (it splits only at breaks over 1 s), which would
spread a short gap's missing time over its neighbours. The EMG is trimmed to the
position stream's time span (the position stream is kept whole, but for its lost
samples, below). A stream that declares
no rate (``nominal_srate`` 0) gets the rate of its median sample interval.

Units and frames. Positions end in the project's device frame, metres (x right, y up, z
toward the patient; origin the SDK's). ``position_unit`` (``"m"``, ``"cm"`` or ``"mm"``)
overrides the unit the stream's channels declare; one of the two is required. Positions
that all lie within :data:`MIN_POSITION_EXTENT_M` of the origin (metres read as
millimetres) are refused, as are positions beyond the device's reach (millimetres read
as metres). ``frame`` names the frame the stream's (x, y, z) channels are in
(:data:`FRAMES`):

* ``"sdk"`` -- the device SDK's (OpenHaptics ``HD_CURRENT_POSITION``): x right, y up,
  z toward the user, the device frame itself;
* ``"ros"`` -- the frame the public ROS drivers of the Phantom Omni / Touch publish
  (``omni_common``: ``position = (T[3][0], -T[3][2], T[3][1])`` of the SDK's transform
  ``T``): x right, y away from the user (toward the device), z up, the SDK's origin, so
  device ``(x, y, z) = (x_ros, z_ros, -y_ros)``.

Lost samples. A sample that holds NaN or inf in any channel (some recorders fill a lost
sample so) is taken for a lost sample: it is left out with its time stamp, so that it
makes a gap (:mod:`rehab_gym.recording`), and :attr:`XdfConversion.notes` counts them.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rehab_gym import __version__
from rehab_gym.paper import EMG_CHANNELS
from rehab_gym.recording import Recording, RecordingError, nonfinite_rows, order_problem

__all__ = [
    "EMG_TYPE",
    "FRAMES",
    "NOT_POSITION_TYPES",
    "POSITION_TYPES",
    "POSITION_UNITS",
    "StreamInfo",
    "XdfConversion",
    "XdfError",
    "is_xdf",
    "read_xdf_streams",
    "recording_from_xdf",
]

EMG_TYPE = "EMG"
"""The XDF stream type of an EMG stream (compared case-insensitively)."""
POSITION_TYPES = ("position", "mocap", "pose", "position3d")
#: stream types (lower case) that are not a position whatever their channels (an
#: armband's or a phone's motion sensors, other biosignals, event markers): never chosen
#: as the position stream unless named with ``--position-stream``
NOT_POSITION_TYPES = (
    "acc", "accel", "accelerometer", "acceleration", "gyr", "gyro", "gyroscope", "imu",
    "mag", "magnetometer", "orientation", "quaternion", "euler", "emg", "eeg", "exg", "ecg",
    "eog", "markers",
)  # fmt: skip
"""Stream types (lower case) that mark a 3-channel stream as positions."""
POSITION_UNITS: dict[str, float] = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
"""Position units accepted, with their factor to metres."""
_UNIT_NAMES = {
    name: unit
    for unit, names in {
        "m": ("m", "meter", "meters", "metre", "metres"),
        "cm": ("cm", "centimeter", "centimeters", "centimetre", "centimetres"),
        "mm": ("mm", "millimeter", "millimeters", "millimetre", "millimetres"),
    }.items()
    for name in names
}
MIN_POSITION_EXTENT_M = 1e-3
"""Positions that all lie within this (1 mm) of the origin are refused: every point the
device reaches lies within 0.45 m of the SDK's origin (the shoulder is 0.17 m from it,
the reach 0.27 m), so metres read as millimetres all lie within 0.45 mm of it, and a
recording that never leaves a 1 mm ball about the origin explores nothing (the fit needs
10 mm in each dimension)."""
MAX_REACH_FROM_ORIGIN_M = 0.45
"""No point the device reaches lies farther than this from the SDK's origin (the
shoulder 0.17 m from it, the links' reach 0.27 m)."""
FRAMES: dict[str, tuple[tuple[float, float, float], ...]] = {
    "sdk": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "ros": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)),
}
"""Rotation from each frame's (x, y, z) to the device frame's: ``p_device = R @ p``."""
FRAME_MAPPINGS = {
    "sdk": "device (x, y, z) = (x_sdk, y_sdk, z_sdk)",
    "ros": "device (x, y, z) = (x_ros, z_ros, -y_ros)",
}
XDF_SUFFIXES = (".xdf", ".xdfz")


class XdfError(RecordingError):
    """An XDF file cannot be converted; the message names the problem in one line."""


@dataclass(frozen=True)
class StreamInfo:
    """What the converter knows of one XDF stream."""

    stream_id: int
    name: str
    type: str
    channel_count: int
    channel_format: str
    nominal_srate: float
    samples: int
    labels: tuple[str, ...]
    units: tuple[str, ...]

    @property
    def numeric(self) -> bool:
        return self.channel_format != "string"

    def describe(self) -> str:
        """E.g. ``'Myo' (type EMG, 8 x int8 at 200 Hz, 4000 samples)``."""
        rate = f"{self.nominal_srate:g} Hz" if self.nominal_srate > 0 else "irregular rate"
        return (
            f"{self.name!r} (type {self.type or '-'}, {self.channel_count} x "
            f"{self.channel_format} at {rate}, {self.samples} samples)"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "stream_id": self.stream_id,
            "name": self.name,
            "type": self.type,
            "channel_count": self.channel_count,
            "channel_format": self.channel_format,
            "nominal_srate_hz": self.nominal_srate,
            "samples": self.samples,
            "channel_labels": list(self.labels),
        }


@dataclass(frozen=True, eq=False)
class XdfConversion:
    """The result of :func:`recording_from_xdf`.

    Attributes:
        recording: The converted recording.
        emg: The EMG stream chosen.
        position: The position stream chosen.
        others: The file's other streams.
        position_unit: ``"m"`` or ``"mm"``.
        position_unit_from: ``"argument"`` or ``"stream"``.
        frame: A key of :data:`FRAMES`.
        trimmed: EMG samples cut before and after the position stream's span.
        lost: Samples left out because they hold NaN or inf, per stream
            (``"emg"``, ``"position"``).
        reader_messages: pyxdf's warnings and errors while reading, one line each.
        notes: The converter's own remarks (e.g. a unit argument overriding the stream's).
    """

    recording: Recording
    emg: StreamInfo
    position: StreamInfo
    others: tuple[StreamInfo, ...]
    position_unit: str
    position_unit_from: str
    frame: str
    trimmed: dict[str, int]
    reader_messages: tuple[str, ...]
    notes: tuple[str, ...]
    lost: dict[str, int] | None = None


def is_xdf(path: str | Path) -> bool:
    """Whether ``path`` is an XDF file: by suffix (``.xdf``, ``.xdfz``, ``.xdf.gz``) or
    by its magic bytes ``XDF:``."""
    p = Path(path)
    suffixes = [s.lower() for s in p.suffixes]
    if p.suffix.lower() in XDF_SUFFIXES or suffixes[-2:] == [".xdf", ".gz"]:
        return True
    try:
        with p.open("rb") as fh:
            return fh.read(4) == b"XDF:"
    except OSError:
        return False


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage().strip().splitlines()
        self.lines.append(text[0] if text else record.levelname)


@contextlib.contextmanager
def _pyxdf_messages() -> Iterator[_Collect]:
    """Collect pyxdf's log warnings instead of letting them reach stderr."""
    log = logging.getLogger("pyxdf.pyxdf")
    handler = _Collect()
    old_propagate = log.propagate
    log.addHandler(handler)
    log.propagate = False
    try:
        yield handler
    finally:
        log.removeHandler(handler)
        log.propagate = old_propagate


def _first(info: dict[str, Any], key: str, default: str = "") -> str:
    value = info.get(key)
    if isinstance(value, list) and value and isinstance(value[0], str):
        return value[0].strip()
    return default


def _channels(info: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``desc/channels/channel`` entries of a stream header (empty if none)."""
    try:
        desc = info["desc"][0]
        channels = desc["channels"][0]["channel"]
    except (KeyError, IndexError, TypeError):
        return []
    return [c for c in channels if isinstance(c, dict)]


def _stream_info(stream: dict[str, Any]) -> StreamInfo:
    info = stream["info"]
    channels = _channels(info)
    try:
        count = int(_first(info, "channel_count", "0"))
        srate = float(_first(info, "nominal_srate", "0"))
    except ValueError as exc:
        raise XdfError(f"a stream header is malformed ({exc})") from None
    return StreamInfo(
        stream_id=int(info.get("stream_id", 0)),
        name=_first(info, "name", "(unnamed)"),
        type=_first(info, "type"),
        channel_count=count,
        channel_format=_first(info, "channel_format", "?"),
        nominal_srate=srate if math.isfinite(srate) and srate > 0 else 0.0,
        samples=len(stream["time_stamps"]),
        labels=tuple(_first(c, "label") for c in channels),
        units=tuple(_first(c, "unit") for c in channels),
    )


def read_xdf_streams(
    path: str | Path,
) -> tuple[list[dict[str, Any]], list[StreamInfo], tuple[str, ...]]:
    """Read every stream of ``path`` with pyxdf, clock offsets applied, no dejittering.

    Returns:
        pyxdf's stream dicts, their :class:`StreamInfo`, and pyxdf's warnings.

    Raises:
        XdfError: The file cannot be read as XDF.
    """
    import pyxdf

    with _pyxdf_messages() as messages:
        try:
            streams, _ = pyxdf.load_xdf(
                str(path), synchronize_clocks=True, dejitter_timestamps=False
            )
        except Exception as exc:  # pyxdf raises bare Exception, OSError, struct.error, ...
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise XdfError(f"cannot read as XDF ({text})") from None
    # with dejittering off, this one only says that a stream has no clock offsets or had
    # clock resets, which recording_from_xdf reports in its own words
    lines = tuple(m for m in messages.lines if "Segments and clock-segments differ" not in m)
    return streams, [_stream_info(s) for s in streams], lines


def _listing(infos: Sequence[StreamInfo]) -> str:
    return ", ".join(i.describe() for i in infos) if infos else "none"


def _by_choice(infos: Sequence[StreamInfo], key: str, role: str, option: str) -> StreamInfo:
    named = [i for i in infos if i.name == key]
    found = named or [i for i in infos if i.type.lower() == key.lower()]
    if not found:
        raise XdfError(
            f"no stream named or of type {key!r} for {option} (streams: {_listing(infos)})"
        )
    if len(found) > 1:
        raise XdfError(
            f"{option} {key!r} is ambiguous: {len(found)} {role} candidates "
            f"{_listing(found)}; give a stream's name"
        )
    return found[0]


def _choose_emg(infos: Sequence[StreamInfo], key: str | None) -> StreamInfo:
    if key is not None:
        s = _by_choice(infos, key, "EMG", "--emg-stream")
    else:
        emg = [i for i in infos if i.type.lower() == EMG_TYPE.lower() and i.numeric]
        if not emg:
            raise XdfError(
                f"no EMG stream (a numeric stream of type {EMG_TYPE!r}); streams: "
                f"{_listing(infos)}; choose one with --emg-stream NAME"
            )
        right = [i for i in emg if i.channel_count == EMG_CHANNELS]
        if not right:
            raise XdfError(
                f"the EMG stream {emg[0].describe()} has {emg[0].channel_count} channels, "
                f"expected {EMG_CHANNELS}"
                + (f" (other EMG streams: {_listing(emg[1:])})" if len(emg) > 1 else "")
            )
        if len(right) > 1:
            raise XdfError(
                f"ambiguous EMG stream: {len(right)} candidates {_listing(right)}; "
                "choose one with --emg-stream NAME"
            )
        s = right[0]
    if not s.numeric:
        raise XdfError(f"the EMG stream {s.describe()} holds strings, not samples")
    if s.channel_count != EMG_CHANNELS:
        raise XdfError(
            f"the EMG stream {s.describe()} has {s.channel_count} channels, expected {EMG_CHANNELS}"
        )
    return s


def position_columns(i: StreamInfo) -> tuple[int, int, int] | None:
    """The channels of stream ``i`` that hold x, y and z, or ``None``: the channels
    labelled x, y and z (case-insensitive, in any order), alone or after a prefix starting
    ``pos`` (``pos_x``, ``position.x``), a set whose prefix also labels a ``w`` channel
    being a quaternion's (``qx``, ``qy``, ``qz``, ``qw``); of a 3-channel stream whose
    labels name no axis (none, or ``ch1`` ...), its three channels in order. Anything
    less sure (``acc_x``; a lone ``w`` beside a prefixed set) is for
    ``--position-channels``."""
    labels = [x.strip().lower() for x in i.labels]
    if len(labels) != i.channel_count:
        return (0, 1, 2) if i.channel_count == 3 and not any(labels) else None
    found = []
    for prefix in sorted({x[:-1] for x in labels if x and x[-1] in "xyz"}):
        names = [prefix + a for a in "xyz"]
        if not all(labels.count(n) == 1 for n in names) or prefix + "w" in labels:
            continue
        if prefix and (not prefix.startswith("pos") or "w" in labels):
            continue  # acc_x..., or a lone w that may be this set's: not surely a position
        found.append(tuple(labels.index(n) for n in names))
    if len(found) == 1:
        return found[0]  # type: ignore[return-value]
    if i.channel_count == 3 and not found and not any(x and x[-1] in "xyz" for x in labels):
        return (0, 1, 2)  # no label names an axis: the channels in order
    return None


def chosen_columns(i: StreamInfo, channels: Sequence[str]) -> tuple[int, int, int]:
    """The x, y, z channels of stream ``i`` named by ``channels`` (``--position-channels``):
    three labels (case-insensitive), or three channel numbers counted from 1."""
    if len(channels) != 3:
        raise XdfError(
            f"--position-channels needs 3 channels (x, y, z), got {len(channels)}: "
            f"{', '.join(channels)}"
        )
    labels = [x.strip().lower() for x in i.labels]
    cols = []
    for c in channels:
        key = c.strip().lower()
        if key in labels and labels.count(key) == 1:
            cols.append(labels.index(key))
        elif key.isdigit() and 1 <= int(key) <= i.channel_count:
            cols.append(int(key) - 1)
        else:
            shown = ", ".join(i.labels) if any(i.labels) else "none"
            raise XdfError(
                f"--position-channels {c!r} is neither a channel label of {i.name!r} "
                f"(labels: {shown}) nor a channel number 1..{i.channel_count}"
            )
    if len(set(cols)) != 3:
        raise XdfError(f"--position-channels names a channel twice: {', '.join(channels)}")
    return (cols[0], cols[1], cols[2])


def _looks_like_position(i: StreamInfo) -> bool:
    labels = tuple(x.lower() for x in i.labels)
    return i.type.lower() in POSITION_TYPES or sorted(labels) == ["x", "y", "z"]


def _choose_position(
    infos: Sequence[StreamInfo],
    key: str | None,
    emg: StreamInfo,
    channels: Sequence[str] | None = None,
) -> tuple[StreamInfo, tuple[int, int, int]]:
    rest = [i for i in infos if i.stream_id != emg.stream_id]
    if key is not None:
        s = _by_choice(rest, key, "position", "--position-stream")
    else:
        skipped = [i for i in rest if i.type.strip().lower() in NOT_POSITION_TYPES]
        three = [
            i for i in rest
            if i.numeric and i.samples >= 2 and i not in skipped
            and (position_columns(i) is not None or i.type.strip().lower() in POSITION_TYPES
                 or (channels is not None and i.channel_count >= 3))
        ]  # fmt: skip
        if not three:
            wide = any(i.numeric and i.channel_count >= 3 for i in rest)
            raise XdfError(
                f"no position stream (a numeric stream with 3 channels x, y, z, or a pose "
                f"with channels labelled x, y, z) besides the EMG; streams: {_listing(rest)}"
                + (
                    f" ({', '.join(repr(i.name) for i in skipped)}: of a type that is not a "
                    "position)"
                    if skipped
                    else ""
                )
                + "; choose one with --position-stream NAME"
                + (" and name its x, y, z channels with --position-channels" if wide else "")
            )
        if len(three) > 1:
            marked = [i for i in three if _looks_like_position(i)]
            if len(marked) != 1:
                raise XdfError(
                    f"ambiguous position stream: {len(three)} candidates {_listing(three)}; "
                    "choose one with --position-stream NAME"
                )
            three = marked
        s = three[0]
    if not s.numeric:
        raise XdfError(f"the position stream {s.describe()} holds strings, not samples")
    if channels is not None:
        return s, chosen_columns(s, channels)
    cols = position_columns(s)
    if cols is None:
        shown = ", ".join(s.labels) if any(s.labels) else "none"
        raise XdfError(
            f"the position stream {s.describe()} has {s.channel_count} channels and none "
            f"labelled x, y, z (labels: {shown}): name its x, y, z channels with "
            "--position-channels (labels, or numbers from 1)"
        )
    return s, cols


def _position_unit(
    s: StreamInfo, unit: str | None, cols: tuple[int, int, int] = (0, 1, 2)
) -> tuple[str, str, list[str]]:
    units = [s.units[c] for c in cols if c < len(s.units)]
    declared = {_UNIT_NAMES.get(u.lower()) for u in units if u}
    declared_unit = declared.pop() if len(declared) == 1 and None not in declared else None
    if unit is not None:
        if unit not in POSITION_UNITS:
            raise XdfError(
                f"position unit must be one of {', '.join(POSITION_UNITS)}, got {unit!r}"
            )
        notes = []
        if declared_unit is not None and declared_unit != unit:
            notes.append(
                f"the position stream {s.name!r} declares {declared_unit}; "
                f"read as {unit} (--position-unit)"
            )
        return unit, "argument", notes
    if declared_unit is None:
        shown = ", ".join(sorted({u for u in units if u})) or "none"
        raise XdfError(
            f"the position stream {s.name!r} declares no usable unit (channel units: "
            f"{shown}); give --position-unit mm, cm or m"
        )
    return declared_unit, "stream", []


def _rate(s: StreamInfo, t: NDArray[np.float64]) -> tuple[float, str]:
    if s.nominal_srate > 0:
        return s.nominal_srate, "nominal"
    dt = np.diff(t)
    return 1.0 / float(np.median(dt)), "median interval (the stream declares none)"


def _times(s: StreamInfo, stream: dict[str, Any]) -> NDArray[np.float64]:
    t = np.asarray(stream["time_stamps"], dtype=np.float64)
    if t.size < 2:
        raise XdfError(f"the stream {s.describe()} has fewer than 2 samples")
    period = 1.0 / s.nominal_srate if s.nominal_srate > 0 else None
    problem = order_problem(t, period)
    if problem is not None:
        raise XdfError(f"the time stamps of the stream {s.name!r} are {problem}")
    return t


def _clock_notes(role: str, s: StreamInfo, stream: dict[str, Any]) -> list[str]:
    if not stream.get("clock_times"):
        return [
            f"the {role} stream {s.name!r} has no clock offsets: its time stamps are taken "
            "as on the recorder's clock"
        ]
    resets = len(stream["info"].get("clock_segments", [])) - 1
    if resets > 0:
        return [
            f"pyxdf found {resets} clock reset(s) in the {role} stream {s.name!r} and "
            "synchronised each part apart"
        ]
    return []


def _emg_unit(s: StreamInfo, raw: NDArray[Any]) -> str:
    units = {u for u in s.units if u}
    if len(units) == 1:
        return units.pop()
    return "counts" if raw.dtype.kind in "iu" else "a.u."


def recording_from_xdf(
    path: str | Path,
    *,
    emg_stream: str | None = None,
    position_stream: str | None = None,
    position_unit: str | None = None,
    frame: str = "sdk",
    position_channels: Sequence[str] | None = None,
) -> XdfConversion:
    """Convert an XDF session into a recording (see the module docstring).

    Args:
        path: The ``.xdf`` (or ``.xdfz``) file.
        emg_stream: The EMG stream's name or type; default: the type-EMG 8-channel one.
        position_stream: The position stream's name or type; default: the 3-channel one.
        position_unit: ``"m"``, ``"cm"`` or ``"mm"``; default: the unit the position
            channels declare.
        frame: The position stream's frame, a key of :data:`FRAMES`.
        position_channels: The position stream's x, y, z channels, by label or by
            number from 1; default: all three of a 3-channel stream, or the ones
            labelled x, y, z (:func:`position_columns`).

    Returns:
        The :class:`XdfConversion`; its ``recording`` is valid (checked as any other).

    Raises:
        XdfError: The file cannot be converted (one line naming the problem).
    """
    p = Path(path)
    try:
        if frame not in FRAMES:
            raise XdfError(f"frame must be one of {sorted(FRAMES)}, got {frame!r}")
        streams, infos, messages = read_xdf_streams(p)
        emg = _choose_emg(infos, emg_stream)
        pos, cols = _choose_position(infos, position_stream, emg, position_channels)
        others = tuple(i for i in infos if i not in (emg, pos))
        unit, unit_from, notes = _position_unit(pos, position_unit, cols)
        es, ps = streams[infos.index(emg)], streams[infos.index(pos)]
        notes += _clock_notes("EMG", emg, es) + _clock_notes("position", pos, ps)
        te, tp = _times(emg, es), _times(pos, ps)
        e_data = np.asarray(es["time_series"])
        p_data = np.asarray(ps["time_series"])[:, list(cols)]  # x, y, z of a pose too
        lost = {"emg": _lost(e_data), "position": _lost(p_data)}
        for role, info, rows, t in (
            ("EMG", emg, lost["emg"], te),
            ("position", pos, lost["position"], tp),
        ):
            if rows.size:
                notes.append(
                    f"the {role} stream {info.name!r} has {rows.size} sample"
                    f"{'' if rows.size == 1 else 's'} with NaN or inf (the first at sample "
                    f"{int(rows[0])}, t = {t[rows[0]]:.3f} s): left out as lost samples (gaps)"
                )
        p_keep = np.ones(tp.size, bool)
        p_keep[lost["position"]] = False
        if np.count_nonzero(p_keep) < 2:
            raise XdfError(
                f"the position stream {pos.name!r} has fewer than 2 samples without NaN or inf"
            )
        tp, p_data = tp[p_keep], p_data[p_keep]
        e_finite = np.ones(te.size, bool)
        e_finite[lost["emg"]] = False
        if np.count_nonzero(e_finite) < 2:
            raise XdfError(
                f"the EMG stream {emg.name!r} has fewer than 2 samples without NaN or inf"
            )
        e_keep = (te >= tp[0]) & (te <= tp[-1]) & e_finite
        if np.count_nonzero(e_keep) < 2:
            raise XdfError(
                f"the EMG stream {emg.name!r} [{te[0]:.3f}, {te[-1]:.3f}] s and the position "
                f"stream {pos.name!r} [{tp[0]:.3f}, {tp[-1]:.3f}] s do not overlap in time "
                "(after the recorded clock offsets)"
            )
        (e_rate, e_rate_from), (p_rate, p_rate_from) = _rate(emg, te), _rate(pos, tp)
        rotation = np.asarray(FRAMES[frame])
        tip = np.asarray(p_data, dtype=np.float64) @ rotation.T * POSITION_UNITS[unit]
        _check_extent(pos, tip, unit)
        emg_raw = e_data[e_keep]
        trimmed = {
            "emg_before": int(np.count_nonzero(te < tp[0])),
            "emg_after": int(np.count_nonzero(te > tp[-1])),
        }
        xdf = {
            "reader": f"pyxdf {_pyxdf_version()}",
            "clock_offsets": {"emg": len(es["clock_times"]), "position": len(ps["clock_times"])},
            "emg": {**emg.to_dict(), "rate_from": e_rate_from},
            "position": {**pos.to_dict(), "rate_from": p_rate_from},
            "other_streams": [i.name for i in others],
            "position_channels": [
                pos.labels[c] if c < len(pos.labels) and pos.labels[c] else str(c + 1) for c in cols
            ],
            "position_channel_numbers": [c + 1 for c in cols],
            "position_unit": unit,
            "position_unit_from": unit_from,
            "frame": frame,
            "frame_mapping": FRAME_MAPPINGS[frame],
            "trimmed_samples": trimmed,
            "lost_samples": {k: int(v.size) for k, v in lost.items()},
        }
        metadata = {
            "source": "real",
            "emg_stream": emg.name,
            "position_stream": pos.name,
            "device": pos.name,
            "converted_from": p.name,
            "software_version": __version__,
            "xdf": xdf,
        }
        try:
            rec = Recording(
                device_time_s=tp,
                tip_position_m=tip,
                device_rate_hz=p_rate,
                emg_time_s=te[e_keep],
                emg_raw=emg_raw,
                metadata=metadata,
                emg_rate_hz=e_rate,
                emg_unit=_emg_unit(emg, emg_raw),
            )
        except RecordingError as exc:
            hint = " (check --position-unit and --frame)" if "reach" in str(exc) else ""
            raise XdfError(
                f"streams {emg.name!r} and {pos.name!r} do not make a valid recording: {exc}{hint}"
            ) from None
    except XdfError as exc:
        raise XdfError(f"{p}: {exc}") from None
    return XdfConversion(
        recording=rec,
        emg=emg,
        position=pos,
        others=others,
        position_unit=unit,
        position_unit_from=unit_from,
        frame=frame,
        trimmed=trimmed,
        reader_messages=messages,
        notes=tuple(notes),
        lost={k: int(v.size) for k, v in lost.items()},
    )


def _lost(data: NDArray[Any]) -> NDArray[np.intp]:
    """The samples (rows) of a stream's data that hold NaN or inf."""
    return nonfinite_rows(data) if data.ndim == 2 and data.shape[0] else np.zeros(0, np.intp)


def _check_extent(s: StreamInfo, tip: NDArray[np.float64], unit: str) -> None:
    """Refuse positions that never leave :data:`MIN_POSITION_EXTENT_M` of the origin,
    or, read as cm, :data:`MAX_REACH_FROM_ORIGIN_M` of it scaled to centimetres (metres
    labelled cm: every reachable point in metres lies within 4.5 mm once read as cm)."""
    extent = float(np.max(np.linalg.norm(tip, axis=1)))
    limit = MIN_POSITION_EXTENT_M
    if unit == "cm":
        limit = max(limit, MAX_REACH_FROM_ORIGIN_M * POSITION_UNITS["cm"])
    if extent < limit:
        larger = [u for u, f in POSITION_UNITS.items() if f > POSITION_UNITS[unit]]
        maybe = f", as if its values were in {' or '.join(larger)}" if larger else ""
        raise XdfError(
            f"every position of the stream {s.name!r} lies within {extent * 1e3:.3g} mm of "
            f"the origin (read as {unit}): too close for a hand moving the device{maybe} "
            "(check --position-unit and --frame)"
        )


def _pyxdf_version() -> str:
    import pyxdf

    return str(pyxdf.__version__)
