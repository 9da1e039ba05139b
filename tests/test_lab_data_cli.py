"""A lab's own recordings through `rehab-gym characterize` and `rehab-gym convert`:
output paths, what the table says, and the warnings a reviewer asked for.

User errors are one line on stderr, exit status 2, before any work or write.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import rehab_gym.cli.convert as convert_module
from rehab_gym.plots.characterization import colorbar_extend
from rehab_gym.recording import Recording
from tests.conftest import main_status, one_line_error
from tests.test_lab_data_library import EMG_RATE, _session, helix_arrays, recording


@pytest.fixture(scope="module")
def rec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "rec.npz"
    recording().save(path)
    return path


@pytest.fixture(scope="module")
def xdf_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("xdf") / "session.xdf"
    _session(path, helix_arrays()["tip_position_m"] * 1e3, "mm")
    return path


def _no_work(monkeypatch) -> None:
    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("the input was read: the output path was not checked first")

    monkeypatch.setattr(convert_module, "load_recording", refuse)


# ---------------------------------------------------------------- 1: the input as output


@pytest.mark.parametrize("how", ["same", "symlink", "hardlink"])
@pytest.mark.parametrize("flag, suffix", [("--save-polynomial", ".json"), ("--plot", ".png")])
@pytest.mark.parametrize("kind", ["npz", "xdf"])
def test_an_output_that_is_the_input_is_refused_before_any_work(
    tmp_path, capsys, monkeypatch, rec_file, xdf_file, how, flag, suffix, kind
) -> None:
    source = tmp_path / f"victim.{kind}"
    source.write_bytes((rec_file if kind == "npz" else xdf_file).read_bytes())
    before = source.read_bytes()
    if how == "same":
        out = source
    else:
        out = tmp_path / f"other{suffix}"
        (out.symlink_to if how == "symlink" else out.hardlink_to)(source)
    _no_work(monkeypatch)
    line = one_line_error(
        capsys, main_status(["characterize", str(source), flag, str(out)]), "is the input file"
    )
    assert f"{flag} {out} is the input file {source}" in line
    assert source.read_bytes() == before


def test_convert_refuses_an_out_that_is_the_input(tmp_path, capsys, xdf_file) -> None:
    source = tmp_path / "session.npz"  # an XDF file by its content, named .npz
    source.write_bytes(xdf_file.read_bytes())
    link = tmp_path / "copy.npz"
    link.hardlink_to(source)
    before = source.read_bytes()
    for out in (source, link):
        one_line_error(
            capsys, main_status(["convert", str(source), "--out", str(out)]), "is the input file"
        )
    assert source.read_bytes() == before


def test_save_polynomial_takes_only_a_json_file_name(tmp_path, capsys, monkeypatch, rec_file):
    _no_work(monkeypatch)
    argv = ["characterize", str(rec_file), "--save-polynomial", str(tmp_path / "p.npz")]
    code = main_status(argv)
    one_line_error(capsys, code, "--save-polynomial", "use a .json file name")
    assert not (tmp_path / "p.npz").exists()


# ---------------------------------------------------------------- 18: missing folders


def test_save_polynomial_and_plot_make_their_missing_folders(tmp_path, capsys, rec_file) -> None:
    """As --plot and every other command's output do (assess, compare, population,
    probe-fit, video, train): --save-polynomial no longer refuses a missing folder."""
    poly, plot = tmp_path / "a" / "b" / "p.json", tmp_path / "c" / "d" / "p.png"
    argv = ["characterize", str(rec_file), "--save-polynomial", str(poly), "--plot", str(plot)]
    assert main_status(argv) == 0, capsys.readouterr().err
    assert json.loads(poly.read_text())["variables"] == ["x", "z", "y"]
    assert plot.stat().st_size > 10_000


def test_convert_makes_the_missing_folder_of_out(tmp_path, capsys, xdf_file) -> None:
    out = tmp_path / "new" / "sub" / "rec.npz"
    assert main_status(["convert", str(xdf_file), "--out", str(out)]) == 0, capsys.readouterr().err
    assert Recording.load(out).emg_time_s.size == helix_arrays()["emg_time_s"].size


# ---------------------------------------------------------------- 18: the colour bar


def test_colorbar_extend_marks_the_clipped_ends() -> None:
    values = np.arange(101.0)
    lo, hi = np.percentile(values, [2, 98])
    assert colorbar_extend(values, lo, hi) == "both"
    assert colorbar_extend(values, 0.0, hi) == "max"
    assert colorbar_extend(values, lo, 100.0) == "min"
    assert colorbar_extend(values, 0.0, 100.0) == "neither"


def test_the_figure_colorbar_shows_its_clipping(tmp_path, capsys, monkeypatch, rec_file):
    seen: list[str] = []
    original = Figure.colorbar

    def spy(self, mappable, *args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(kwargs.get("extend", "neither"))
        return original(self, mappable, *args, **kwargs)

    monkeypatch.setattr(Figure, "colorbar", spy)
    assert main_status(["characterize", str(rec_file), "--plot", str(tmp_path / "p.png")]) == 0
    assert seen == ["both"]  # the 2nd-98th percentile scale clips both ends


# ---------------------------------------------------------------- 3: a shifted frame


def test_a_shifted_frame_is_warned_about_in_characterize_and_convert(tmp_path, capsys) -> None:
    a = helix_arrays()
    shifted = a["tip_position_m"] + np.array([0.0, 0.0, -0.17])
    path = tmp_path / "shifted.npz"
    recording(tip_position_m=shifted).save(path)
    assert main_status(["characterize", str(path)]) == 0
    err = capsys.readouterr().err
    assert "warning: 100% of the tip positions lie outside the device's workspace" in err
    xdf = tmp_path / "shifted.xdf"
    _session(xdf, shifted * 1e3, "mm")
    assert main_status(["convert", str(xdf), "--out", str(tmp_path / "o.npz")]) == 0
    err = capsys.readouterr().err
    assert "warning: 100% of the tip positions lie outside the device's workspace" in err


# ---------------------------------------------------------------- 4, 5, 10: XDF


def test_convert_counts_the_nan_samples_it_leaves_out(tmp_path, capsys) -> None:
    a = helix_arrays()
    emg = a["emg_raw"].copy()
    emg[100:110, 2] = np.nan
    xdf = tmp_path / "nan.xdf"
    _session(xdf, a["tip_position_m"] * 1e3, "mm", emg)
    assert main_status(["convert", str(xdf), "--out", str(tmp_path / "o.npz"), "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["lost_samples"] == {"emg": 10, "position": 0}
    assert doc["gaps"]["emg"]["count"] == 1
    assert "warning: the EMG stream 'Myo' has 10 samples with NaN or inf" in captured.err


@pytest.mark.parametrize("command", ["convert", "characterize"])
def test_position_unit_cm_is_accepted(tmp_path, capsys, command) -> None:
    xdf = tmp_path / "cm.xdf"
    _session(xdf, helix_arrays()["tip_position_m"] * 100.0, "")
    extra = ["--out", str(tmp_path / "o.npz")] if command == "convert" else []
    assert main_status([command, str(xdf), "--position-unit", "cm", *extra]) == 0
    assert "cm (argument)" in capsys.readouterr().out


def test_metres_labelled_mm_are_refused_by_convert(tmp_path, capsys) -> None:
    xdf = tmp_path / "m_as_mm.xdf"
    _session(xdf, helix_arrays()["tip_position_m"], "mm")
    code = main_status(["convert", str(xdf), "--out", str(tmp_path / "o.npz")])
    one_line_error(capsys, code, "of the origin (read as mm)", "(check --position-unit")
    assert not (tmp_path / "o.npz").exists()


# ---------------------------------------------------------------- 8: a CSV file


def test_characterize_of_a_csv_file_says_what_to_do(tmp_path, capsys) -> None:
    path = tmp_path / "rec.csv"
    path.write_text("time_s,x_m\n0,0\n")
    code = main_status(["characterize", str(path)])
    one_line_error(capsys, code, "not an .npz (zip) archive", "rehab-gym convert")


# ---------------------------------------------------------------- 11: each stream's span


def test_the_samples_row_gives_each_streams_own_span(tmp_path, capsys) -> None:
    a = helix_arrays(20.0)
    short = {k: v for k, v in a.items() if k.startswith("emg")}
    keep = a["device_time_s"] < 10.0
    short["device_time_s"], short["tip_position_m"] = (
        a["device_time_s"][keep],
        a["tip_position_m"][keep],
    )
    path = tmp_path / "devshort.npz"
    recording(**short).save(path)
    assert main_status(["characterize", str(path)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("samples"))
    assert "4000 EMG at 200 Hz over 20.0 s, 10000 positions at 1000 Hz over 10.0 s" in row


# ---------------------------------------------------------------- 12: the default Ts


def test_the_default_ts_at_another_emg_rate_is_warned_about_once(tmp_path, capsys) -> None:
    path = tmp_path / "emg1k.npz"
    recording(**helix_arrays(emg_rate=1000.0), emg_rate_hz=1000.0).save(path)
    assert main_status(["characterize", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    expected = (
        "Ts is the default 10 samples, which is 10 ms at this recording's 1000 Hz EMG, not "
        "the paper's 50 ms (at the Myo's 200 Hz): give --ts 50 to keep 50 ms"
    )
    assert captured.err.count("warning: Ts is the default") == 1
    assert f"warning: {expected}" in captured.err
    assert expected in json.loads(captured.out)["warnings"]
    assert main_status(["characterize", str(path), "--ts", "10"]) == 0
    assert "Ts is the default" not in capsys.readouterr().err


def test_the_default_ts_at_200_hz_is_not_warned_about(capsys, rec_file) -> None:
    assert EMG_RATE == 200.0
    assert main_status(["characterize", str(rec_file)]) == 0
    captured = capsys.readouterr()
    assert "Ts = 10 samples (50 ms)" in captured.out and "Ts is the default" not in captured.err


# ---------------------------------------------------------------- 13: jitter


def test_a_jittered_recording_shows_no_gaps(tmp_path, capsys) -> None:
    a = helix_arrays()
    rng = np.random.default_rng(0)
    a["emg_time_s"] = a["emg_time_s"] + rng.uniform(-0.002, 0.002, a["emg_time_s"].size)
    path = tmp_path / "jitter.npz"
    recording(**a).save(path)
    assert main_status(["characterize", str(path)]) == 0
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("gaps"))
    assert "EMG no gaps" in row
