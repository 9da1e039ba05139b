"""NestedPolynomial: evaluation, exact derivatives, batch/streaming fits, JSON storage."""

from __future__ import annotations

import json
import os
from itertools import product

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rehab_gym.effort import (
    FORMAT_NAME,
    NestedPolynomial,
    RecursiveNestedFit,
    cross_validated_r2,
    fit_nested_polynomial,
    interpolated_cv_r2,
    load_polynomial,
    polynomial_from_dict,
    polynomial_from_json,
    polynomial_to_json,
    save_polynomial,
)

FAST = settings(max_examples=25, deadline=None)


@st.composite
def polynomials(draw: st.DrawFn, max_d: int = 3, max_degree: int = 3) -> NestedPolynomial:
    d = draw(st.integers(1, max_d))
    degrees = [draw(st.integers(0, max_degree if d < 3 else 2)) for _ in range(d)]
    seed = draw(st.integers(0, 2**32 - 1))
    c = np.random.default_rng(seed).uniform(-2, 2, [n + 1 for n in degrees])
    return NestedPolynomial(c)


def naive(poly: NestedPolynomial, x: np.ndarray) -> np.ndarray:
    """Sum of c * prod(x_j ** e_j) over the terms, one monomial at a time."""
    return sum(c * np.prod(x ** np.array(e), axis=-1) for e, c in poly.terms())


def sample(poly: NestedPolynomial, n: int, seed: int, lo: float = -1.5, hi: float = 1.5):
    return np.random.default_rng(seed).uniform(lo, hi, (n, poly.ndim))


# --------------------------------------------------------------------------- evaluation
@FAST
@given(polynomials(), st.integers(0, 1000))
def test_horner_equals_naive_monomial_sum(poly: NestedPolynomial, seed: int) -> None:
    x = sample(poly, 20, seed)
    scale = np.abs(poly.coefficients).sum() * 1.5 ** sum(poly.degrees)
    np.testing.assert_allclose(poly(x), naive(poly, x), rtol=0, atol=1e-13 * scale)


@FAST
@given(polynomials(), st.integers(0, 1000))
def test_gradient_and_hessian_match_finite_differences(poly: NestedPolynomial, seed: int) -> None:
    x = sample(poly, 5, seed)
    h = 1e-5
    eye = np.eye(poly.ndim)
    fd_grad = np.stack([(poly(x + h * e) - poly(x - h * e)) / (2 * h) for e in eye], axis=-1)
    fd_hess = np.stack(
        [(poly.gradient(x + h * e) - poly.gradient(x - h * e)) / (2 * h) for e in eye], axis=-1
    )
    scale = np.abs(poly.coefficients).sum() * 1.5 ** sum(poly.degrees) * 9
    np.testing.assert_allclose(poly.gradient(x), fd_grad, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(poly.hessian(x), fd_hess, rtol=0, atol=1e-7 * scale)
    np.testing.assert_array_equal(poly.hessian(x), np.swapaxes(poly.hessian(x), -1, -2))


def test_known_polynomial_values_and_derivatives() -> None:
    # p = 1 + 2x + 3z + 4xz + 5x^2 z^2 in (x, z)
    c = np.zeros((3, 3))
    c[0, 0], c[1, 0], c[0, 1], c[1, 1], c[2, 2] = 1, 2, 3, 4, 5
    p = NestedPolynomial(c, ("x", "z"))
    x, z = 0.5, -2.0
    assert p([x, z]) == pytest.approx(1 + 2 * x + 3 * z + 4 * x * z + 5 * x**2 * z**2)
    np.testing.assert_allclose(
        p.gradient([x, z]), [2 + 4 * z + 10 * x * z**2, 3 + 4 * x + 10 * x**2 * z]
    )
    np.testing.assert_allclose(
        p.hessian([x, z]), [[10 * z**2, 4 + 20 * x * z], [4 + 20 * x * z, 10 * x**2]]
    )


def test_shapes_single_point_batches_and_scalars() -> None:
    p = NestedPolynomial(np.ones((3, 2, 2)))
    assert isinstance(p([0.1, 0.2, 0.3]), float)
    assert p.gradient([0.1, 0.2, 0.3]).shape == (3,)
    assert p.hessian([0.1, 0.2, 0.3]).shape == (3, 3)
    batch = np.zeros((4, 5, 3))
    assert p(batch).shape == (4, 5)
    assert p.gradient(batch).shape == (4, 5, 3)
    assert p.hessian(batch).shape == (4, 5, 3, 3)
    one_d = NestedPolynomial([1.0, 0.0, 1.0])
    assert one_d(2.0) == 5.0
    np.testing.assert_allclose(one_d(np.array([[0.0], [1.0]])), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        p([0.1, 0.2])


def test_constructor_validation_and_immutability() -> None:
    with pytest.raises(ValueError, match="finite"):
        NestedPolynomial([1.0, np.nan])
    with pytest.raises(ValueError, match="non-empty"):
        NestedPolynomial(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="variable names"):
        NestedPolynomial(np.ones((2, 2)), ("x",))
    with pytest.raises(ValueError, match="variable names"):
        NestedPolynomial(np.ones((2, 2)), "xz")
    with pytest.raises(ValueError, match="distinct"):
        NestedPolynomial(np.ones((2, 2)), ("x", "x"))
    p = NestedPolynomial(np.ones((2, 3)), ("x", "z"))
    assert p.degrees == (1, 2) and p.ndim == 2 and p.variables == ("x", "z")
    with pytest.raises(ValueError):
        p.coefficients[0, 0] = 5.0
    assert p == NestedPolynomial(np.ones((2, 3)), ("x", "z"))
    assert p != NestedPolynomial(np.ones((2, 3)), ("a", "b"))
    assert len(p.terms()) == 6 and p.terms()[5] == ((1, 2), 1.0)


@FAST
@given(polynomials(), st.integers(0, 1000))
def test_compose_affine_and_derivative(poly: NestedPolynomial, seed: int) -> None:
    rng = np.random.default_rng(seed)
    scale, offset = rng.uniform(0.2, 2, poly.ndim), rng.uniform(-1, 1, poly.ndim)
    u = sample(poly, 6, seed, -1, 1)
    q = poly.compose_affine(scale, offset)
    np.testing.assert_allclose(q(u), poly(offset + scale * u), atol=1e-11)
    for j in range(poly.ndim):
        np.testing.assert_allclose(poly.derivative(j)(u), poly.gradient(u)[:, j], atol=1e-12)


# --------------------------------------------------------------------------- batch fit
@FAST
@given(polynomials(), st.integers(0, 1000))
def test_fit_recovers_coefficients_of_noise_free_samples(poly: NestedPolynomial, seed: int) -> None:
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-3, 3, poly.ndim)
    width = rng.uniform(0.5, 3, poly.ndim)
    n = 3 * poly.coefficients.size + 10
    x = lo + width * rng.uniform(0, 1, (n, poly.ndim))
    fitted = fit_nested_polynomial(x, poly(x), poly.degrees)
    np.testing.assert_allclose(fitted.coefficients, poly.coefficients, rtol=1e-6, atol=1e-6)
    assert fitted.fit_report is not None and fitted.fit_report.rank == poly.coefficients.size


def test_fit_report_statistics() -> None:
    rng = np.random.default_rng(3)
    true = NestedPolynomial(rng.normal(size=(3, 3)), ("x", "z"))
    x = rng.uniform(-1, 1, (400, 2))
    exact = fit_nested_polynomial(x, true(x), 2, ("x", "z"))
    rep = exact.fit_stats
    assert rep is exact.fit_report and rep.method == "batch_svd"
    assert rep.n_samples == 400 and rep.n_coefficients == 9 and rep.rank == 9
    assert rep.r2 == pytest.approx(1.0, abs=1e-12) and rep.residual_rms < 1e-12
    assert 1.0 <= rep.condition_number < 100
    noisy = fit_nested_polynomial(x, true(x) + rng.normal(0, 0.1, 400), 2)
    assert 0.5 < noisy.fit_report.r2 < 1.0
    assert noisy.fit_report.residual_rms == pytest.approx(0.1, rel=0.15)
    assert noisy.variables == ("x1", "x2")


def test_fit_is_stable_far_from_the_origin() -> None:
    # Inputs in [100, 100.1]: the raw Vandermonde matrix has condition ~1e25 here.
    rng = np.random.default_rng(0)
    x = 100 + 0.1 * rng.uniform(0, 1, (50, 1))
    y = np.sin(30 * x[:, 0])
    fit = fit_nested_polynomial(x, y, 3)
    assert fit.fit_report.condition_number < 1e3
    ref = np.polynomial.Polynomial.fit(x[:, 0], y, 3)
    np.testing.assert_allclose(fit(x), ref(x[:, 0]), atol=1e-6)


def test_fit_degree_per_dimension_and_1d_input() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, (60, 2))
    assert fit_nested_polynomial(x, x[:, 0] ** 2 * x[:, 1], (2, 1)).coefficients.shape == (3, 2)
    t = np.linspace(0, 1, 10)
    np.testing.assert_allclose(fit_nested_polynomial(t, 1 + t, 1).coefficients, [1, 1], atol=1e-12)


@pytest.mark.parametrize(
    ("x", "y", "degree", "message"),
    [
        (np.random.default_rng(0).uniform(size=(8, 2)), np.zeros(8), 2, "8 samples cannot"),
        (np.c_[np.linspace(0, 1, 20), np.ones(20)], np.zeros(20), 1, "'x2' has no spread"),
        (np.c_[np.linspace(0, 1, 20), np.arange(20) % 2], np.zeros(20), 2, "2 distinct values"),
        (np.c_[np.linspace(0, 1, 20), np.linspace(0, 1, 20)], np.zeros(20), 1, "rank-deficient"),
        (np.full((20, 2), np.nan), np.zeros(20), 1, "X contains NaN"),
        (np.random.default_rng(0).uniform(size=(20, 2)), np.full(20, np.inf), 1, "y contains"),
        (np.zeros((20, 2)), np.zeros(19), 1, r"y must have shape \(20,\)"),
        (np.zeros((2, 5, 2)), np.zeros(2), 1, "X must have shape"),
        (np.zeros((20, 2)), np.zeros(20), (1, 2, 3), "2 ints"),
        (np.zeros((20, 2)), np.zeros(20), -1, ">= 0"),
        (np.zeros((20, 2)), np.zeros(20), True, "int"),
        (np.zeros((20, 2)), np.zeros(20), 1.5, "int"),
    ],
)
def test_fit_errors_name_the_problem(x, y, degree, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        fit_nested_polynomial(x, y, degree)


def test_fit_rejects_wrong_variable_names() -> None:
    x = np.random.default_rng(0).uniform(size=(20, 2))
    with pytest.raises(ValueError, match="need 2 variable names"):
        fit_nested_polynomial(x, x[:, 0], 1, ("x",))


def test_interpolated_cv_scores_only_held_out_samples_inside_the_others_range() -> None:
    """A sweep in x (sorted, as a trajectory records it), contiguous folds: the first
    and last folds lie outside the others' range and are not scored; the three inside
    ones are, and their predictions are numpy's own quadratic fits on the other folds.
    A cubic fitted by a quadratic."""
    rng = np.random.default_rng(5)
    x = np.sort(rng.uniform(-1, 1, 200))[:, None]
    y = 4 * x[:, 0] ** 3 + rng.normal(0, 0.05, 200)
    r2, tested = interpolated_cv_r2(x, y, 2, folds=5)
    assert tested == pytest.approx(3 / 5)
    pred = np.full(200, np.nan)
    for k in (1, 2, 3):
        test = np.arange(40 * k, 40 * (k + 1))
        train = np.setdiff1d(np.arange(200), test)
        pred[test] = np.polyval(np.polyfit(x[train, 0], y[train], 2), x[test, 0])
    m = ~np.isnan(pred)
    manual = 1 - np.sum((y[m] - pred[m]) ** 2) / np.sum((y[m] - y[m].mean()) ** 2)
    assert r2 == pytest.approx(manual, rel=1e-9)
    # interleaved samples whose range every training fold spans: all scored, and the
    # score is the plain cross-validation's
    xi = np.concatenate([[[-1.0], [1.0], [-1.0], [1.0]], rng.uniform(-1, 1, (196, 1))])
    xi = xi[[0, 1, *range(4, 102), 2, 3, *range(102, 200)]]  # the ends in both halves
    yi = 4 * xi[:, 0] ** 3 + rng.normal(0, 0.05, 200)
    assert interpolated_cv_r2(xi, yi, 2, folds=2) == (
        pytest.approx(cross_validated_r2(xi, yi, 2, folds=2), rel=1e-12),
        1.0,
    )
    with pytest.raises(ValueError, match="folds"):
        interpolated_cv_r2(x, y, 2, folds=1)
    with pytest.raises(ValueError, match="no held-out sample"):
        interpolated_cv_r2(x[:6], y[:6], 1, folds=2)  # two halves of a sweep


def test_cross_validated_r2() -> None:
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (200, 2))
    clean = 1 + x[:, 0] - 2 * x[:, 1] ** 2
    assert cross_validated_r2(x, clean, 2) == pytest.approx(1.0, abs=1e-10)
    noisy = clean + rng.normal(0, 0.3, 200)
    cv = cross_validated_r2(x, noisy, 2, folds=5)
    assert cv < fit_nested_polynomial(x, noisy, 2).fit_report.r2
    # contiguous folds by default: the same as doing it by hand
    pred = np.empty(200)
    for k in range(5):
        test = np.arange(40 * k, 40 * (k + 1))
        train = np.setdiff1d(np.arange(200), test)
        pred[test] = fit_nested_polynomial(x[train], noisy[train], 2)(x[test])
    manual = 1 - np.sum((noisy - pred) ** 2) / np.sum((noisy - noisy.mean()) ** 2)
    assert cv == pytest.approx(manual, rel=1e-12)
    seeded = cross_validated_r2(x, noisy, 2, seed=7)
    assert (
        seeded == cross_validated_r2(x, noisy, 2, seed=7) != cross_validated_r2(x, noisy, 2, seed=8)
    )
    with pytest.raises(ValueError, match="folds"):
        cross_validated_r2(x, noisy, 2, folds=1)
    with pytest.raises(ValueError, match="constant"):
        cross_validated_r2(x, np.ones(200), 1)
    with pytest.raises(ValueError, match="fold 1 of 2"):
        cross_validated_r2(x[:20], noisy[:20], 3, folds=2)


# --------------------------------------------------------------------------- streaming fit
def scaled(poly: NestedPolynomial, lo: float, hi: float) -> np.ndarray:
    """Coefficients on [-1, 1]^d: comparable across terms of very different size."""
    return poly.compose_affine(0.5 * (hi - lo), 0.5 * (hi + lo)).coefficients


@pytest.mark.parametrize("chunk", [1, 7, 500])
def test_rls_equals_batch_fit(chunk: int) -> None:
    rng = np.random.default_rng(5)
    x = rng.uniform(-0.08, 0.08, (500, 3))
    y = 4 + 300 * x[:, 0] ** 2 - 50 * x[:, 1] * x[:, 2] + rng.normal(0, 0.05, 500)
    batch = fit_nested_polynomial(x, y, 2, ("x", "z", "y"))
    rls = RecursiveNestedFit(2, 3, [-0.08] * 3, [0.08] * 3, variables=("x", "z", "y"))
    for i in range(0, 500, chunk):
        if chunk == 1:
            rls.update(x[i], y[i])
        else:
            rls.update(x[i : i + chunk], y[i : i + chunk])
    stream = rls.polynomial()
    assert rls.n_samples == 500 and stream.variables == ("x", "z", "y")
    ref = scaled(batch, -0.08, 0.08)
    np.testing.assert_allclose(scaled(stream, -0.08, 0.08), ref, atol=1e-10 * np.abs(ref).max())
    a, b = batch.fit_report, stream.fit_report
    assert b.method == "recursive_qr" and b.rank == 27
    assert b.r2 == pytest.approx(a.r2, rel=1e-10)
    assert b.residual_rms == pytest.approx(a.residual_rms, rel=1e-8)


def test_rls_forgetting_equals_weighted_least_squares() -> None:
    rng = np.random.default_rng(6)
    x = rng.uniform(-1, 1, (120, 2))
    y = np.sin(2 * x[:, 0]) + x[:, 1] + rng.normal(0, 0.01, 120)
    lam = 0.97
    rls = RecursiveNestedFit((2, 1), 2, -1, 1, forgetting=lam)
    rls.update(x[:50], y[:50])
    for i in range(50, 99, 7):  # batches, then single samples
        rls.update(x[i : i + 7], y[i : i + 7])
    for i in range(99, 120):
        rls.update(x[i], y[i])
    w = np.sqrt(lam ** np.arange(119, -1, -1))
    design = np.stack([x[:, 0] ** i * x[:, 1] ** j for i in range(3) for j in range(2)], axis=1)
    ref = np.linalg.lstsq(w[:, None] * design, w * y, rcond=None)[0].reshape(3, 2)
    np.testing.assert_allclose(rls.polynomial().coefficients, ref, atol=1e-10)


def test_rls_errors_and_reset() -> None:
    rls = RecursiveNestedFit(1, 2, [0, 0], [1, 1])
    with pytest.raises(ValueError, match="0 samples cannot determine 4"):
        rls.polynomial()
    for _ in range(10):
        rls.update([0.5, 0.5], 1.0)  # one point repeated: cannot determine a plane
    with pytest.raises(ValueError, match="rank-deficient"):
        rls.polynomial()
    rls.reset()
    assert rls.n_samples == 0
    with pytest.raises(ValueError, match="expected x of shape"):
        rls.update([0.5, 0.5, 0.5], 1.0)
    with pytest.raises(ValueError, match="finite"):
        rls.update([np.nan, 0.5], 1.0)
    with pytest.raises(ValueError, match="upper > lower"):
        RecursiveNestedFit(1, 2, [0, 1], [1, 1])
    with pytest.raises(ValueError, match="forgetting"):
        RecursiveNestedFit(1, 2, 0, 1, forgetting=1.5)
    with pytest.raises(ValueError, match="positive int"):
        RecursiveNestedFit(1, 0, 0, 1)


# --------------------------------------------------------------------------- JSON storage
@FAST
@given(polynomials(), st.floats(-1e300, 1e300), st.floats(1e-300, 1e-200))
def test_json_round_trip_is_exact(poly: NestedPolynomial, big: float, tiny: float) -> None:
    c = poly.coefficients.copy()
    c.flat[0], c.flat[-1] = big, tiny
    p = NestedPolynomial(c, [f"v{j}" for j in range(poly.ndim)])
    back = polynomial_from_json(polynomial_to_json(p))
    assert back == p
    assert np.array_equal(back.coefficients, p.coefficients)


def test_save_load_document_and_fit_report(tmp_path) -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, (30, 2))
    p = fit_nested_polynomial(x, np.ones(30), 1, ("x", "z"))  # constant y: r2 is NaN
    path = tmp_path / "effort.json"
    save_polynomial(p, path)
    doc = json.loads(path.read_text())
    assert doc["format"] == FORMAT_NAME and doc["version"] == 1
    assert doc["variables"] == ["x", "z"] and doc["degrees"] == [1, 1]
    assert doc["terms"][1] == {"exponents": [0, 1], "coefficient": p.coefficients[0, 1]}
    assert doc["fit_report"]["r2"] is None
    back = load_polynomial(path)
    assert back == p and np.isnan(back.fit_report.r2)
    assert back.fit_report.condition_number == p.fit_report.condition_number
    assert oct(path.stat().st_mode & 0o777) == "0o644"
    assert [f.name for f in tmp_path.iterdir()] == ["effort.json"]


def test_save_is_atomic(tmp_path, monkeypatch) -> None:
    path = tmp_path / "p.json"
    save_polynomial(NestedPolynomial([1.0, 2.0]), path)
    before = path.read_text()

    def boom(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)  # used by rehab_gym.io_utils
    with pytest.raises(OSError, match="disk full"):
        save_polynomial(NestedPolynomial([3.0, 4.0]), path)
    assert path.read_text() == before
    assert os.listdir(tmp_path) == ["p.json"]


def test_loading_rejects_bad_documents() -> None:
    good = json.loads(polynomial_to_json(NestedPolynomial(np.arange(4.0).reshape(2, 2))))
    cases = {
        "not a 'rehab_gym.nested_polynomial'": {**good, "format": "other"},
        "unsupported version": {**good, "version": 2},
        "degrees": {**good, "degrees": [2, 1]},
        "disagrees": {
            **good,
            "terms": [{**good["terms"][0], "coefficient": 9.0}, *good["terms"][1:]],
        },
        "distinct terms": {**good, "terms": good["terms"][:3]},
        "malformed": {k: v for k, v in good.items() if k != "coefficients"},
    }
    for message, doc in cases.items():
        with pytest.raises(ValueError, match=message):
            polynomial_from_dict(doc)
    with pytest.raises(ValueError, match="invalid JSON"):
        polynomial_from_json("{")
    assert polynomial_from_dict(good) == NestedPolynomial(np.arange(4.0).reshape(2, 2))
    assert list(product(*[range(2)] * 2)) == [tuple(t["exponents"]) for t in good["terms"]]
