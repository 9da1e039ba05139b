"""Static optimisation of muscle activations against scipy's bounded least squares."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from rehab_gym.physiology.static_optimization import DEFAULT_MU, min_activation


def reference(a_mat, r, lower=0.0, mu=DEFAULT_MU):
    n = a_mat.shape[1]
    lo = np.full(n, lower)
    design = np.vstack([np.sqrt(mu) * a_mat, np.eye(n)])
    target = np.concatenate([np.sqrt(mu) * (r - a_mat @ lo), np.zeros(n)])
    return lo + lsq_linear(design, target, bounds=(0, 1 - lo), method="bvls", tol=1e-13).x


def cost(a_mat, r, a, lower=0.0, mu=DEFAULT_MU):
    return float(np.sum((a - lower) ** 2) + mu * np.sum((a_mat @ a - r) ** 2))


@pytest.mark.parametrize("lower", [0.0, 0.05])
def test_matches_scipy_on_random_problems(rng, lower) -> None:
    for _ in range(200):
        mask = rng.random((3, 8)) < 0.6
        a_mat = rng.choice([-1.0, 1.0], (3, 8)) * np.abs(rng.normal(size=(3, 8))) * 30 * mask
        r = rng.normal(size=3) * rng.choice([1.0, 10.0, 60.0])
        a = min_activation(a_mat, r, lower=lower)
        ref = reference(a_mat, r, lower)
        assert np.all(a >= lower - 1e-12) and np.all(a <= 1 + 1e-12)
        c, c_ref = cost(a_mat, r, a, lower), cost(a_mat, r, ref, lower)
        assert c <= c_ref * (1 + 1e-9) + 1e-12


def test_feasible_requests_are_met_and_antagonists_rest(rng) -> None:
    # one agonist/antagonist pair per joint
    a_mat = np.array(
        [[30.0, -30.0, 0, 0, 0, 0], [0, 0, 20.0, -25.0, 0, 0], [0, 0, 0, 0, 5.0, -8.0]]
    )
    r = np.array([3.0, -1.0, 0.2])
    a = min_activation(a_mat, r)
    np.testing.assert_allclose(a_mat @ a, r, atol=1e-3)
    assert a[1] == a[2] == a[5] == 0.0  # no pointless co-contraction
    np.testing.assert_allclose(a[[0, 3, 4]], [0.1, 0.04, 0.04], atol=1e-4)


def test_warm_start_gives_the_same_answer(rng) -> None:
    a_mat = rng.normal(size=(3, 8)) * 30
    warm = np.zeros(3)
    for _ in range(20):
        r = rng.normal(size=3) * 3
        np.testing.assert_allclose(
            min_activation(a_mat, r, warm_start=warm), min_activation(a_mat, r), atol=1e-9
        )


@pytest.mark.parametrize("lower", [0.0, 0.05])
def test_a_batch_solves_each_problem_as_if_alone(rng, lower) -> None:
    from rehab_gym.physiology.static_optimization import min_activation_batch

    for _ in range(20):
        k = int(rng.integers(1, 14))
        mask = rng.random((k, 3, 8)) < 0.6
        a_mat = rng.choice([-1.0, 1.0], (1, 3, 8)) * np.abs(rng.normal(size=(k, 3, 8))) * 30 * mask
        r = rng.normal(size=(k, 3)) * rng.choice([1.0, 10.0, 60.0], (k, 1))
        warm = rng.normal(size=3) * 0.01
        alone = np.array([min_activation(a_mat[i], r[i], lower=lower) for i in range(k)])
        batch = min_activation_batch(a_mat, r, lower=lower, warm_start=warm)
        assert batch.shape == (k, 8)
        np.testing.assert_allclose(batch, alone, atol=1e-7)
        assert np.all(batch >= lower - 1e-12) and np.all(batch <= 1.0 + 1e-12)
        for i in range(k):  # and each is scipy's minimum
            c, c_ref = (
                cost(a_mat[i], r[i], batch[i], lower),
                cost(a_mat[i], r[i], reference(a_mat[i], r[i], lower), lower),
            )
            assert c <= c_ref * (1 + 1e-9) + 1e-12
