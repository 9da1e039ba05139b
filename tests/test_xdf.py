"""XDF import (`rehab_gym.xdf`, `rehab-gym convert`, `rehab-gym characterize SESSION.xdf`).

The sessions are written by the tests' own XDF writer (checked against pyxdf in
test_xdf_writer.py) from a known truth: recorder-clock times, device-frame positions in
metres and EMG. Each stream runs on its own clock, with the clock offsets a recorder
would have measured, jitter, dropped samples and unrelated streams beside them; the
converted recording must give back the truth.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from rehab_gym.characterization import training_rows
from rehab_gym.cli import main
from rehab_gym.recording import Recording
from rehab_gym.xdf import XdfConversion, XdfError, recording_from_xdf
from tests.xdf_writer import Stream, write_xdf

EMG_RATE, DEVICE_RATE = 200.0, 1000.0
EMG_JITTER_S, DEVICE_JITTER_S = 1e-3, 2e-4  # +-20 % of either interval
EMG_DROPS = ((1000, 1100), (2500, 2501))  # 0.5 s and one sample (5 ms) missing
DEVICE_DROPS = ((12000, 12040),)  # 40 ms missing
P_STAR = np.array([0.012, -0.02, 0.018])  # the EMG's least-effort point (x, y, z), m


@dataclass
class Truth:
    """A session on the recorder's clock: device-frame positions (m) and raw EMG."""

    device_time_s: np.ndarray
    tip_position_m: np.ndarray
    emg_time_s: np.ndarray
    emg_raw: np.ndarray


def _drop(n: int, drops: tuple[tuple[int, int], ...]) -> np.ndarray:
    keep = np.ones(n, dtype=bool)
    for a, b in drops:
        keep[a:b] = False
    return keep


def make_truth(
    duration: float = 60.0,
    *,
    emg_drops: tuple[tuple[int, int], ...] = EMG_DROPS,
    device_drops: tuple[tuple[int, int], ...] = DEVICE_DROPS,
    seed: int = 0,
) -> Truth:
    """The slow helix of test_characterization.py, jittered, with samples dropped.

    The raw EMG's amplitude is a quadratic of the position with its minimum at
    :data:`P_STAR`.
    """
    rng = np.random.default_rng(seed)
    n_dev, n_emg = round(duration * DEVICE_RATE), round((duration - 0.1) * EMG_RATE)
    td = np.arange(n_dev) / DEVICE_RATE + rng.uniform(-DEVICE_JITTER_S, DEVICE_JITTER_S, n_dev)
    te = 0.05 + np.arange(n_emg) / EMG_RATE + rng.uniform(-EMG_JITTER_S, EMG_JITTER_S, n_emg)
    r = 0.04 + 0.025 * np.sin(2 * np.pi * 3.3 * td / duration)
    pos = np.column_stack(
        [r * np.sin(0.5 * td), -0.06 + 0.12 * td / duration, r * np.cos(0.5 * td)]
    )
    pe = np.column_stack([np.interp(te, td, pos[:, j]) for j in range(3)])
    amplitude = 5.0 + ((pe - P_STAR) ** 2 * [4e4, 2e4, 3e4]).sum(axis=1)
    emg = (amplitude[:, None] * rng.standard_normal((te.size, 8))).astype(np.float32)
    kd, ke = _drop(td.size, device_drops), _drop(te.size, emg_drops)
    return Truth(td[kd], pos[kd], te[ke], emg[ke])


# device frame -> the ROS drivers' frame: (x, y, z)_ros = (x, -z, y)
TO_ROS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def clock(t: np.ndarray, a: float, drift: float) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Stream-clock stamps ``a + (1 + drift) t`` and the offsets measured every 2 s."""
    local = a + (1.0 + drift) * t
    probe = np.arange(0.0, t[-1] + 2.0, 2.0)
    probe_local = a + (1.0 + drift) * probe
    return local, list(zip(probe_local.tolist(), (probe - probe_local).tolist(), strict=True))


def write_session(
    path: Path,
    truth: Truth,
    *,
    unit: str = "mm",
    frame: str = "sdk",
    emg_clock: tuple[float, float] = (1000.0, 2e-5),
    device_clock: tuple[float, float] = (-30.0, -1e-5),
    before: list[Stream] | None = None,
    after: list[Stream] | None = None,
) -> Path:
    """Write ``truth`` as a LabRecorder session: each stream on its own clock, drifting."""
    te, emg_offsets = clock(truth.emg_time_s, *emg_clock)
    tp, dev_offsets = clock(truth.device_time_s, *device_clock)
    p = truth.tip_position_m @ (TO_ROS.T if frame == "ros" else np.eye(3))
    p = p * (1e3 if unit == "mm" else 1.0)
    name = {"mm": "millimeters", "m": "meters"}[unit]
    emg = Stream("Myo", "EMG", "float32", EMG_RATE, te, truth.emg_raw,
                 labels=tuple(f"emg{i}" for i in range(8)), units=("microvolts",) * 8,
                 clock_offsets=emg_offsets)  # fmt: skip
    device = Stream("Touch", "Position", "double64", DEVICE_RATE, tp, p, labels=("x", "y", "z"),
                    units=(name,) * 3, clock_offsets=dev_offsets)  # fmt: skip
    write_xdf(path, [*(before or []), emg, device, *(after or [])])
    return path


def imu(t0: float = 0.0) -> Stream:
    """An unrelated 3-channel stream (the armband's accelerometer), written first."""
    t = t0 + np.arange(200) / 50.0
    return Stream(
        "Myo IMU", "ACC", "float32", 50.0, t, np.ones((200, 3)), labels=("ax", "ay", "az")
    )


def markers() -> Stream:
    return Stream("Markers", "Markers", "string", 0.0, np.array([1.0, 15.0]), [["go"], ["stop"]])


@pytest.fixture(scope="module")
def truth() -> Truth:
    return make_truth()


@pytest.fixture(scope="module")
def short() -> Truth:
    return make_truth(6.0, emg_drops=(), device_drops=())


@pytest.fixture(scope="module")
def session(truth, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("xdf") / "session.xdf"
    return write_session(path, truth, before=[imu()], after=[markers()])


@pytest.fixture(scope="module")
def converted(session) -> XdfConversion:
    return recording_from_xdf(session)


def run_cli(args: list[str], capsys) -> tuple[int, str, str]:
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


# ------------------------------------------------------------------ conversion


def test_clock_offsets_applied_and_stamps_kept_as_recorded(converted, truth) -> None:
    conv = converted
    rec = conv.recording
    # EMG is trimmed to the device's span; every kept stamp is the truth's, jitter and all
    inside = (truth.emg_time_s >= truth.device_time_s[0]) & (
        truth.emg_time_s <= truth.device_time_s[-1]
    )
    np.testing.assert_allclose(rec.emg_time_s, truth.emg_time_s[inside], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rec.emg_raw, truth.emg_raw[inside])
    assert rec.emg_raw.dtype == np.float32 and rec.emg_unit == "microvolts"
    np.testing.assert_allclose(rec.device_time_s, truth.device_time_s, rtol=0, atol=1e-9)
    # not regularised: the stamps keep their jitter about the nominal grid
    grid = rec.emg_time_s[0] + np.arange(400) / EMG_RATE
    assert np.max(np.abs(rec.emg_time_s[:400] - grid)) > 0.5 * EMG_JITTER_S
    assert conv.trimmed == {"emg_before": 0, "emg_after": 0}
    assert rec.metadata["xdf"]["clock_offsets"] == {"emg": 31, "position": 31}  # every 2 s


@pytest.mark.parametrize(("unit", "frame"), [("mm", "sdk"), ("m", "ros"), ("mm", "ros")])
def test_positions_end_in_the_device_frame_in_metres(tmp_path, short, unit, frame) -> None:
    path = write_session(tmp_path / "s.xdf", short, unit=unit, frame=frame)
    rec = recording_from_xdf(path, frame=frame).recording
    np.testing.assert_allclose(rec.tip_position_m, short.tip_position_m, rtol=0, atol=1e-12)
    assert rec.metadata["xdf"]["position_unit"] == unit


def test_ros_frame_mapping_by_hand(tmp_path) -> None:
    """A ROS-frame point (10, -30, 20) mm is device (x, y, z) = (10, 20, 30) mm."""
    t, te = np.arange(300) / DEVICE_RATE, 0.05 + np.arange(40) / EMG_RATE
    ros = np.tile([10.0, -30.0, 20.0], (300, 1))
    streams = [
        Stream("Myo", "EMG", "float32", EMG_RATE, te, np.ones((40, 8))),
        Stream("Touch", "Position", "double64", DEVICE_RATE, t, ros, units=("mm",) * 3),
    ]
    write_xdf(tmp_path / "p.xdf", streams)
    rec = recording_from_xdf(tmp_path / "p.xdf", frame="ros").recording
    np.testing.assert_allclose(rec.tip_position_m[0], [0.010, 0.020, 0.030], rtol=0, atol=1e-15)
    sdk = recording_from_xdf(tmp_path / "p.xdf").recording
    np.testing.assert_allclose(sdk.tip_position_m[0], [0.010, -0.030, 0.020], rtol=0, atol=1e-15)


def test_default_choice_skips_unrelated_streams(converted) -> None:
    conv = converted
    md = conv.recording.metadata
    assert (md["emg_stream"], md["position_stream"]) == ("Myo", "Touch")
    assert md["source"] == "real" and md["converted_from"] == "session.xdf"
    assert md["xdf"]["other_streams"] == ["Myo IMU", "Markers"]
    assert [s.name for s in conv.others] == ["Myo IMU", "Markers"]
    assert md["xdf"]["reader"].startswith("pyxdf ")


def test_streams_chosen_by_name_or_type(tmp_path, short) -> None:
    te, offs = clock(short.emg_time_s, 1000.0, 2e-5)
    twin = Stream("Myo B", "EMG", "int8", EMG_RATE, te, np.zeros((te.size, 8)), clock_offsets=offs)
    path = write_session(tmp_path / "two.xdf", short, after=[twin])
    conv = recording_from_xdf(path, emg_stream="Myo B", position_stream="position")
    assert conv.emg.name == "Myo B" and conv.recording.emg_raw.dtype == np.int8
    assert conv.recording.emg_unit == "counts" and conv.position.name == "Touch"
    with pytest.raises(XdfError, match=r"--emg-stream 'emg' is ambiguous: 2 .*'Myo'.*'Myo B'"):
        recording_from_xdf(path, emg_stream="emg")


def test_gaps_are_reported_on_load(session, tmp_path, capsys) -> None:
    out = tmp_path / "rec.npz"
    code, stdout, _ = run_cli(["convert", str(session), "--out", str(out), "--json"], capsys)
    assert code == 0
    doc = json.loads(stdout)
    rec = Recording.load(out)
    eg, dg = rec.emg_gaps, rec.device_gaps
    # 100 and 1 EMG samples dropped: 0.5 s and 5 ms missing; 40 device samples: 40 ms
    assert eg.count == 2 and dg.count == 1
    assert eg.longest_s == pytest.approx(0.5, abs=2 * EMG_JITTER_S)
    assert eg.total_s == pytest.approx(0.505, abs=4 * EMG_JITTER_S)
    assert dg.longest_s == dg.total_s == pytest.approx(0.040, abs=2 * DEVICE_JITTER_S)
    assert doc["gaps"] == {"emg": eg.to_dict(), "device": dg.to_dict()}
    assert doc["emg_stream"]["name"] == "Myo" and doc["position_stream"]["name"] == "Touch"


def test_convert_writes_a_recording_that_loads_equal(session, converted, tmp_path, capsys) -> None:
    out = tmp_path / "rec.npz"
    code, stdout, err = run_cli(["convert", str(session), "--out", str(out)], capsys)
    assert code == 0 and err == ""
    for needle in ("EMG stream", "'Myo' (type EMG, 8 x float32 at 200 Hz", "device gaps",
                   "1 gap, 0.04", "frame sdk", "written"):  # fmt: skip
        assert needle in stdout
    assert Recording.load(out) == converted.recording


def test_characterize_xdf_in_one_step(session, converted, tmp_path, capsys) -> None:
    out = tmp_path / "rec.npz"
    assert main(["convert", str(session), "--out", str(out)]) == 0
    capsys.readouterr()
    code, direct, err = run_cli(["characterize", str(session), "--json"], capsys)
    assert code == 0 and err == ""
    code, via_npz, _ = run_cli(["characterize", str(out), "--json"], capsys)
    a, b = json.loads(direct), json.loads(via_npz)
    assert a["minimum"] == b["minimum"] and a["data_use"] == b["data_use"]
    assert a["xdf"]["emg_stream"]["name"] == "Myo" and "xdf" not in b
    # the known least-effort point, within the distance the tip moves in the kernel's
    # 0.1 s delay (about 3.3 mm; see test_characterization.py)
    m = a["minimum"]["point_m"]
    assert np.linalg.norm(np.array([m["x"], m["y"], m["z"]]) - P_STAR) < 3.5e-3
    assert a["minimum"]["interior"] and a["warnings"] == []
    use = a["data_use"]
    # the 0.5 s EMG gap restarts the filter, the one-sample gap does not
    assert use["filter_segments"] == 2 and use["dropped_warmup_after_gaps_samples"] == 50
    # rows inside the 40 ms device gap have no position: count them from the times
    rec = converted.recording
    i = int(np.argmax(np.diff(rec.device_time_s)))
    lo, hi = rec.device_time_s[i], rec.device_time_s[i + 1]
    inside = np.count_nonzero((rec.emg_time_s > lo) & (rec.emg_time_s < hi))
    assert use["dropped_no_position_samples"] == inside > 5


def test_training_rows_after_a_restart_ignore_the_samples_before(converted) -> None:
    from rehab_gym.physiology import emg_norm, kernel_filter_direct

    rec = converted.recording
    rows = training_rows(rec)
    (start,) = rows.segment_starts[1:]
    assert rec.emg_time_s[start] - rec.emg_time_s[start - 1] > 0.5  # after the 0.5 s gap
    after = rows.index >= start
    direct = emg_norm(kernel_filter_direct(rec.emg_raw[start:]))
    np.testing.assert_allclose(rows.mc[after, 3], direct[rows.index[after] - start], rtol=1e-9)
    assert rows.index[after].min() == start + rows.warmup


# ------------------------------------------------------------------ errors


def _file(tmp_path: Path, streams: list[Stream]) -> Path:
    path = tmp_path / "bad.xdf"
    write_xdf(path, streams)
    return path


def _emg(name: str = "Myo", channels: int = 8, kind: str = "EMG", t0: float = 0.05) -> Stream:
    t = t0 + np.arange(400) / EMG_RATE
    return Stream(name, kind, "float32", EMG_RATE, t, np.ones((400, channels)))


def _pos(
    name: str = "Touch", kind: str = "Position", channels: int = 3, unit: str = "mm", at=0.0
) -> Stream:
    t = np.arange(2200) / DEVICE_RATE
    units = (unit,) * channels if unit else ()
    return Stream(
        name, kind, "double64", DEVICE_RATE, t, np.full((2200, channels), at), units=units
    )


ERRORS = [
    ([_pos(), markers()], (), "no EMG stream"),
    (
        [_emg(channels=4), _pos()],
        (),
        "EMG stream 'Myo' (type EMG, 4 x float32 at 200 Hz, 400 samples) has 4",
    ),
    ([_emg("Myo A"), _emg("Myo B"), _pos()], (), "ambiguous EMG stream: 2 candidates 'Myo A'"),
    ([_emg(), _pos("Left", "Tracker"), _pos("Right", "Tracker")], (), "ambiguous position"),
    (
        [_emg(), _pos("Myo IMU", "ACC")],
        (),
        "('Myo IMU': of a type that is not a position); choose one with --position-stream",
    ),
    ([_emg(t0=1000.0), _pos()], (), "do not overlap in time"),
    ([_emg(), _pos(unit="")], (), "declares no usable unit"),
    ([_emg(), _pos()], ("--emg-stream", "Nope"), "no stream named or of type 'Nope'"),
    ([_emg(), _pos(), _pos("Grip", "Force", 1)], ("--position-stream", "Grip"), "has 1 channels"),
    (
        [_emg(), _pos(at=50.0)],
        ("--position-unit", "m"),
        "beyond its reach 0.27 m (+0.01 m) (check --position-unit",
    ),
]


@pytest.mark.parametrize(("streams", "extra", "needle"), ERRORS)
@pytest.mark.parametrize("command", ["convert", "characterize"])
def test_bad_sessions_are_one_line_exit_2(
    tmp_path, capsys, command, streams, extra, needle
) -> None:
    path = _file(tmp_path, streams)
    args = [
        command,
        str(path),
        *extra,
        *(["--out", str(tmp_path / "o.npz")] * (command == "convert")),
    ]
    code, out, err = run_cli(args, capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"rehab-gym {command}: error: {path}: ")
    assert needle in lines[0], lines[0]
    assert not (tmp_path / "o.npz").exists()


def test_position_unit_argument_overrides_a_wrong_declaration(tmp_path, capsys) -> None:
    """50 mm recorded but declared metres: read as 50 m it is out of reach; --position-unit
    mm reads it right and says so."""
    path = _file(tmp_path, [_emg(), _pos(unit="meters", at=50.0)])
    with pytest.raises(XdfError, match="beyond its reach"):
        recording_from_xdf(path)
    out = tmp_path / "o.npz"
    code, stdout, err = run_cli(
        ["convert", str(path), "--out", str(out), "--position-unit", "mm", "--json"], capsys
    )
    assert code == 0
    doc = json.loads(stdout)
    assert doc["position_unit"] == "mm" and doc["position_unit_from"] == "argument"
    assert "warning: the position stream 'Touch' declares m; read as mm (--position-unit)" in err
    np.testing.assert_array_equal(Recording.load(out).tip_position_m[0], [0.05, 0.05, 0.05])


def test_ambiguous_choice_lists_the_candidates(tmp_path) -> None:
    path = _file(tmp_path, [_emg(), _pos("Left", "Tracker"), _pos("Right", "Tracker")])
    with pytest.raises(XdfError) as info:
        recording_from_xdf(path)
    assert "'Left' (type Tracker, 3 x double64 at 1000 Hz, 2200 samples)" in str(info.value)
    assert "'Right' (type Tracker" in str(info.value) and "--position-stream" in str(info.value)


def _labelled_session(path: Path, truth: Truth, labels: tuple[str, ...]) -> Path:
    """``truth`` with its positions (mm) in a 3-channel stream whose channel ``k`` holds
    the axis ``labels[k]`` names (x, y or z)."""
    axis = ["xyz".index(lab[-1].lower()) for lab in labels]
    emg = Stream("Myo", "EMG", "float32", EMG_RATE, truth.emg_time_s, truth.emg_raw,
                 units=("microvolts",) * 8)  # fmt: skip
    mm = truth.tip_position_m[:, axis] * 1e3
    device = Stream("Touch", "Position", "double64", DEVICE_RATE, truth.device_time_s, mm,
                    labels=labels, units=("mm",) * 3)  # fmt: skip
    write_xdf(path, [emg, device])
    return path


@pytest.mark.parametrize("labels", [("x", "z", "y"), ("Z", "X", "Y"), ("pos_y", "pos_z", "pos_x")])
def test_a_3_channel_streams_axes_are_taken_by_their_labels(tmp_path, short, labels, capsys):
    """The paper's figures list positions as (x, z, y): a stream labelled so is read by
    its labels, not in channel order (which swapped y and z)."""
    path = _labelled_session(tmp_path / "xzy.xdf", short, labels)
    rec = recording_from_xdf(path).recording
    np.testing.assert_allclose(rec.tip_position_m, short.tip_position_m, atol=1e-12)
    numbers = [str(labels.index(lab) + 1) for lab in sorted(labels, key=lambda v: v[-1].lower())]
    out = tmp_path / "xzy.npz"
    assert main(["convert", str(path), "--out", str(out)]) == 0
    assert f"x, y, z from channels {', '.join(numbers)} (labelled" in capsys.readouterr().out


def test_an_armbands_accelerometer_is_never_taken_for_the_position(tmp_path, short) -> None:
    """The armband's 3-channel accelerometer (type ACC) beside a pose whose channels are
    not labelled: the pose is the position stream, and its channels are asked for."""
    acc = imu(float(short.device_time_s[0]))
    path = _pose_session(tmp_path / "acc_pose.xdf", short, ("",) * 7, ("mm",) * 7, [acc])
    with pytest.raises(XdfError, match=r"stream 'Touch' .* has 7 channels .*--position-channels"):
        recording_from_xdf(path)
    conv = recording_from_xdf(path, position_channels=["1", "2", "3"])
    assert conv.position.name == "Touch"
    np.testing.assert_allclose(conv.recording.tip_position_m, short.tip_position_m, atol=1e-9)


def test_not_xdf_and_npz_options(tmp_path, session, capsys) -> None:
    fake = tmp_path / "fake.xdf"
    fake.write_bytes(b"PK\x03\x04 not xdf")
    code, _, err = run_cli(["convert", str(fake), "--out", str(tmp_path / "o.npz")], capsys)
    assert code == 2 and "cannot read as XDF" in err
    rec = tmp_path / "rec.npz"
    assert main(["convert", str(session), "--out", str(rec)]) == 0
    capsys.readouterr()
    code, _, err = run_cli(["characterize", str(rec), "--frame", "ros"], capsys)
    assert code == 2 and "--frame: for XDF input only" in err


def _pose_session(
    path: Path, truth: Truth, labels: tuple[str, ...], units: tuple[str, ...], before=()
):
    """``truth`` with its positions (mm) in a 7-channel pose stream: x, y, z where
    ``labels`` puts them (the ROS drivers' PoseStamped as a bridge sends it: the position
    and an orientation quaternion), the quaternion (0, 0, 0, 1) in the other channels."""
    n = truth.device_time_s.size
    order = [i for i, lab in enumerate(labels) if lab in ("x", "y", "z", "pos_x", "pos_y", "pos_z")]
    order = order or [0, 1, 2]  # unlabelled: the position first, as the ROS message has it
    pose = np.zeros((n, 7))
    pose[:, 6 if 6 not in order else 3] = 1.0  # a unit quaternion, w last or among the rest
    pose[:, order] = truth.tip_position_m * 1e3
    emg = Stream("Myo", "EMG", "float32", EMG_RATE, truth.emg_time_s, truth.emg_raw,
                 units=("microvolts",) * 8)  # fmt: skip
    device = Stream("Touch", "Pose", "double64", DEVICE_RATE, truth.device_time_s, pose,
                    labels=labels, units=units)  # fmt: skip
    write_xdf(path, [*before, emg, device])
    return path


@pytest.mark.parametrize(
    "labels",
    [("x", "y", "z", "qx", "qy", "qz", "qw"), ("qx", "qy", "qz", "qw", "pos_x", "pos_y", "pos_z")],
)
def test_a_pose_streams_x_y_z_channels_are_found_by_their_labels(tmp_path, short, labels) -> None:
    units = tuple("mm" if lab in ("x", "y", "z") or lab.startswith("pos") else "" for lab in labels)
    path = _pose_session(tmp_path / "pose.xdf", short, labels, units)
    conv = recording_from_xdf(path)
    np.testing.assert_allclose(conv.recording.tip_position_m, short.tip_position_m, atol=1e-12)
    want = [lab for lab in labels if lab in ("x", "y", "z") or lab.startswith("pos")]
    assert conv.recording.metadata["xdf"]["position_channels"] == want
    assert conv.position_unit == "mm"  # the position channels' unit; the quaternion has none


def test_a_pose_without_labels_needs_its_channels_named(tmp_path, short, capsys) -> None:
    path = _pose_session(tmp_path / "pose.xdf", short, ("", "", "", "", "", "", ""), ("mm",) * 7)
    with pytest.raises(XdfError, match="name its x, y, z channels with --position-channels"):
        recording_from_xdf(path)  # found by no label
    with pytest.raises(XdfError, match=r"has 7 channels and none labelled x, y, z .*--position-ch"):
        recording_from_xdf(path, position_stream="Touch")  # chosen, but which channels?
    # the same channels by number: the positions come back
    rec = recording_from_xdf(path, position_channels=["1", "2", "3"]).recording
    np.testing.assert_allclose(rec.tip_position_m, short.tip_position_m, atol=1e-12)
    out = tmp_path / "pose.npz"
    assert main(["convert", str(path), "--out", str(out), "--position-channels", "1,2,3"]) == 0
    assert "x, y, z from channels 1, 2, 3" in capsys.readouterr().out
    assert main(["convert", str(path), "--out", str(out), "--position-channels", "1,9,3"]) == 2
    assert "'9' is neither a channel label" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["convert", str(path), "--out", str(out), "--position-channels", "1,2"])
    assert "needs 3 channels" in capsys.readouterr().err


def _info(labels: tuple[str, ...]):
    from rehab_gym.xdf import StreamInfo

    return StreamInfo(1, "Touch", "Pose", len(labels) or 3, "double64", 1000.0, 10, labels, ())


@pytest.mark.parametrize(
    "labels, want",
    [
        (("x", "y", "z", "qx", "qy", "qz", "qw"), (0, 1, 2)),
        (("qx", "qy", "qz", "qw", "pos_x", "pos_y", "pos_z"), (4, 5, 6)),
        (("X", "Y", "Z", "W"), None),  # a quaternion alone: no position in it
        (("x", "y", "z", "w", "qx", "qy", "qz"), None),  # whose is the w? ask
        (("qx", "qy", "qz", "w", "x", "y", "z"), None),
        (("acc_x", "acc_y", "acc_z", "temp"), None),  # an IMU is no position
        (("x", "z", "y"), (0, 2, 1)),  # three channels: by their labels too
        (("pos_z", "pos_x", "pos_y"), (1, 2, 0)),
        (("ch1", "ch2", "ch3"), (0, 1, 2)),  # labels that name no axis: in order
        ((), (0, 1, 2)),  # no labels
        (("ax", "ay", "az"), None),  # an accelerometer's, by its labels
        (("x", "y", "w"), None),  # an axis named, but not all three: ask
    ],
)
def test_a_pose_gives_its_position_channels_only_when_sure(labels, want) -> None:
    from rehab_gym.xdf import position_columns

    assert position_columns(_info(labels)) == want


def test_metres_labelled_centimetres_are_refused(tmp_path, short) -> None:
    # positions 0.3 m behind the origin, toward the device's shoulder (0.17 m behind it):
    # within reach as metres, and 3 to 4 mm from the origin read as centimetres
    far = short.tip_position_m + np.array([0.0, 0.0, -0.3])
    emg = Stream("Myo", "EMG", "float32", EMG_RATE, short.emg_time_s, short.emg_raw)
    device = Stream(
        "Touch",
        "Position",
        "double64",
        DEVICE_RATE,
        short.device_time_s,
        far,
        units=("centimeters",) * 3,
    )  # metres, labelled cm
    write_xdf(tmp_path / "cm.xdf", [emg, device])
    with pytest.raises(XdfError, match=r"\(read as cm\).*as if its values were in m"):
        recording_from_xdf(tmp_path / "cm.xdf")
    # the same values declared as metres are the truth
    rec = recording_from_xdf(tmp_path / "cm.xdf", position_unit="m").recording
    np.testing.assert_allclose(rec.tip_position_m, far, atol=1e-12)
