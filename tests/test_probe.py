"""The probe policy: its features, its fit, its verification, its model and its CLI.

Features and fit are checked on data with a known answer (EMG built from known levels
and slopes; maps that are an exact linear function of the features). The policy is
played on :class:`tests.test_contest_policies.KnownLandscape`, whose observed N_EMG is a
known bowl, with models whose prediction is known to be right or wrong.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from rehab_gym.agents.probe import (
    CHANNELS,
    N_FEATURES,
    SKIP_DECISIONS,
    ProbeAndVerify,
    fit_probe_model,
    leave_one_out,
    load_probe_model,
    predict_log_effort,
    probe_features,
    probe_rows,
    skeleton_model,
)
from rehab_gym.cli import main
from rehab_gym.envs.rehab_circle_v1 import OBS_FIELDS, RehabCircleV1Env
from tests.test_contest_policies import MINIMUM, KnownLandscape, bowl, play

ROOT = Path(__file__).resolve().parents[1]


def rows_with(levels: np.ndarray, slopes: np.ndarray, n: int = 40) -> np.ndarray:
    """Observation rows whose EMG over each interval is exp(level + slope . (tip at the
    interval's start - the mean of those tips)): a circle in x-z, drifting in y."""
    t = np.arange(n + 1) * 0.1
    tip = np.c_[0.05 * np.sin(10 * t), 0.002 * t - 0.01, 0.05 * np.cos(10 * t)]
    used = tip[:-1][SKIP_DECISIONS:]
    rows = np.zeros((n + 1, len(OBS_FIELDS)))
    rows[:, 0:3] = tip / 0.1
    log_emg = levels + (tip[:-1] - used.mean(axis=0)) @ slopes.T  # (n, 9)
    rows[1:, CHANNELS] = np.exp(log_emg[:, :8])
    rows[1:, -3] = np.exp(log_emg[:, 8])
    rows[0, CHANNELS] = rows[0, -3] = 123.0  # the reset's row: no interval ends there
    return rows


def test_features_are_the_known_levels_and_slopes() -> None:
    rng = np.random.default_rng(0)
    levels = rng.uniform(-4, -1, 9)
    slopes = rng.uniform(-30, 30, (9, 3))  # per m
    f = probe_features(rows_with(levels, slopes))
    assert f.shape == (N_FEATURES,)
    np.testing.assert_allclose(f[:9], levels, atol=1e-9)
    # the slopes axis by axis (x of every channel, then y, then z), per 10 mm
    np.testing.assert_allclose(f[9:].reshape(3, 9), slopes.T * 0.01, atol=1e-9)


def test_features_leave_out_the_first_decisions() -> None:
    rng = np.random.default_rng(1)
    rows = rows_with(rng.uniform(-4, -1, 9), rng.uniform(-30, 30, (9, 3)))
    spoiled = rows.copy()
    spoiled[1 : SKIP_DECISIONS + 1, CHANNELS] *= 50.0  # the travel's first intervals
    np.testing.assert_allclose(probe_features(spoiled), probe_features(rows), atol=1e-9)
    spoiled[SKIP_DECISIONS + 1, CHANNELS] *= 50.0  # the first one used
    assert not np.allclose(probe_features(spoiled), probe_features(rows))


def test_features_refuse_a_probe_too_short_to_fit() -> None:
    """Six decisions after the skipped ones are the least fitted (4 unknowns each)."""
    rng = np.random.default_rng(3)
    rows = rows_with(rng.uniform(-4, -1, 9), rng.uniform(-30, 30, (9, 3)), n=SKIP_DECISIONS + 5)
    assert len(rows) == SKIP_DECISIONS + 6 and probe_features(rows).shape == (N_FEATURES,)
    with pytest.raises(ValueError, match=f"at least {SKIP_DECISIONS + 6} observation rows, got"):
        probe_features(rows[:-1])


def test_the_fit_recovers_an_exact_linear_map_and_shrinks_to_the_mean() -> None:
    rng = np.random.default_rng(2)
    grid = rng.uniform(-0.02, 0.02, (7, 3))
    truth = rng.normal(size=(N_FEATURES, 7))
    features = {f"train-{i:03d}": [rng.normal(size=N_FEATURES)] for i in range(80)}
    maps = {p: np.exp(-3.0 + f[0] @ truth * 0.1) for p, f in features.items()}
    model = fit_probe_model(features, maps, grid, alpha=1e-6)
    for p, f in features.items():
        np.testing.assert_allclose(predict_log_effort(model, f[0]), np.log(maps[p]), atol=1e-6)
    heavy = fit_probe_model(features, maps, grid, alpha=1e9)
    mean_map = np.mean([np.log(m) for m in maps.values()], axis=0)
    np.testing.assert_allclose(predict_log_effort(heavy, features["train-000"][0]), mean_map,
                               atol=1e-4)  # fmt: skip


def test_the_fit_is_ridge_on_standardised_features() -> None:
    """Against a second method: the ridge solution as the least-squares solution of the
    augmented system [Z; sqrt(alpha) I] w = [y - mean; 0], with features of scales 1e-3
    to 1e3 and one constant feature (standardised, it is zero: no weight, no NaN)."""
    rng = np.random.default_rng(4)
    n, alpha = 50, 7.0
    scales = np.logspace(-3, 3, N_FEATURES)
    x = rng.normal(size=(n, N_FEATURES)) * scales + 5.0
    x[:, 3] = 2.5  # constant
    grid = rng.uniform(-0.02, 0.02, (4, 3))
    y = rng.normal(-3.0, 0.5, (n, 4))
    features = {f"train-{i:03d}": [x[i]] for i in range(n)}
    maps = {f"train-{i:03d}": np.exp(y[i]) for i in range(n)}
    model = fit_probe_model(features, maps, grid, alpha)
    assert model["alpha"] == alpha and np.allclose(model["grid_m"], grid)
    sd = x.std(axis=0)
    sd[3] = 1.0
    z = (x - x.mean(axis=0)) / sd
    aug = np.r_[z, np.sqrt(alpha) * np.eye(N_FEATURES)]
    rhs = np.r_[y - y.mean(axis=0), np.zeros((N_FEATURES, 4))]
    w, *_ = np.linalg.lstsq(aug, rhs, rcond=None)
    probe = rng.normal(size=N_FEATURES) * scales + 5.0
    expected = ((probe - x.mean(axis=0)) / sd) @ w + y.mean(axis=0)
    np.testing.assert_allclose(predict_log_effort(model, probe), expected, rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(model["weights"])) and np.allclose(model["weights"][3], 0.0)


def test_the_kernel_model_learns_what_no_linear_map_can() -> None:
    """Two kinds of patient in an exclusive-or pattern of two features: least effort at
    point 0 when the features' signs agree, at point 1 when they differ. No linear map of
    the features tells them apart (the linear ridge predicts every probe alike, to the
    mean map); the kernel model does, and a probe unlike any of the train patients' is
    predicted the mean map."""
    rng = np.random.default_rng(6)
    grid = rng.uniform(-0.02, 0.02, (2, 3))
    features, maps = {}, {}
    for i, (a, b) in enumerate([(1, 1), (-1, -1), (1, -1), (-1, 1)] * 10):
        f = np.zeros(N_FEATURES)  # the others constant: standardised, they are 0
        f[:2] = np.add((a, b), rng.normal(0.0, 0.05, 2))
        features[f"train-{i:03d}"] = [f]
        maps[f"train-{i:03d}"] = np.exp([0.0, 1.0] if a == b else [1.0, 0.0])
    kernel = fit_probe_model(features, maps, grid, alpha=0.1, kind="kernel", gamma=20.0)
    linear = fit_probe_model(features, maps, grid, alpha=0.1)
    for signs, best in (((1, 1), 0), ((-1, -1), 0), ((1, -1), 1), ((-1, 1), 1)):
        probe = np.zeros(N_FEATURES)
        probe[:2] = signs
        k = predict_log_effort(kernel, probe)
        assert int(np.argmin(k)) == best and abs(k[0] - k[1]) > 0.5
        lin = predict_log_effort(linear, probe)
        assert abs(lin[0] - lin[1]) < 0.2
    far = np.full(N_FEATURES, 40.0)
    np.testing.assert_allclose(predict_log_effort(kernel, far), [0.5, 0.5], atol=1e-9)


def test_the_kernel_is_gaussian_in_the_standardised_features_over_their_number() -> None:
    """Two train probes, a known answer by hand: 0 and 6 in every feature (mean 3, spread
    3). Standardised, they are -1 and +1 in every feature: their squared distance is
    4 N_FEATURES, so the kernel between them is k = exp(-4 gamma). Their log maps are 1
    and 3 (mean 2), so the dual weights solve
    [[1 + alpha, k], [k, 1 + alpha]] c = (-1, 1): c = (-c0, c0), c0 = 1 / (1 + alpha - k).
    A probe at the features' mean is as near to both: it is predicted the mean, 2; a
    probe equal to the second is predicted 2 + c0 (1 - k)."""
    grid = np.zeros((1, 3))
    features = {"train-000": [np.zeros(N_FEATURES)], "train-001": [np.full(N_FEATURES, 6.0)]}
    maps = {"train-000": np.exp([1.0]), "train-001": np.exp([3.0])}
    alpha, gamma = 0.5, 0.2
    model = fit_probe_model(features, maps, grid, alpha, kind="kernel", gamma=gamma)
    k = np.exp(-4 * gamma)
    c = 1.0 / (1 + alpha - k)  # the second probe's dual weight; the first's is -c
    assert predict_log_effort(model, np.full(N_FEATURES, 3.0))[0] == pytest.approx(2.0)
    at_second = 2.0 + c * (1 - k)  # mean + c k(x, second) - c k(x, first)
    assert predict_log_effort(model, np.full(N_FEATURES, 6.0))[0] == pytest.approx(at_second)
    assert model["kind"] == "kernel" and model["gamma"] == gamma and model["alpha"] == alpha
    assert np.asarray(model["train_features"]).shape == (2, N_FEATURES)


def test_a_model_of_an_unknown_kind_is_refused() -> None:
    model = {"kind": "forest", "feature_mean": [0.0], "feature_scale": [1.0],
             "log_effort_mean": [0.0]}  # fmt: skip
    with pytest.raises(
        ValueError, match=r"unknown probe model kind 'forest'; choose from ridge, kernel$"
    ):
        predict_log_effort(model, [0.0])


def test_leave_one_out_of_an_exact_map_closes_every_gap() -> None:
    """Maps an exact function of the features: each held-out patient's best point is
    predicted, so every gap is closed; a patient least effortful at the origin has no
    gap and is left out; patients sharing one map have it as their population centre."""
    rng = np.random.default_rng(5)
    grid = np.r_[[[0.0, 0.0, 0.0]], rng.uniform(-0.02, 0.02, (6, 3))]
    truth = rng.normal(size=(N_FEATURES, 7))
    features = {f"train-{i:03d}": [rng.normal(size=N_FEATURES)] for i in range(90)}
    maps = {p: np.exp(f[0] @ truth * 0.3) for p, f in features.items()}
    check = leave_one_out(features, maps, grid, alpha=1e-8)
    assert check["gap_closed_mean"] == pytest.approx(1.0, abs=1e-9)
    assert check["gap_closed_median"] == pytest.approx(1.0, abs=1e-9)
    # one patient more, least effortful at the origin
    flat = np.full(7, 2.0)
    flat[0] = 1.0
    features["train-999"], maps["train-999"] = [rng.normal(size=N_FEATURES)], flat
    with_gap = sum(int(np.argmin(m) != 0) for m in maps.values())
    assert leave_one_out(features, maps, grid, alpha=1e-8)["patients"] == with_gap < 91
    shared = {p: np.exp(np.arange(7.0)[::-1] * 0.1) for p in features}  # least at the end
    same = leave_one_out(features, shared, grid, alpha=1.0)
    assert same["population_mean"] == pytest.approx(1.0) == same["population_median"]
    assert same["gap_closed_mean"] == pytest.approx(1.0) and same["patients"] == 91


def test_leave_one_out_fits_the_kernel_it_is_given() -> None:
    """The exclusive-or patients of the kernel test, ten of each kind: a narrow kernel
    tells every held-out patient's kind from its nine neighbours and closes every gap; a
    kernel so wide that it is nearly constant predicts every patient alike and closes
    every gap of only the kinds the prediction happens to favour."""
    rng = np.random.default_rng(7)
    grid = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]])
    features, maps = {}, {}
    for i, (a, b) in enumerate([(1, 1), (-1, -1), (1, -1), (-1, 1)] * 10):
        f = np.zeros(N_FEATURES)
        f[:2] = np.add((a, b), rng.normal(0.0, 0.05, 2))
        features[f"train-{i:03d}"] = [f]
        maps[f"train-{i:03d}"] = np.exp([2.0, 0.0, 1.0] if a == b else [2.0, 1.0, 0.0])
    narrow = leave_one_out(features, maps, grid, 0.1, kind="kernel", gamma=20.0)
    assert narrow["gap_closed_mean"] == pytest.approx(1.0)
    wide = leave_one_out(features, maps, grid, 0.1, kind="kernel", gamma=1e-4)
    assert wide["gap_closed_mean"] < 0.9


def test_leave_one_out_scores_the_population_centre_of_the_others() -> None:
    """Two kinds of patient (least effort at point 1 or point 2, by hand): for one of the
    first kind the others' mean map is least at point 2 when they are mostly the second
    kind, and the share it closes is worked out by hand."""
    # the origin is the grid's second point (the share is counted from it)
    grid = np.array([[0.01, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.01, 0.0]])
    a, b = np.array([1.0, 3.0, 2.0]), np.array([2.5, 3.0, 1.0])
    ids = ["train-000"] + [f"train-{i:03d}" for i in range(1, 4)]
    maps = {ids[0]: a, **{p: b for p in ids[1:]}}
    features = {p: [np.full(N_FEATURES, float(i))] for i, p in enumerate(ids)}
    check = leave_one_out(features, maps, grid, alpha=1e6)
    # train-000's others are all b: least at point 3, closing (3 - 2) / (3 - 1) = 0.5 of
    # its gap; each b patient's others are a, b, b: mean (2, 3, 4/3), least at point 3,
    # closing all of its gap
    assert check["population_mean"] == pytest.approx((0.5 + 3 * 1.0) / 4)
    assert check["population_median"] == pytest.approx(1.0)
    assert check["patients"] == 4


@pytest.mark.parametrize(
    ("change", "message"),
    [({"alpha": 0.0}, "alpha"), ({"grid": np.zeros((3, 3))}, "grid"),
     ({"features": {}}, "^fit_probe_model needs at least one patient's probes$"),
     ({"kind": "forest"}, "kind must be one of ridge, kernel, got 'forest'"),
     ({"kind": "kernel", "gamma": 0.0}, "gamma must be > 0")],
)  # fmt: skip
def test_the_fit_refuses_bad_input(change, message) -> None:
    args = {
        "features": {"train-000": [np.ones(N_FEATURES)]},
        "maps": {"train-000": np.ones(5)},
        "grid": np.zeros((5, 3)),
        "alpha": 1.0,
    }
    with pytest.raises(ValueError, match=message):
        fit_probe_model(**{**args, **change})


def model_predicting(env: KnownLandscape, best: np.ndarray, population: np.ndarray) -> dict:
    """A model that predicts, whatever the probe, a map with its least effort at ``best``."""
    region = env.action_map.region
    axes = [np.linspace(lo, hi, 5) for lo, hi in zip(region.lo, region.hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    model = skeleton_model(population, 4.5, grid)
    model["model"].update(
        feature_mean=[0.0] * N_FEATURES, feature_scale=[1.0] * N_FEATURES,
        weights=np.zeros((N_FEATURES, len(grid))).tolist(),
        log_effort_mean=(np.linalg.norm(grid - best, axis=1)).tolist(),
    )  # fmt: skip
    return model


POPULATION = np.array([0.0, -0.02, 0.0])


def test_a_right_prediction_is_verified_and_held() -> None:
    env = KnownLandscape(bowl, noise=0.01)
    policy = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION))
    final = play(env, policy)
    ep = policy.last_episode
    probe, candidate = ep.dwells
    assert np.allclose(probe.center, env.action_map.project(POPULATION))
    # 20 mm at the 20 mm/s rate limit: arrived after 1.0 s (seen at the next decision),
    # then the 0.3 s settle
    assert 1.3 - 1e-9 <= probe.started_s <= 1.4 + 1e-9
    slower = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION), settle_s=0.6)
    play(env, slower)
    assert 1.6 - 1e-9 <= slower.last_episode.dwells[0].started_s <= 1.7 + 1e-9
    assert probe.samples == 45  # probe_s 4.5 s of 0.1 s decisions
    assert candidate.samples == 20  # dwell_s 2 s
    # the grid point nearest the bowl's minimum, and it measured less than the probe
    assert np.linalg.norm(np.asarray(candidate.center) - MINIMUM) < 0.012
    assert candidate.n_emg < probe.n_emg
    assert np.allclose(final, candidate.center, atol=1e-9)


def test_a_wrong_prediction_is_refused_by_the_measurement() -> None:
    """Predicted: the bowl's worst corner. Measured worse than the population centre, it
    is left; without verification it would be held."""
    env = KnownLandscape(bowl, noise=0.01)
    region = env.action_map.region
    middle = (region.lo + region.hi) / 2
    worst = np.where(middle < MINIMUM, region.lo, region.hi)
    model = model_predicting(env, worst, POPULATION)
    final = play(env, ProbeAndVerify(env, model=model))
    assert np.allclose(final, env.action_map.project(POPULATION), atol=1e-9)
    unverified = ProbeAndVerify(env, model=model, verify=False)
    trusting = play(env, unverified)
    assert np.allclose(trusting, worst, atol=1e-9)
    assert len(unverified.last_episode.dwells) == 1  # the probe only: no dwell to verify
    assert bowl(trusting) > bowl(final)


@pytest.mark.parametrize(
    ("worse", "margin", "held"),
    [(0.03, 0.05, "candidate"), (0.03, 0.0, "population"), (0.10, 0.05, "population"),
     (0.03, 0.02, "population"), (-0.01, 0.0, "candidate"),
     (0.03, None, "candidate"), (0.06, None, "population")],  # None: the default, 0.05
)  # fmt: skip
def test_the_population_centre_is_taken_back_only_when_it_measured_clearly_less(
    worse, margin, held
) -> None:
    """A plateau, noise-free: N_EMG 1.0 at the population centre, 1 + ``worse`` elsewhere.
    The candidate is left for the population centre only when it measured more than
    ``1 + margin`` times the probe's."""
    env = KnownLandscape(
        lambda c: 1.0 + worse * (np.linalg.norm(c - env.action_map.project(POPULATION)) > 0.005),
        noise=0.0,
    )
    chosen = {} if margin is None else {"margin": margin}
    policy = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION), **chosen)
    final = play(env, policy)
    probe, candidate = policy.last_episode.dwells
    assert probe.n_emg == pytest.approx(1.0) and candidate.n_emg == pytest.approx(1.0 + worse)
    expected = probe.center if held == "population" else candidate.center
    assert np.allclose(final, expected, atol=1e-9)
    assert not np.allclose(probe.center, candidate.center)


def test_a_candidate_predicted_to_save_less_than_min_gain_is_not_tried() -> None:
    """The model's predicted log effort is the distance from the bowl's minimum: the best
    grid point is predicted to save expm1(d_population - d_best) of the population
    centre's effort. Just under that share, the candidate is tried; just over, the
    policy stays at the population centre without a second dwell."""
    env = KnownLandscape(bowl, noise=0.0)
    model = model_predicting(env, MINIMUM, POPULATION)
    grid = np.array([env.action_map.project(g) for g in model["model"]["grid_m"]])
    log_effort = np.asarray(model["model"]["log_effort_mean"])
    at_population = log_effort[np.argmin(np.linalg.norm(grid - POPULATION, axis=1))]
    gain = np.expm1(at_population - log_effort.min())
    assert gain > 0.01
    rows = rows_with(np.zeros(9), np.zeros((9, 3)))
    tried = ProbeAndVerify(env, model=model, min_gain=0.99 * gain)
    assert tried.predicted(rows).shape == (1, 3)
    kept = ProbeAndVerify(env, model=model, min_gain=1.01 * gain)
    assert kept.predicted(rows).shape == (0, 3)
    final = play(env, kept)
    assert len(kept.last_episode.dwells) == 1
    assert np.allclose(final, env.action_map.project(POPULATION), atol=1e-9)
    # predicted least at the population centre itself: by default the best other centre
    # is still tried; any min_gain above 0 keeps the population centre
    at_home = model_predicting(env, POPULATION, POPULATION)
    assert ProbeAndVerify(env, model=at_home).predicted(rows).shape == (1, 3)
    assert ProbeAndVerify(env, model=at_home, min_gain=1e-6).predicted(rows).shape == (0, 3)


@pytest.mark.parametrize(("second", "held"), [(0.9, "second"), (1.1, "population")])
def test_of_two_candidates_the_one_that_measured_less_is_weighed_against_the_probe(
    second, held
) -> None:
    """N_EMG 1.0 at the population centre, 1.2 at the first candidate, ``second`` at the
    second (noise-free): the second is the better candidate; it is held when it measured
    under 1.05 (the default margin) times the probe's, else the population centre."""
    env = KnownLandscape(bowl)
    model = model_predicting(env, MINIMUM, POPULATION)
    first, other = ProbeAndVerify(env, model=model, candidates=2).predicted(
        rows_with(np.zeros(9), np.zeros((9, 3)))
    )

    def cost(c):  # type: ignore[no-untyped-def]
        near = [np.linalg.norm(c - q) < 0.004 for q in (first, other)]
        return 1.2 if near[0] else second if near[1] else 1.0

    env = KnownLandscape(cost, noise=0.0)
    policy = ProbeAndVerify(env, model=model, candidates=2)
    final = play(env, policy)
    assert [d.n_emg for d in policy.last_episode.dwells] == pytest.approx([1.0, 1.2, second])
    expected = other if held == "second" else env.action_map.project(POPULATION)
    assert np.allclose(final, expected, atol=1e-9)


def test_a_policy_without_candidates_predicts_nothing() -> None:
    env = KnownLandscape(bowl)
    policy = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION), candidates=0)
    with pytest.raises(AssertionError, match=r"^a policy without candidates predicts nothing$"):
        policy.predicted(rows_with(np.zeros(9), np.zeros((9, 3))))


def test_candidates_keep_their_distance() -> None:
    env = KnownLandscape(bowl)
    policy = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION),
                            candidates=3, min_spacing_m=0.015)  # fmt: skip
    found = policy.predicted(rows_with(np.zeros(9), np.zeros((9, 3))))
    assert found.shape == (3, 3)
    near = [env.action_map.project(POPULATION), *found]
    gaps = [np.linalg.norm(a - b) for i, a in enumerate(near) for b in near[i + 1 :]]
    assert min(gaps) >= 0.015 - 1e-12


def test_a_candidate_at_exactly_the_spacing_counts_and_ties_go_to_the_grid_order() -> None:
    env = KnownLandscape(bowl)
    edge = POPULATION + np.array([0.0, 0.01, 0.0])  # 0.01 m away, to rounding
    model = skeleton_model(POPULATION, 4.5, [edge, [0.0, 0.05, 0.0]])
    model["model"].update(
        feature_mean=[0.0] * N_FEATURES, feature_scale=[1.0] * N_FEATURES,
        weights=np.zeros((N_FEATURES, 2)).tolist(), log_effort_mean=[0.0, 1.0],
    )  # fmt: skip
    rows = rows_with(np.zeros(9), np.zeros((9, 3)))
    assert np.allclose(ProbeAndVerify(env, model=model).predicted(rows), [edge])
    level = model_predicting(env, edge, POPULATION)
    level["model"]["log_effort_mean"] = [0.0] * len(level["model"]["grid_m"])
    first = ProbeAndVerify(env, model=level, candidates=2, min_spacing_m=0.0).predicted(rows)
    grid = np.asarray(level["model"]["grid_m"])
    assert np.allclose(first, grid[:2])  # every point alike: the first two, in order


def test_no_candidate_far_enough_leaves_the_population_centre() -> None:
    env = KnownLandscape(bowl)
    policy = ProbeAndVerify(env, model=model_predicting(env, MINIMUM, POPULATION),
                            min_spacing_m=1.0)  # fmt: skip
    assert policy.predicted(rows_with(np.zeros(9), np.zeros((9, 3)))).shape == (0, 3)
    final = play(env, policy)
    assert np.allclose(final, env.action_map.project(POPULATION), atol=1e-9)
    assert len(policy.last_episode.dwells) == 1


def test_probe_rows_follow_the_seed_and_refuse_a_session_shorter_than_the_probe() -> None:
    env = RehabCircleV1Env(patients="validation-002", session_s=8.0)
    policy = ProbeAndVerify(env, candidates=0)
    one, again, other = (probe_rows(env, policy, s) for s in (3, 3, 4))
    assert len(one) == len(again) == len(other) > 45
    np.testing.assert_array_equal(np.asarray(one), np.asarray(again))
    assert not np.array_equal(np.asarray(one), np.asarray(other))
    short = RehabCircleV1Env(patients="validation-002", session_s=3.0)
    with pytest.raises(ValueError, match=r"the session ended before the 4\.5 s probe did"):
        probe_rows(short, ProbeAndVerify(short, candidates=0), 0)


def test_the_policy_refuses_a_probe_the_model_was_not_fitted_on() -> None:
    env = KnownLandscape(bowl)
    model = model_predicting(env, MINIMUM, POPULATION)
    with pytest.raises(ValueError, match=r"fitted on 4\.5 s probes"):
        ProbeAndVerify(env, model=model, probe_s=3.0)
    with pytest.raises(ValueError, match="candidates"):
        ProbeAndVerify(env, model=model, candidates=-1)
    with pytest.raises(ValueError, match=r"margin must be >= 0, got -0\.1"):
        ProbeAndVerify(env, model=model, margin=-0.1)
    with pytest.raises(ValueError, match=r"min_gain must be >= 0, got -0\.2"):
        ProbeAndVerify(env, model=model, min_gain=-0.2)
    # the committed model was fitted at the contest's 0.1 s decisions
    assert load_probe_model()["decision_s"] == pytest.approx(0.1)
    slow = RehabCircleV1Env(patients="validation-000", decision_s=0.5)
    with pytest.raises(
        ValueError, match=r"fitted on 0\.1 s decisions; this env decides every 0\.5"
    ):
        ProbeAndVerify(slow)


def test_load_says_what_is_missing(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="probe-fit"):
        load_probe_model(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    for data in ({"center_m": [0, 0, 0]}, {"model": {}}, {"population_center_m": [0, 0, 0]}):
        bad.write_text(json.dumps(data))
        with pytest.raises(ValueError, match="not a probe model"):
            load_probe_model(bad)


def test_the_committed_model_is_of_this_simulator_and_of_train_patients_only() -> None:
    from rehab_gym.agents.policies import load_population
    from rehab_gym.sources import simulator_hash

    data = load_probe_model()
    assert data["simulator"] == simulator_hash("session")
    assert data["patients"] and all(p.startswith("train-") for p in data["patients"])
    assert np.allclose(data["population_center_m"], load_population()["center_m"])
    model = data["model"]
    assert model["kind"] == "kernel"
    probes = len(data["patients"]) * len(data["seeds"])
    assert np.asarray(model["train_features"]).shape == (probes, N_FEATURES)
    assert np.asarray(model["train_log_effort"]).shape == (len(data["patients"]), 225)
    # each probe is of its patient: the seeds' probes one patient after the other
    np.testing.assert_array_equal(
        model["train_patient"], np.repeat(np.arange(len(data["patients"])), len(data["seeds"]))
    )


def test_on_the_real_env_it_probes_then_holds_one_of_its_two_centres() -> None:
    env = RehabCircleV1Env(patients="validation-000", session_s=12.0)
    policy = ProbeAndVerify(env)
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        action, _ = policy.predict(obs)
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    ep = policy.last_episode
    assert len(ep.dwells) == 2 and ep.phase == "hold"
    assert np.allclose(info["center_m"], min(ep.dwells, key=lambda d: d.n_emg).center)


@pytest.mark.parametrize(("kind", "alpha"), [("kernel", 1.0), ("ridge", 30.0)])
def test_probe_fit_cli_writes_a_model_the_policy_plays(tmp_path, capsys, kind, alpha) -> None:
    cache = tmp_path / "oracles.json"
    shutil.copy(ROOT / "models" / "oracles.json", cache)
    out = tmp_path / "probe.json"
    argv = ["probe-fit", "--patients", "train-000,train-001,train-002", "--seeds", "0",
            "--oracle-cache", str(cache), "--out", str(out), "--json"]  # fmt: skip
    assert main([*argv, "--model", kind] if kind == "ridge" else argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["patients"] == ["train-000", "train-001", "train-002"]
    assert "model" not in printed and 0 < printed["leave_one_out"]["patients"] <= 3
    assert f"--model {kind} --alpha {alpha:g}" in printed["command"]
    model = load_probe_model(out)
    assert model["model"]["kind"] == kind and model["model"]["alpha"] == alpha
    assert ("weights" in model["model"]) == (kind == "ridge")
    env = RehabCircleV1Env(patients="validation-001", session_s=8.0)
    centre = np.asarray(play(env, ProbeAndVerify(env, model=model)))
    assert env.action_map.region.contains(centre)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--patients", "validation-000,train-001,train-002"], "train patients only"),
        (["--patients", "train-000,train-001"], "at least 3"),
        (["--alpha", "0"], "--alpha"),
        (["--gamma", "-1"], "--gamma must be > 0"),
        (["--model", "forest"], "invalid choice: 'forest'"),
        (["--probe-s", "0.5"], "--probe-s"),
        (["--seeds", "a"], "--seeds must be integers separated by commas"),
        (["--seeds", "0,0"], "--seeds must be distinct"),
        (["--patients", "nobody"], "nobody"),
    ],
)
def test_probe_fit_cli_refuses_bad_input_in_one_line(tmp_path, capsys, argv, message) -> None:
    try:
        code = main(["probe-fit", "--out", str(tmp_path / "m.json"), *argv])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists()


@pytest.mark.slow
def test_probe_fit_reproduces_the_committed_model(tmp_path) -> None:
    """The committed model is what its recorded command writes on this simulator."""
    committed = load_probe_model()
    cache = tmp_path / "oracles.json"
    shutil.copy(ROOT / "models" / "oracles.json", cache)
    out = tmp_path / "probe.json"
    argv = committed["command"].split()[1:]  # without the program's name
    assert main([*argv, "--oracle-cache", str(cache), "--out", str(out)]) == 0
    again = load_probe_model(out)
    assert again["patients"] == committed["patients"] and again["seeds"] == committed["seeds"]
    assert again["model"]["kind"] == committed["model"]["kind"] == "kernel"
    for key in ("train_features", "train_patient", "train_log_effort", "feature_mean",
                "feature_scale", "log_effort_mean", "grid_m", "alpha", "gamma"):  # fmt: skip
        np.testing.assert_allclose(again["model"][key], committed["model"][key], rtol=1e-9,
                                   atol=1e-12, err_msg=key)  # fmt: skip
    assert again["leave_one_out"] == pytest.approx(committed["leave_one_out"], rel=1e-9)


def test_the_sessions_check_plays_each_patient_with_a_model_fitted_without_it(
    monkeypatch,
) -> None:
    """Three train patients, an oracle stubbed to zero effort (so each patient's
    ``gap_closed`` is 1 - policy / fixed): the check's numbers are those of sessions
    played here, each with a model fitted on the other two, whether in one process or
    two; the population centre's likewise."""
    from scipy.stats import trim_mean

    from rehab_gym.agents import registry
    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.policies import FixedCircle, PopulationCircle, load_population
    from rehab_gym.agents.probe import leave_one_out_sessions
    from rehab_gym.physiology.patient import resolve_patients

    patients = resolve_patients("train")[:3]
    ids = [p.patient_id for p in patients]
    grid = np.asarray(load_probe_model()["model"]["grid_m"])
    rng = np.random.default_rng(8)
    maps = {p: np.exp(rng.normal(-4.0, 0.3, len(grid))) for p in ids}
    skeleton = skeleton_model(load_population()["center_m"], 4.5, grid, 0.1)
    features = {}
    for p in patients:
        env = RehabCircleV1Env(patients=p)
        features[p.patient_id] = [probe_features(probe_rows(env, ProbeAndVerify(
            env, model=skeleton, candidates=0), 50))]  # fmt: skip

    asked = []

    def zero_effort_oracles(ps, seeds, cache, **kwargs):  # type: ignore[no-untyped-def]
        asked.append((ps, seeds, cache, kwargs))
        return {p.patient_id: {"effort_truth": 0.0} for p in ps}

    monkeypatch.setattr(registry, "session_oracle_table", zero_effort_oracles)
    fit = {"alpha": 1.0, "kind": "kernel", "gamma": 0.3}
    cache = Path("oracles-of-this-test.json")  # never opened: the stub stands in
    check = leave_one_out_sessions(patients, features, maps, grid, skeleton, fit, cache)
    # the oracles of the sessions played: each patient's seed is its index
    assert asked == [(patients, [0, 1, 2], cache, {"jobs": 1})]
    probe, population = [], []
    for seed, p in enumerate(patients):
        others = {q: f for q, f in features.items() if q != p.patient_id}
        model = {**skeleton, "model": fit_probe_model(others, maps, grid, **fit)}
        env = RehabCircleV1Env(patients=p)
        fixed = run_episode(env, FixedCircle(env), seed)[0].effort_truth
        played = run_episode(env, ProbeAndVerify(env, model=model), seed)[0].effort_truth
        pop = run_episode(env, PopulationCircle(env), seed)[0].effort_truth
        probe.append(1 - played / fixed)
        population.append(1 - pop / fixed)
    assert check["patients"] == 3
    assert check["gap_closed_mean"] == pytest.approx(np.mean(probe), rel=1e-12)
    assert check["gap_closed_median"] == pytest.approx(np.median(probe), rel=1e-12)
    assert check["gap_closed_iqm"] == pytest.approx(trim_mean(probe, 0.25), rel=1e-12)
    assert check["population_mean"] == pytest.approx(np.mean(population), rel=1e-12)
    assert check["population_median"] == pytest.approx(np.median(population), rel=1e-12)
    assert check["population_iqm"] == pytest.approx(trim_mean(population, 0.25), rel=1e-12)
    assert check["beats_population"] == pytest.approx(np.mean(np.greater(probe, population)))
    assert len(set(probe)) == 3  # three sessions, not one played thrice
    twice = leave_one_out_sessions(patients, features, maps, grid, skeleton, fit, cache, jobs=2)
    assert twice == check and asked[-1][3] == {"jobs": 2}
    # the policy's arguments reach it: without candidates it holds the population centre
    held = leave_one_out_sessions(patients, features, maps, grid, skeleton, fit, cache,
                                  policy_kwargs={"candidates": 0})  # fmt: skip
    assert held["gap_closed_mean"] == pytest.approx(held["population_mean"], rel=1e-12)
    assert held["population_mean"] == check["population_mean"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [(["--margin", "0.1"], "--margin is for --check-sessions only"),
     (["--check-sessions", "--margin", "-0.5"], "--margin must be >= 0, got -0.5"),
     (["--min-gain", "0.1"], "--min-gain is for --check-sessions only"),
     (["--check-sessions", "--min-gain", "-1"], "--min-gain must be >= 0, got -1")],
)  # fmt: skip
def test_probe_fit_refuses_a_margin_it_would_not_use(tmp_path, capsys, argv, message) -> None:
    assert main(["probe-fit", "--out", str(tmp_path / "m.json"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists()
