"""The simulated armband: mixing, amplitude modulation, quantisation, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rehab_gym.physiology import emg
from rehab_gym.physiology.emg import COUNT_RANGE, Armband, mixing_matrix
from rehab_gym.physiology.muscles import MUSCLE_NAMES
from rehab_gym.physiology.patient import DEFAULT_PATIENT, get_patient


def record(armband: Armband, activation: np.ndarray, n: int) -> np.ndarray:
    return np.array([armband.sample(activation) for _ in range(n)])


def test_raw_samples_are_int8_counts_and_clip() -> None:
    band = Armband(DEFAULT_PATIENT, np.random.default_rng(0))
    raw = record(band, np.ones(8), 400)
    assert raw.dtype == np.int8 and raw.shape == (400, 8)
    assert raw.min() >= COUNT_RANGE[0] and raw.max() <= COUNT_RANGE[1]
    assert (np.abs(raw) == 127).any() or (raw == -128).any()  # full activation saturates


def test_amplitude_follows_activation() -> None:
    quiet = dataclasses.replace(DEFAULT_PATIENT, emg_noise_counts=0.0)
    levels = [0.05, 0.2, 0.5]
    amp = []
    for a in levels:
        band = Armband(quiet, np.random.default_rng(1))
        amp.append(np.abs(record(band, np.full(8, a), 2000).astype(float)).mean())
    assert amp[0] < amp[1] < amp[2]
    assert amp[2] / amp[1] == pytest.approx(2.5, rel=0.1)  # linear in activation


def test_each_channel_sees_its_nearest_muscle_most() -> None:
    w = mixing_matrix(0.0)
    biceps = MUSCLE_NAMES.index("biceps")
    assert int(np.argmax(w[:, biceps])) == 0  # electrode 0 sits over the biceps
    w_rot = mixing_matrix(2 * np.pi / 8)
    assert int(np.argmax(w_rot[:, biceps])) == 7  # the armband turned by one electrode


def test_mvc_amplitude_matches_the_signal() -> None:
    quiet = dataclasses.replace(DEFAULT_PATIENT, emg_noise_counts=0.0)
    band = Armband(quiet, np.random.default_rng(2))
    raw = record(band, np.full(8, 0.3), 4000).astype(float)  # low enough not to clip
    np.testing.assert_allclose(np.abs(raw).mean(axis=0), 0.3 * band.mvc_amplitude(), rtol=0.08)


def test_same_generator_state_same_signal() -> None:
    a = record(Armband(DEFAULT_PATIENT, np.random.default_rng(5)), np.full(8, 0.2), 300)
    b = record(Armband(DEFAULT_PATIENT, np.random.default_rng(5)), np.full(8, 0.2), 300)
    c = record(Armband(DEFAULT_PATIENT, np.random.default_rng(6)), np.full(8, 0.2), 300)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_the_samples_do_not_depend_on_the_carriers_block_size(monkeypatch) -> None:
    """The carriers are one stream through one filter state: the block size in which
    they are generated changes the cost, never a sample."""
    act = np.random.default_rng(1).uniform(0.0, 1.0, (3000, 8))
    out = []
    for block in (emg.BLOCK, 200, 7):
        monkeypatch.setattr(emg, "BLOCK", block)
        band = emg.Armband(get_patient("test-003"), np.random.default_rng(9))
        out.append(np.concatenate([band.samples(act[i : i + 20]) for i in range(0, 3000, 20)]))
    assert np.array_equal(out[0], out[1]) and np.array_equal(out[0], out[2])
