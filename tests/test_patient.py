"""Patients: parameters, population sets, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rehab_gym.physiology.patient import (
    DEFAULT_PATIENT,
    PATIENT_SETS,
    POPULATION,
    Patient,
    get_patient,
    patient_set,
    sample_patient,
)


def test_same_seed_same_patient_and_distinct_seeds_differ() -> None:
    assert sample_patient(7) == sample_patient(7)
    assert sample_patient(7).fingerprint == sample_patient(7).fingerprint
    assert sample_patient(7) != sample_patient(8)
    assert sample_patient(7).fingerprint != sample_patient(8).fingerprint


def test_sets_are_fixed_disjoint_and_large_enough() -> None:
    assert PATIENT_SETS["test"][1] >= 20
    seeds = {name: set(range(b, b + n)) for name, (b, n) in PATIENT_SETS.items()}
    names = list(seeds)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert not seeds[a] & seeds[b]
    test = patient_set("test")
    assert len(test) == PATIENT_SETS["test"][1]
    assert get_patient("test-003") == test[3]
    assert len({p.fingerprint for p in test}) == len(test)
    assert get_patient("default") is DEFAULT_PATIENT


def test_sampled_values_follow_the_documented_distributions() -> None:
    pats = patient_set("train")
    h = np.array([p.height_m for p in pats])
    assert h.min() >= 1.5 and h.max() <= 1.95
    strength = np.array([np.mean(p.strength) for p in pats])
    lo, hi = POPULATION.strength_overall
    assert 0.8 * lo < strength.mean() < 1.2 * hi
    assert strength.std() > 0.1  # impairment differs between patients
    tone = np.array([p.flexor_tone for p in pats])
    assert POPULATION.flexor_tone[0] <= tone.min() and tone.max() <= POPULATION.flexor_tone[1]
    delays = np.array([p.feedback_delay_s for p in pats])
    assert POPULATION.feedback_delay_s[0] <= delays.min() <= delays.max() <= 0.06


@pytest.mark.parametrize(
    "pid, message",
    [("nobody", "unknown patient"), ("test-999", "has 24 patients"), ("wizard-001", "unknown")],
)
def test_unknown_patients_are_named(pid, message) -> None:
    with pytest.raises(ValueError, match=message):
        get_patient(pid)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"strength": (0.5,) * 3}, "strength needs 8"),
        ({"strength": (0.0,) * 8}, "strength factors"),
        ({"feedback_delay_s": 1.0}, "feedback delay"),
        ({"stiffness_hz": -1.0}, "positive"),
    ],
)
def test_invalid_patients_are_refused(change, message) -> None:
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(DEFAULT_PATIENT, **change)


def test_unknown_set() -> None:
    with pytest.raises(ValueError, match="unknown patient set"):
        patient_set("holdout")


def test_patient_is_a_record() -> None:
    d = DEFAULT_PATIENT.to_dict()
    assert Patient(**d) == DEFAULT_PATIENT
