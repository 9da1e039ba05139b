"""The effort landscape and the oracle: the properties that make adaptation matter."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym.oracle import centre_region, effort_map, effort_maps, oracle_spread
from rehab_gym.physiology.patient import DEFAULT_PATIENT, patient_set


def test_centre_region_for_the_prescribed_radius() -> None:
    region = centre_region(0.05)
    np.testing.assert_allclose(region.lower, (-0.02, -0.06, -0.02), atol=1e-12)
    np.testing.assert_allclose(region.upper, (0.02, 0.07, 0.015), atol=1e-12)
    with pytest.raises(ValueError, match="does not fit"):
        centre_region(0.08)


def test_default_patient_landscape_makes_adaptation_matter(report) -> None:
    emap = effort_map(DEFAULT_PATIENT)
    best, worst = emap.oracle, emap.worst
    origin = emap.at((0.0, 0.0, 0.0))
    distance = float(np.linalg.norm(best.center)) * 1e3
    ratio = worst.effort_truth / best.effort_truth
    report(
        f"default patient: oracle at {np.round(np.array(best.center) * 1e3, 1)} mm, "
        f"{distance:.1f} mm from the origin; effort oracle {best.effort_truth:.4f}, origin "
        f"{origin.effort_truth:.4f}, worst {worst.effort_truth:.4f} (ratio {ratio:.2f})"
    )
    assert distance >= 15.0
    assert ratio >= 1.5
    assert best.effort_truth < origin.effort_truth
    assert emap.region.contains(np.array(best.center))
    # the observed N_EMG ranks the oracle below the worst circle too
    assert best.n_emg < worst.n_emg


def test_bad_grid_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 2 points"):
        effort_map(DEFAULT_PATIENT, grid=(1, 3, 3))


@pytest.mark.slow
def test_oracle_centres_differ_across_the_test_set(report) -> None:
    maps = effort_maps(patient_set("test"), jobs=2)
    spread = oracle_spread(maps)
    report(
        f"test set ({len(maps)} patients): oracle centres' mean distance from their mean "
        f"{spread.mean_distance_mm:.1f} mm; {spread.at_a_corner} at a corner of the centre "
        f"region, {spread.distinct_corners} distinct corners"
    )
    assert spread.mean_distance_mm >= 10.0
    # not all at one corner of the centre region
    assert spread.at_a_corner < len(maps) or spread.distinct_corners > 1
