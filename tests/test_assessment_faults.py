"""Sensor faults in the recorded assessment (``run_assessment(faults=...)``, ``assess
--faults``) and what ``characterize`` does with them: lost packets and tip dropouts are
gaps in the file, a saturated channel is found and dropped, a lifted electrode reads the
patient's own sensor noise."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rehab_gym.assessment import run_assessment
from rehab_gym.characterization import SATURATED_RUN_S, characterize, saturated_rows
from rehab_gym.cli import main
from rehab_gym.faults import STUCK_COUNTS, FaultKind, SensorFaults
from rehab_gym.physiology.patient import get_patient
from rehab_gym.recording import Recording

PATIENT = "test-004"
DURATION = 20.0
#: one episode of each kind, of a known length; the lifted electrode loses all its gain
ONE_OF_EACH = SensorFaults(
    packet_loss=FaultKind(1.0, (0.1, 0.1)),
    lifted_electrode=FaultKind(1.0, (2.0, 2.0)),
    saturated_channel=FaultKind(1.0, (1.0, 1.0)),
    tip_dropout=FaultKind(1.0, (0.2, 0.2)),
    lifted_gain=0.0,
    lifted_noise=3.0,
)


@pytest.fixture(scope="module")
def recordings() -> tuple[Recording, Recording]:
    p = get_patient(PATIENT)
    clean = run_assessment(p, seed=4, duration=DURATION)
    return clean, run_assessment(p, seed=4, duration=DURATION, faults=ONE_OF_EACH)


def _arrived(clean: Recording, faulty: Recording) -> np.ndarray:
    """The clean recording's EMG rows whose packets arrived in the faulty one."""
    return np.isin(np.round(clean.emg_time_s, 9), np.round(faulty.emg_time_s, 9))


def test_faults_off_or_never_occurring_leave_the_recording_as_it_was() -> None:
    p = get_patient(PATIENT)
    plain = run_assessment(p, seed=2, duration=3.0)
    assert run_assessment(p, seed=2, duration=3.0, faults="off") == plain
    never = run_assessment(p, seed=2, duration=3.0, faults=SensorFaults())
    assert never.metadata.pop("faults")["lost_emg_samples"] == 0
    assert never == plain


def test_lost_packets_and_tip_dropouts_are_gaps_of_their_length(recordings) -> None:
    clean, faulty = recordings
    counts = faulty.metadata["faults"]
    assert counts["lost_emg_samples"] == 20 and counts["lost_device_samples"] == 200
    assert faulty.emg_time_s.size == clean.emg_time_s.size - 20
    assert faulty.device_time_s.size == clean.device_time_s.size - 200
    assert faulty.emg_gaps.count == 1 and faulty.emg_gaps.total_s == pytest.approx(0.1)
    assert faulty.device_gaps.count == 1 and faulty.device_gaps.total_s == pytest.approx(0.2)
    # the samples that did arrive carry their own times and positions, as recorded
    kept = np.isin(np.round(clean.device_time_s, 9), np.round(faulty.device_time_s, 9))
    assert np.array_equal(clean.tip_position_m[kept], faulty.tip_position_m)
    # the ground truth is the patient's, not the sensors'
    assert faulty.metadata["effort_truth_mean"] == clean.metadata["effort_truth_mean"]


def test_a_saturated_channel_reads_its_rail_and_a_lifted_one_its_sensor_noise(
    recordings,
) -> None:
    clean, faulty = recordings
    same = clean.emg_raw[_arrived(clean, faulty)]
    changed = np.flatnonzero((same != faulty.emg_raw).any(axis=0))
    assert changed.size == 2  # the other six channels are the clean ones, sample for sample
    rail = np.isin(faulty.emg_raw, (STUCK_COUNTS, -STUCK_COUNTS)).sum(axis=0)
    stuck = int(np.argmax(rail))
    lifted = int(changed[changed != stuck][0])
    # 1 s at 200 Hz, less the lost packets that fell in it
    at_rail = np.flatnonzero(np.abs(faulty.emg_raw[:, stuck]) == STUCK_COUNTS)
    assert faulty.metadata["faults"]["saturated_channel_samples"] == 200
    assert 180 <= at_rail.size <= 200 and np.ptp(faulty.emg_raw[at_rail, stuck]) == 0
    # gain 0: for 2 s the lifted channel reads the patient's offset plus 3x its sensor noise
    p = get_patient(PATIENT)
    window = np.flatnonzero(same[:, lifted] != faulty.emg_raw[:, lifted])
    t = faulty.emg_time_s[window]
    inside = (t >= t[0]) & (t <= t[0] + 2.0)
    x = faulty.emg_raw[window[inside], lifted].astype(float)
    assert x.size >= 300
    assert x.std() == pytest.approx(3.0 * p.emg_noise_counts, rel=0.12)
    assert x.mean() == pytest.approx(p.emg_offset_counts[lifted], abs=0.5)


def test_characterize_drops_the_saturated_rows_and_fits_the_rest(recordings) -> None:
    clean, faulty = recordings
    sat = saturated_rows(faulty.emg_raw, faulty.emg_rate_hz)
    rail = np.abs(faulty.emg_raw) == STUCK_COUNTS
    stuck = int(np.argmax(rail.sum(axis=0)))
    assert rail[:, stuck].sum() >= 180
    assert np.array_equal(sat, rail[:, stuck])  # exactly the stuck run, nothing else
    assert not saturated_rows(clean.emg_raw, clean.emg_rate_hz).any()
    c = characterize(faulty)
    use = c.data_use
    assert use is not None and use.saturated_rows == int(sat.sum())
    assert "dropped with a saturated channel" in use.describe()
    # the training rows are the others: none from the stuck run
    training_times = faulty.emg_time_s[~sat]
    assert c.training.shape[0] == use.training_rows <= training_times.size


def test_saturated_rows_is_a_run_at_the_rail_of_its_minimum_length() -> None:
    rng = np.random.default_rng(0)
    x = np.rint(rng.normal(0.0, 30.0, (400, 8))).clip(-128, 127)
    x[:, 7] = np.rint(rng.normal(0.0, 1.0, 400))  # a relaxed channel: many repeats of 0
    x[50:60, 2] = -127.0  # 10 samples (50 ms) at the rail: saturated
    x[200:209, 5] = 127.0  # 9 samples: too short
    x[300, 5] = -128.0  # a natural clip beyond the stuck value elsewhere in the channel
    x[100:140, 7] = 0.0  # 40 repeats of a value that is not the channel's rail
    n = round(SATURATED_RUN_S * 200)
    assert n == 10
    got = saturated_rows(x, 200.0)
    assert np.array_equal(np.flatnonzero(got), np.arange(50, 60))
    x[310:330, 5] = -127.0  # 0.99 of the channel's largest magnitude, 128: its rail
    assert np.flatnonzero(saturated_rows(x, 200.0)).tolist() == [
        *range(50, 60), *range(310, 330)
    ]  # fmt: skip


def test_assess_faults_on_the_command_line(capsys, tmp_path) -> None:
    path = tmp_path / "faulty.npz"
    args = ["assess", "--out", str(path), "--duration", "20", "--seed", "1"]
    assert main([*args, "--faults", "severe", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rec = Recording.load(path)
    assert out["faults"] == "severe" and out["duration_s"] == 20.0
    assert out["emg_samples"] == rec.emg_time_s.size == 4000 - out["lost_emg_samples"]
    assert out["device_samples"] == rec.device_time_s.size == 20000 - out["lost_device_samples"]
    assert out["lost_emg_samples"] + out["lifted_channel_samples"] > 0
    with pytest.raises(SystemExit) as exc:
        main([*args, "--faults", "heavy"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--faults" in err and len(err.strip().splitlines()) == 1
