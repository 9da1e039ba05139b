"""A lab's own recordings through the library: what a reviewer met building and
characterising recordings of their own (`rehab_gym.recording`, `rehab_gym.characterization`,
`rehab_gym.xdf`).

Every expectation comes from the data the test wrote: the channel it zeroed, the offset
it added, the samples it removed, the NaN it put in, the time stamps it repeated.
"""

from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from rehab_gym import characterization as char_module
from rehab_gym import recording as rec_module
from rehab_gym.characterization import (
    CharacterizationError,
    characterize,
    flat_channels,
    outside_workspace,
    saturated_rows,
)
from rehab_gym.recording import Gaps, Recording, RecordingError
from rehab_gym.xdf import XdfError, recording_from_xdf
from tests.xdf_writer import Stream, write_xdf

EMG_RATE, DEVICE_RATE = 200.0, 1000.0
P_STAR = np.array([0.01, -0.01, 0.005])  # the EMG's least-effort point (x, y, z), m


def helix_arrays(
    duration: float = 20.0,
    *,
    emg_rate: float = EMG_RATE,
    emg_duration: float | None = None,
    flat_y: bool = False,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """A slow helix inside the Table 4 box, 20 to 60 mm in radius, and EMG whose amplitude
    is a quadratic of the position (minimum at :data:`P_STAR`)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / DEVICE_RATE)
    y = np.full(t.size, 0.01) if flat_y else -0.05 + 0.1 * t / duration
    r = 0.04 + 0.02 * np.sin(2 * np.pi * 3.3 * t / duration)
    pos = np.column_stack([r * np.sin(0.8 * t), y, r * np.cos(0.8 * t)])
    te = np.arange(0.0, (emg_duration or duration) - 1.0 / DEVICE_RATE, 1.0 / emg_rate)
    pe = np.column_stack([np.interp(te, t, pos[:, j]) for j in range(3)])
    amp = 5.0 + 3e4 * np.sum((pe - P_STAR) ** 2, axis=1)
    emg = amp[:, None] * rng.standard_normal((te.size, 8))
    return {"device_time_s": t, "tip_position_m": pos, "emg_time_s": te, "emg_raw": emg}


def recording(**arrays: np.ndarray | float) -> Recording:
    fields = {**helix_arrays(), **arrays}
    return Recording(
        device_time_s=fields["device_time_s"],
        tip_position_m=fields["tip_position_m"],
        device_rate_hz=fields.get("device_rate_hz", DEVICE_RATE),
        emg_time_s=fields["emg_time_s"],
        emg_raw=fields["emg_raw"],
        emg_rate_hz=fields.get("emg_rate_hz", EMG_RATE),
        metadata={"source": "real", "patient_id": "P01"},
    )


@pytest.fixture(scope="module")
def helix() -> Recording:
    return recording()


# ---------------------------------------------------------------- 2: a dead channel


def test_a_flat_channel_is_named_and_left_out_of_the_saturation_test(helix) -> None:
    emg = helix.emg_raw.copy()
    emg[:, 2] = 0.0  # channel 3 (column 2) dead
    rec = recording(emg_raw=emg)
    assert flat_channels(rec.emg_raw) == (2,)
    assert not saturated_rows(rec.emg_raw, EMG_RATE).any()
    c = characterize(rec)
    assert c.data_use is not None and c.data_use.flat_channels == (2,)
    assert c.data_use.saturated_rows == 0 and c.training.shape[0] == emg.shape[0] - 50
    assert (
        "EMG channel 3 is flat (every sample 0.0): it adds nothing to N_EMG; check its "
        "electrode" in c.warnings
    )
    assert c.data_use.to_dict()["flat_emg_channels"] == [3]


def test_a_flat_channel_at_an_offset_and_two_flat_channels(helix) -> None:
    emg = np.asarray(helix.emg_raw.round() + 2048, dtype=np.int32)
    emg[:, 0] = 2048  # a dead channel of an ADC centred at 2048
    emg[:, 6] = 2048
    c = characterize(recording(emg_raw=emg))
    assert c.data_use is not None and c.data_use.flat_channels == (0, 6)
    assert (
        "EMG channels 1, 7 are flat (every sample 2048): they carry no signal, only an "
        "offset in N_EMG; check their electrodes" in c.warnings
    )


@pytest.mark.parametrize("value", [0, 2048])
def test_every_channel_flat_is_refused_as_constant_n_emg(helix, value) -> None:
    rec = recording(emg_raw=np.full(helix.emg_raw.shape, value, dtype=np.int16))
    with pytest.raises(CharacterizationError, match=r"^N_EMG is constant") as info:
        characterize(rec)
    assert f"every sample {value}" in str(info.value) and "\n" not in str(info.value)


# ---------------------------------------------------------------- 3: a shifted frame


def test_a_recording_in_a_shifted_frame_is_accepted_but_warned_about(helix) -> None:
    """Positions measured from the device's shoulder (0.170 m behind the SDK's origin)
    stay within reach, so the recording loads (as REACH_TOL_M says), but none of them is
    in the device's workspace."""
    shifted = helix.tip_position_m + np.array([0.0, 0.0, -0.17])
    rec = recording(tip_position_m=shifted)  # accepted: within reach
    assert outside_workspace(shifted).all()
    assert not outside_workspace(helix.tip_position_m).any()
    frame = [w for w in characterize(rec).warnings if "workspace" in w]
    assert len(frame) == 1
    assert frame[0].startswith("100% of the tip positions lie outside the device's workspace")
    assert "check the positions' frame and origin" in frame[0]
    assert not [w for w in characterize(helix).warnings if "workspace" in w]


def test_reach_tolerance_docstring_says_what_the_check_does() -> None:
    doc = _constant_docstring(rec_module, "REACH_TOL_M")
    assert "a missing offset" not in doc  # it used to claim a missing offset is rejected
    assert "not rejected here" in doc


# ---------------------------------------------------------------- 5: NaN in the EMG


def test_nan_in_the_emg_is_counted_and_placed(helix) -> None:
    emg = helix.emg_raw.copy()
    emg[1000:1010, 3] = np.nan
    emg[2000, 5] = np.inf
    with pytest.raises(RecordingError) as info:
        recording(emg_raw=emg)
    msg = str(info.value)
    assert msg.startswith("emg_raw contains NaN or inf in 11 of 4000 samples, the first at")
    assert "sample 1000 (t = 5.0 s)" in msg and "leave those samples and their times out" in msg


# ---------------------------------------------------------------- 7: no overlap


def test_streams_that_do_not_overlap_in_time_are_named_as_such(helix) -> None:
    rec = recording(emg_time_s=helix.emg_time_s + 100.0)
    with pytest.raises(CharacterizationError) as info:
        characterize(rec)
    msg = str(info.value)
    assert "do not overlap in time" in msg and "too little left" not in msg
    assert "EMG stream [100.000, 119.995] s" in msg and "device stream [0.000, 19.999] s" in msg


# ---------------------------------------------------------------- 8: not an archive


def test_a_csv_file_is_refused_saying_what_to_do(tmp_path) -> None:
    path = tmp_path / "rec.csv"
    path.write_text("time_s,x_m,y_m,z_m\n0,0,0,0\n")
    with pytest.raises(RecordingError) as info:
        Recording.load(path)
    msg = str(info.value)
    assert "not an .npz (zip) archive" in msg
    assert "Recording from its data and save it" in msg and "rehab-gym convert" in msg
    assert "README: Recordings" in msg


def test_the_csv_example_for_the_readme_builds_a_recording(tmp_path, helix) -> None:
    """The example offered for the README: one time column for both streams at 200 Hz."""
    t = helix.emg_time_s
    pos = helix.emg_positions()
    emg = np.round(helix.emg_raw).clip(-128, 127)
    table = np.column_stack([t, pos, emg])
    header = "time_s,x_m,y_m,z_m," + ",".join(f"emg{i}" for i in range(1, 9))
    np.savetxt(tmp_path / "rec.csv", table, delimiter=",", header=header, comments="")

    data = np.loadtxt(tmp_path / "rec.csv", delimiter=",", skiprows=1)
    t = data[:, 0]
    Recording(
        device_time_s=t,
        tip_position_m=data[:, 1:4],  # (x, y, z), m, device frame
        device_rate_hz=200.0,
        emg_time_s=t,
        emg_raw=data[:, 4:12],
        emg_rate_hz=200.0,
        emg_unit="counts",
        metadata={"source": "real", "patient_id": "P01"},
    ).save(tmp_path / "rec.npz")

    back = Recording.load(tmp_path / "rec.npz")
    np.testing.assert_array_equal(back.tip_position_m, pos)
    np.testing.assert_array_equal(back.emg_raw, emg)


# ---------------------------------------------------------------- 9, 14: time stamps


def test_time_stamps_out_of_order_are_shown_as_plain_numbers(helix) -> None:
    t = helix.emg_time_s + 5000.0
    t[[500, 501]] = t[[501, 500]]
    with pytest.raises(RecordingError) as info:
        recording(emg_time_s=t)
    msg = str(info.value)
    assert "(samples 500, 501: 5002.505 -> 5002.5 s)" in msg and "np." not in msg
    assert "sort the samples by time" in msg


def test_repeated_time_stamps_say_how_to_give_each_sample_its_own(helix) -> None:
    """A packet of two samples with one time stamp, as a Myo sends them."""
    t = np.repeat(helix.emg_time_s[::2], 2)[: helix.emg_time_s.size]
    with pytest.raises(RecordingError) as info:
        recording(emg_time_s=t)
    msg = str(info.value)
    assert "emg_time_s is not strictly increasing (samples 0, 1: 0.0 -> 0.0 s)" in msg
    assert "give each sample its own time" in msg
    assert "spread the samples of a packet that share one time stamp at the sampling " in msg
    assert "(0.005 s)" in msg


@pytest.mark.parametrize(("scale", "unit"), [(1e3, "milliseconds"), (1e6, "microseconds")])
def test_time_stamps_in_the_wrong_unit_are_named_as_such(scale, unit) -> None:
    """Times in ms (or us) with the rate of their median interval (0.2 Hz, or 2e-4 Hz):
    no armband samples so slowly, so the recording is refused naming the unit; with the
    stream's true rate given, the mismatch names it too."""
    a = helix_arrays()
    te, td = a["emg_time_s"] * scale, a["device_time_s"] * scale
    with pytest.raises(RecordingError, match=f"outside the 10 Hz .. 100000 Hz.*{unit}"):
        recording(emg_time_s=te, device_time_s=td, emg_rate_hz=1 / np.median(np.diff(te)),
                  device_rate_hz=1 / np.median(np.diff(td)))  # fmt: skip
    with pytest.raises(RecordingError, match=f"implies .* Hz .*: are the time stamps in .*{unit}"):
        recording(emg_time_s=te, device_time_s=td)
    with pytest.raises(RecordingError, match=r"emg_rate_hz is 200000 Hz, outside .*another unit"):
        recording(emg_rate_hz=200e3)  # 200 Hz given as mHz


def test_a_rate_given_as_an_array_is_shown_plainly(helix) -> None:
    with pytest.raises(RecordingError, match=r"got \[1000\.0\]$"):
        recording(device_rate_hz=np.array([1000.0]))


def test_messages_of_these_modules_format_no_numpy_value_with_repr() -> None:
    """``{x!r}`` of a numpy number prints ``np.float64(...)``; only names and strings
    (stream names, units, user input) may be shown with ``!r``."""
    allowed = {
        "name",
        "key",
        "unit",
        "frame",
        "dims",
        "self.emg_unit",
        "self.name",
        "emg.name",
        "pos.name",
        "s.name",
        "info.name",
        "i.name",
        "c",  # a channel as the user named it (--position-channels)
        "EMG_TYPE",
        "FORMAT_NAME",
        "shown",
        "text",
        "md.get('source')",
    }
    for module in (rec_module, char_module, __import__("rehab_gym.xdf").xdf):
        found = set(re.findall(r"\{([^{}]+?)!r\}", inspect.getsource(module)))
        assert found <= allowed, (module.__name__, found - allowed)


# ---------------------------------------------------------------- 13: jitter


def _jittered(n: int, jitter_s: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.arange(n) / EMG_RATE + rng.uniform(-jitter_s, jitter_s, n)


@pytest.mark.parametrize("seed", range(5))
def test_two_ms_of_jitter_is_not_a_gap_and_a_missing_sample_still_is(seed) -> None:
    """+-2 ms at 200 Hz (0.4 of an interval): intervals of 1 to 9 ms, no sample missing;
    with samples 1000, 2500, 2501 removed, intervals of 6 to 14 ms and 11 to 19 ms there."""
    t = _jittered(4000, 0.002, seed)
    assert Gaps.find(t, EMG_RATE).count == 0
    keep = np.ones(4000, dtype=bool)
    keep[[1000, 2500, 2501]] = False
    gaps = Gaps.find(t[keep], EMG_RATE)
    np.testing.assert_array_equal(gaps.after, [999, 2498])  # 999|1001 and 2499|2502
    # one sample and two samples missing: 5 and 10 ms, whatever the jitter did
    np.testing.assert_allclose(gaps.missing_s, [0.005, 0.010], rtol=0, atol=1e-12)


def test_a_missing_sample_whose_interval_jitter_shortened_below_one_and_a_half() -> None:
    """Sample 1001 removed, 1000 late by 1.5 ms and 1002 early by 1.5 ms: the interval is
    7 ms (1.4 nominal intervals), which no interval threshold above 1.4 finds."""
    t = _jittered(4000, 0.002, 7)
    t[1000], t[1002] = 1000 / EMG_RATE + 0.0015, 1002 / EMG_RATE - 0.0015
    keep = np.ones(4000, dtype=bool)
    keep[1001] = False
    gaps = Gaps.find(t[keep], EMG_RATE)
    np.testing.assert_array_equal(gaps.after, [1000])
    assert gaps.missing_s[0] == pytest.approx(0.005)  # one 200 Hz sample


def test_a_jittered_device_stream_with_no_sample_missing_gives_every_emg_time_a_position() -> None:
    """+-0.4 interval of jitter on a 100 Hz device stream: no device sample is missing,
    so every EMG time within its span has a position (the old interval rule dropped the
    EMG rows inside its longest intervals while the gaps row said none)."""
    rng = np.random.default_rng(5)
    td = np.arange(2000) / 100.0 + rng.uniform(-0.004, 0.004, 2000)
    te = np.arange(0.05, 19.9, 1.0 / EMG_RATE)
    arrays = helix_arrays()
    pos = np.column_stack(
        [np.interp(td, arrays["device_time_s"], c) for c in arrays["tip_position_m"].T]
    )
    rec = recording(device_time_s=td, tip_position_m=pos, device_rate_hz=100.0, emg_time_s=te,
                    emg_raw=np.ones((te.size, 8)))  # fmt: skip
    assert rec.device_gaps.count == 0
    _, covered = rec.emg_position_coverage()
    assert covered.all()
    # and a device sample truly missing still leaves the EMG times beside it uncovered
    keep = np.ones(td.size, bool)
    keep[[700, 701, 702]] = False  # 30 ms missing, longer than the 5 ms EMG interval
    gappy = recording(device_time_s=td[keep], tip_position_m=pos[keep], device_rate_hz=100.0,
                      emg_time_s=te, emg_raw=np.ones((te.size, 8)))  # fmt: skip
    _, covered = gappy.emg_position_coverage()
    assert gappy.device_gaps.count == 1
    inside = (te > td[699]) & (te < td[703])
    assert not covered[inside].any() and covered[~inside].all()


def test_jitter_beyond_half_an_interval_falls_back_to_the_interval_rule() -> None:
    t = _jittered(4000, 0.003, 1)  # +-0.6 of an interval: the grid cannot hold
    gaps = Gaps.find(t, EMG_RATE)
    np.testing.assert_array_equal(gaps.after, np.flatnonzero(np.diff(t) > 1.5 / EMG_RATE))


def test_a_jittered_recording_reports_no_gaps(helix) -> None:
    te = _jittered(helix.emg_time_s.size, 0.002, 3)
    rec = recording(emg_time_s=te)
    assert rec.emg_gaps.count == 0
    assert characterize(rec).data_use.emg_gaps.count == 0


# ---------------------------------------------------------------- 15: a short recording


def test_a_short_vertical_recording_is_called_short_not_horizontal() -> None:
    arrays = helix_arrays(40.0)
    short = dict(arrays)
    keep_d, keep_e = arrays["device_time_s"] < 3.0, arrays["emg_time_s"] < 3.0
    short["device_time_s"] = arrays["device_time_s"][keep_d]
    short["tip_position_m"] = arrays["tip_position_m"][keep_d]
    short["emg_time_s"], short["emg_raw"] = arrays["emg_time_s"][keep_e], arrays["emg_raw"][keep_e]
    rec = recording(**short)  # the first 3 s of a 40 s climb of 0.1 m: 7.5 mm in y
    with pytest.raises(CharacterizationError) as info:
        characterize(rec)
    msg = str(info.value)
    assert msg.startswith("the recording does not explore y: it spans")
    assert "too short to explore the workspace; record longer" in msg
    assert "--dims xz" not in msg


def test_a_long_horizontal_recording_is_offered_the_xz_fit() -> None:
    rec = recording(**helix_arrays(20.0, flat_y=True))
    with pytest.raises(CharacterizationError, match=r"fit the x-z polynomial instead"):
        characterize(rec)


# ---------------------------------------------------------------- 16: docstrings


def _constant_docstring(module: object, name: str) -> str:
    """The string literal that follows the assignment of ``name`` in ``module``'s source."""
    tree = ast.parse(inspect.getsource(module))  # type: ignore[arg-type]
    body = tree.body
    for i, node in enumerate(body):
        targets = [t.id for t in getattr(node, "targets", []) if isinstance(t, ast.Name)]
        if isinstance(node, ast.Assign) and name in targets:
            nxt = body[i + 1]
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                return str(nxt.value.value)
            return ""
    raise AssertionError(f"{name} is not assigned in {module}")


def test_each_constant_has_its_own_docstring() -> None:
    assert "gaps" in _constant_docstring(char_module, "GAP_LOSS_WARN")
    assert "rail" in _constant_docstring(char_module, "RAIL_FRACTION")
    assert "gaps" not in _constant_docstring(char_module, "RAIL_FRACTION")


def test_the_poor_fit_docstring_quotes_the_documented_assessment(tmp_path) -> None:
    """`rehab-gym assess --patient default` (56 s, seed 0), characterised: the score the
    docstring of POOR_FIT_CV_R2 quotes."""
    from rehab_gym.assessment import run_assessment
    from rehab_gym.physiology.patient import get_patient

    doc = _constant_docstring(char_module, "POOR_FIT_CV_R2")
    quoted = float(re.search(r"assessment .*?scores (\d\.\d+)", doc, re.S).group(1))
    c = characterize(run_assessment(get_patient("default"), seed=0))
    assert round(c.cv_r2, 3) == quoted


# ---------------------------------------------------------------- 4, 5, 10: XDF


def _session(path: Path, positions: np.ndarray, unit: str, emg: np.ndarray | None = None) -> None:
    a = helix_arrays()
    emg = a["emg_raw"] if emg is None else emg
    streams = [
        Stream("Myo", "EMG", "float32", EMG_RATE, a["emg_time_s"], emg.astype(np.float32)),
        Stream(
            "Touch",
            "Position",
            "double64",
            DEVICE_RATE,
            a["device_time_s"],
            positions,
            labels=("x", "y", "z"),
            units=(unit,) * 3,
        ),
    ]
    write_xdf(path, streams)


def test_metres_labelled_millimetres_are_refused_at_conversion(tmp_path) -> None:
    truth = helix_arrays()["tip_position_m"]
    _session(tmp_path / "s.xdf", truth, "mm")  # metres, labelled mm: read 1000x too small
    with pytest.raises(XdfError) as info:
        recording_from_xdf(tmp_path / "s.xdf")
    msg = str(info.value)
    assert "lies within 0.0" in msg and "of the origin (read as mm)" in msg
    assert "as if its values were in m or cm" in msg
    assert msg.endswith("(check --position-unit and --frame)")
    conv = recording_from_xdf(tmp_path / "s.xdf", position_unit="m")
    np.testing.assert_allclose(conv.recording.tip_position_m, truth, rtol=0, atol=1e-15)


@pytest.mark.parametrize("label", ["cm", "centimeters", "Centimetres"])
def test_centimetres_are_a_position_unit(tmp_path, label) -> None:
    truth = helix_arrays()["tip_position_m"]
    _session(tmp_path / "s.xdf", truth * 100.0, label)
    conv = recording_from_xdf(tmp_path / "s.xdf")
    assert conv.position_unit == "cm" and conv.position_unit_from == "stream"
    np.testing.assert_allclose(conv.recording.tip_position_m, truth, rtol=1e-12, atol=1e-15)


def test_centimetres_by_argument(tmp_path) -> None:
    truth = helix_arrays()["tip_position_m"]
    _session(tmp_path / "s.xdf", truth * 100.0, "")
    with pytest.raises(XdfError, match="give --position-unit mm, cm or m"):
        recording_from_xdf(tmp_path / "s.xdf")
    conv = recording_from_xdf(tmp_path / "s.xdf", position_unit="cm")
    np.testing.assert_allclose(conv.recording.tip_position_m, truth, rtol=1e-12, atol=1e-15)


def test_nan_emg_samples_of_an_xdf_session_are_lost_samples(tmp_path) -> None:
    a = helix_arrays()
    emg = a["emg_raw"].copy()
    emg[100:110, 2] = np.nan  # 10 samples, 50 ms
    _session(tmp_path / "s.xdf", a["tip_position_m"] * 1e3, "mm", emg)
    conv = recording_from_xdf(tmp_path / "s.xdf")
    rec = conv.recording
    assert rec.emg_time_s.size == a["emg_time_s"].size - 10 and np.isfinite(rec.emg_raw).all()
    assert conv.lost == {"emg": 10, "position": 0}
    assert rec.metadata["xdf"]["lost_samples"] == {"emg": 10, "position": 0}
    assert rec.emg_gaps.count == 1 and rec.emg_gaps.total_s == pytest.approx(0.05, abs=1e-6)
    assert (
        "the EMG stream 'Myo' has 10 samples with NaN or inf (the first at sample 100, "
        "t = 0.500 s): left out as lost samples (gaps)" in conv.notes
    )


def test_one_stamp_late_by_more_than_half_an_interval_is_not_a_lost_sample() -> None:
    """All 4000 samples present; sample 2000 stamped 3 ms late (0.6 of an interval): its
    interval before is 8 ms, after 2 ms. On the grid it takes sample 2001's place, a
    step of two places followed by one of none: a misplaced stamp, not a gap."""
    t = _jittered(4000, 0.001, 4)
    t[2000] = 2000 / EMG_RATE + 0.003
    assert Gaps.find(t, EMG_RATE).count == 0


def test_positions_a_thousand_times_too_small_point_at_the_unit() -> None:
    """A recording converted before the conversion checked it: metres read as mm."""
    a = helix_arrays()
    rec = recording(tip_position_m=a["tip_position_m"] * 1e-3)
    with pytest.raises(CharacterizationError) as info:
        characterize(rec)
    assert "check the positions' unit (metres read as millimetres" in str(info.value)


def test_a_kernel_time_constant_too_short_for_floating_point_is_refused(helix) -> None:
    # 0.002 samples passed and the fit then blamed the electrodes: "N_EMG is constant"
    for ts in (0.002, 0.0999):
        with pytest.raises(CharacterizationError, match=r"Ts must be at least 0\.1 samples"):
            characterize(helix, ts=ts)
    assert characterize(helix, ts=0.1).cv_r2 is not None  # the bound itself is taken


def test_the_fit_and_the_environments_take_the_same_shortest_ts() -> None:
    from rehab_gym.characterization import MIN_TS_SAMPLES as FIT
    from rehab_gym.envs.session_env import MIN_TS_SAMPLES as ENV

    assert FIT == ENV
