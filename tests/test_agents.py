"""Policies behind one protocol, the evaluator, and the comparison's CI check."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from rehab_gym.adaptation import adapt_circle
from rehab_gym.agents.baseline import NestedPolynomialBaseline
from rehab_gym.agents.evaluate import paired_differences, run_episode
from rehab_gym.agents.policies import FixedCircle, OracleCircle
from rehab_gym.agents.registry import parse_policies
from rehab_gym.cli import main
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv


@pytest.fixture(scope="module")
def env() -> RehabCircleEnv:
    return RehabCircleEnv(patients="default", session_s=30.0)


def test_fixed_circle_is_the_prescription(env) -> None:
    policy = FixedCircle(env.action_map)
    action, _ = policy.predict(np.zeros(24, np.float32))
    center, radius = env.action_map.to_circle(action)
    np.testing.assert_allclose(center, 0.0, atol=1e-7)
    assert radius == pytest.approx(0.05, abs=1e-7)
    batch, _ = policy.predict(np.zeros((3, 24), np.float32))
    assert batch.shape == (3, 4)


def test_the_baseline_assesses_then_holds_its_adapted_circle(env, report) -> None:
    policy = NestedPolynomialBaseline(env.action_map)
    assert policy.assessment_s == 21.0
    centers = [policy.spiral_circle(t) for t in (0.0, 3.0, 20.9)]
    assert [c[1] for c in centers] == [0.02, 0.03, 0.07]  # radius 0.02 + 0.01 a, capped
    m, series = run_episode(env, policy, seed=0, series=True)
    result = policy.last_result
    assert result is not None and result.polynomial.degrees == (2, 2, 2)
    report(
        f"baseline on the default patient: least-effort point {np.round(result.minimum_xyz, 3)} "
        f"(interior: {result.minimum.interior}), held circle {np.round(m.final_center_m, 3)} "
        f"r {m.final_radius_m:.3f} m; effort {m.effort_truth:.4f}"
    )
    # after the assessment the circle moves (rate-limited) to the held target and stays
    held = series["center"][-10:]
    assert np.allclose(held, held[-1]) and np.allclose(series["radius"][-10:], m.final_radius_m)
    assert series["radius"][0] < series["radius"][150]  # the spiral's radius grew
    assert env.box.contains(np.array(m.final_center_m))


def test_the_baseline_holds_the_circle_adapted_to_a_known_least_effort_point(env) -> None:
    """A known answer: N_EMG a quadratic of the tip position with its minimum at p*, the
    tip on the circles the baseline commands; it must fit p* and hold adapt_circle(p*)."""
    amap = env.action_map
    policy = NestedPolynomialBaseline(amap)
    p_star = np.array([0.015, -0.01, 0.02])  # (x, y, z), inside the box
    hessian = np.array([[1.0, 0.3, 0.0], [0.3, 2.0, 0.2], [0.0, 0.2, 1.5]])  # positive definite

    def n_emg(p: np.ndarray) -> float:
        return float(0.3 + 20.0 * (p - p_star) @ hessian @ (p - p_star))

    dt, omega = amap.decision_s, 10.0
    tip = np.array([0.0, 0.0, 0.05])  # the first point of the prescription at the origin
    last, obs, held = tip, np.zeros(24), []
    for k in range(round(amap.session_s / dt)):
        t = k * dt
        # the observation after the interval [t - dt, t]: where the tip is, the interval's
        # N_EMG (that of the arc's midpoint, as the baseline assumes) and the time
        obs[0:3], obs[21], obs[23] = (
            tip / 0.1,
            n_emg(0.5 * (last + tip)) if k else 0.0,
            t / amap.session_s,
        )
        action, _ = policy.predict(obs, episode_start=np.array([k == 0]))
        if t >= policy.assessment_s:
            held.append(action)
        center, radius = amap.to_circle(action)  # the tip follows the commanded circle
        phase = omega * (t + dt)
        last, tip = tip, center + radius * np.array([np.sin(phase), 0.0, np.cos(phase)])
    result = policy.last_result
    assert result is not None and result.minimum.interior
    np.testing.assert_allclose(result.minimum_xyz, p_star, atol=1e-6)
    expected = adapt_circle(p_star, amap.box)
    # by hand: r 0.05 leaves the box in z (0.02 + 0.05 > 0.065), r 0.04 fits
    assert expected.radius == pytest.approx(0.04) and expected.center == pytest.approx(p_star)
    assert len(held) == 90 and all(np.array_equal(a, held[0]) for a in held)
    center, radius = amap.to_circle(held[0])
    np.testing.assert_allclose(center, expected.center, atol=1e-6)
    assert radius == pytest.approx(expected.radius, abs=1e-6)


def test_oracle_policy_holds_its_centre(env) -> None:
    policy = OracleCircle(env.action_map, (-0.02, -0.05, 0.015))
    m, _ = run_episode(env, policy, seed=0)
    np.testing.assert_allclose(m.final_center_m, (-0.02, -0.05, 0.015), atol=1e-6)
    assert m.final_radius_m == pytest.approx(0.05, abs=1e-6)


def test_paired_differences_with_a_confidence_interval() -> None:
    """A known t interval: differences 1..5 have mean 3 and sd sqrt(2.5); with
    t(0.975, 4) = 2.776 (tables) the 95 % interval is 3 -+ 2.776 sqrt(2.5 / 5)."""
    reference = [{"patient": f"p{i}", "seed": i, "x": 10.0 * i} for i in range(5)]
    results = [{"patient": f"p{i}", "seed": i, "x": 11.0 * i + 1} for i in reversed(range(5))]
    results.append({"patient": "p9", "seed": 9, "x": 99.0})  # no reference row: not paired
    d = paired_differences(results, reference, "x")
    half = 2.776445 * np.sqrt(2.5 / 5)
    assert d.n == 5 and d.mean == pytest.approx(3.0)
    assert (d.ci_low, d.ci_high) == pytest.approx((3.0 - half, 3.0 + half), abs=1e-5)
    # irregular data: scipy's paired t-test gives the same interval
    rng = np.random.default_rng(3)
    a, b = rng.normal(0.3, 0.1, 12), rng.normal(0.25, 0.1, 12)
    rows = [
        [{"patient": f"p{i}", "seed": 0, "x": float(v)} for i, v in enumerate(x)] for x in (a, b)
    ]
    d = paired_differences(*rows, "x")
    ci = stats.ttest_rel(a, b).confidence_interval(0.95)
    assert d.mean == pytest.approx(np.mean(a - b))
    assert (d.ci_low, d.ci_high) == pytest.approx((ci.low, ci.high), rel=1e-9)
    # no spread: the interval closes on the mean
    same = [{"patient": f"p{i}", "seed": i, "x": 0.5 + 0.1 * i} for i in range(5)]
    shifted = [{**m, "x": m["x"] + 0.5} for m in same]
    d = paired_differences(shifted, same, "x")
    assert d.ci_low == pytest.approx(0.5) and d.ci_high == pytest.approx(0.5)


@pytest.mark.parametrize(
    "text, needle",
    [("", "at least one"), ("magic", "unknown policy"), ("ppo:missing.zip", "no model file")],
)
def test_bad_policy_lists(text, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        parse_policies(text)


def test_the_seeds_of_one_configuration_keep_their_own_names(tmp_path) -> None:
    """Three seeds' best models are three rows, not one merged row; two models that
    would print alike are refused before any session runs."""
    import zipfile

    from rehab_gym.agents.trained import trained_name

    paths = []
    for run in ("a", "b"):
        for s in (0, 1):
            path = tmp_path / run / f"seed_{s}" / "best" / "best_model.zip"
            path.parent.mkdir(parents=True)
            zipfile.ZipFile(path, "w").close()  # a model file as the list's checks see it
            paths.append(path)
    assert trained_name("ppo", paths[1]) == "PPO(seed_1/best_model)"
    assert trained_name("tqc", tmp_path / "m.zip") == "TQC(m)"
    assert parse_policies(f"fixed,ppo:{paths[0]},ppo:{paths[1]},tqc:{paths[2]}")
    with pytest.raises(ValueError, match=r"would both be reported as PPO\(seed_0/best_model\)"):
        parse_policies(f"ppo:{paths[0]},ppo:{paths[2]}")


def test_short_comparison_passes_its_check(tmp_path, capsys, report) -> None:
    """CI's short comparison: the oracle's effort at most the fixed circle's (the same
    radius) and its return at least the fixed circle's and the baseline's."""
    out = tmp_path / "cmp.json"
    code = main(
        [
            "compare",
            "--n-patients",
            "2",
            "--session",
            "40",
            "--check",
            "--json",
            "--oracle-cache",
            str(tmp_path / "oracles.json"),
            "--out",
            str(out),
        ]
    )
    result = json.loads(capsys.readouterr().out)
    by = {p["policy"]: p for p in result["policies"]}
    report(
        "short comparison (2 test patients, 40 s): effort truth "
        + ", ".join(
            f"{k} {v['effort_truth_mean']:.4f} (r {v['radius_m_mean']:.3f} m, return "
            f"{v['episode_return_mean']:.0f})"
            for k, v in by.items()
        )
    )
    assert code == 0, result["check"]
    assert result["provenance"]["package_version"]
    assert json.loads(out.read_text()) == result


def test_the_v0_check_holds_the_oracle_to_the_fixed_circle_and_leaves_the_baseline_free() -> None:
    """The v0 check's claims: the oracle's effort at most the fixed circle's and its
    return at least the fixed circle's and the baseline's; the baseline's effort against
    the fixed circle is measured, not checked (it may be above it)."""
    from rehab_gym.cli.compare import _check

    def table(fixed, base, orc):  # type: ignore[no-untyped-def]
        names = ("FixedCircle", "NestedPolynomialBaseline", "OracleCircle")
        return [
            {"policy": n, "effort_truth_mean": e, "episode_return_mean": r}
            for n, (e, r) in zip(names, (fixed, base, orc), strict=True)
        ]

    assert _check(table((0.02, -700.0), (0.05, -900.0), (0.015, -650.0))) == []
    assert _check(table((0.02, -700.0), (0.01, -900.0), (0.021, -650.0))) == [
        "the oracle's effort is above the fixed circle's at the same radius"
    ]
    assert _check(table((0.02, -700.0), (0.05, -640.0), (0.015, -650.0))) == [
        "the oracle's return -650.0 is below -640.0"
    ]
    assert _check(table((0.02, -600.0), (0.05, -900.0), (0.015, -650.0))) == [
        "the oracle's return -650.0 is below -600.0"
    ]
    assert _check(table((0.02, -700.0), (0.05, -900.0), (0.015, -650.0))[:2]) == [
        "--check needs the fixed, baseline and oracle policies"
    ]


def test_trained_model_round_trips_exactly(tmp_path) -> None:
    """The committed agent (final and best): save and load give the same actions."""
    from pathlib import Path

    run = Path(__file__).resolve().parents[1] / "models" / "ppo_rehab_circle"
    for model_path in (run / "model.zip", run / "best" / "best_model.zip"):
        _round_trip(model_path, tmp_path)


V1_RUNS = [
    ("ppo", "ppo_stack_rehab_circle_v1"),
    ("tqc", "tqc_rehab_circle_v1"),
    ("ppo", "ppo_visits_rehab_circle_v1"),
    ("ppo", "ppo_visits_coarse_rehab_circle_v1"),
    ("ppo", "ppo_residual_rehab_circle_v1"),
    ("ppo", "ppo_residual_visits_rehab_circle_v1"),
]


@pytest.mark.parametrize("algo, run", V1_RUNS)
def test_the_committed_v1_agents_load_and_round_trip_exactly(tmp_path, algo, run) -> None:
    """Every seed's best v1 model (what the README's comparison plays): it loads with
    its statistics, takes the 23-entry observation and acts alike after a save."""
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "models" / run
    seeds = sorted(folder.glob("seed_*/best/best_model.zip"))
    assert len(seeds) >= 3, f"{folder}: fewer than 3 seeds"
    for model_path in seeds:
        _round_trip(model_path, tmp_path, algo, obs_dim=23, action_dim=3)


@pytest.mark.parametrize(
    "run", ["ppo_residual_rehab_circle_v1", "ppo_residual_visits_rehab_circle_v1"]
)
def test_the_committed_residual_agents_play_about_the_population_centre(run) -> None:
    """Each seed's model keeps its residual map, whose reference is the committed
    population centre (read back through v1's own inverse map), at scale 2."""
    from pathlib import Path

    from rehab_gym.agents.policies import load_population
    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    amap = RehabCircleV1Env(patients="validation-000", session_s=1.0).action_map
    folder = Path(__file__).resolve().parents[1] / "models" / run
    seeds = sorted(folder.glob("seed_*/best/best_model.zip"))
    assert len(seeds) >= 3, f"{folder}: fewer than 3 seeds"
    for model_path in seeds:
        policy = TrainedPolicy.load("ppo", model_path)
        center, _ = amap.to_circle(policy.residual.reference)
        assert np.allclose(center, load_population()["center_m"], atol=1e-7)
        assert policy.residual.scale == 2.0


def _round_trip(model_path, tmp_path, algo="ppo", obs_dim=24, action_dim=4) -> None:
    from rehab_gym.agents.trained import TrainedPolicy

    policy = TrainedPolicy.load(algo, model_path)
    obs = np.random.default_rng(0).uniform(-1, 1, (16, obs_dim)).astype(np.float32)
    t = 1.0 / 600  # not a session's start, so a stacked policy keeps one history a row
    obs[:, -1] = t
    actions, _ = policy.predict(obs)
    copy = tmp_path / "copy.zip"
    policy.model.save(str(copy))
    (tmp_path / "copy_vecnormalize.pkl").write_bytes(
        model_path.with_name(f"{model_path.stem}_vecnormalize.pkl").read_bytes()
    )
    loaded = TrainedPolicy.load(algo, copy)
    again, _ = loaded.predict(obs)
    assert actions.shape == (16, action_dim) and np.array_equal(actions, again)
    # what the model was trained on comes with it
    assert (loaded.visit_cells, loaded.visit_min_visits, loaded.trained_decision_s) == (
        policy.visit_cells,
        policy.visit_min_visits,
        policy.trained_decision_s,
    )
    assert policy.obs_rms is not None  # the normalisation statistics came with it


def test_the_committed_probe_residual_agents_replay_the_probe_policys_opening() -> None:
    """Each seed's model keeps the probe's opening at the config's scale and plays only
    after ``for_env``; a seed kept untrained (``best.json`` at step 0) plays the probe
    policy's session within a millimetre (its offsets are the initial network's small
    output), a session that ends past the probe policy's hold."""
    import json
    from pathlib import Path

    from rehab_gym.agents.evaluate import run_episode
    from rehab_gym.agents.probe import ProbeAndVerify
    from rehab_gym.agents.trained import TrainedPolicy
    from rehab_gym.envs.rehab_circle_v1 import RehabCircleV1Env

    folder = Path(__file__).resolve().parents[1] / "models" / "ppo_probe_residual_rehab_circle_v1"
    seeds = sorted(folder.glob("seed_*/best/best_model.zip"))
    assert len(seeds) >= 3, f"{folder}: fewer than 3 seeds"
    env = RehabCircleV1Env(patients="validation-002", session_s=15.0)
    probe, _ = run_episode(env, ProbeAndVerify(env), 3)
    untrained = 0
    for model_path in seeds:
        policy = TrainedPolicy.load("ppo", model_path)
        assert policy.model.probe_lead_in_scale == 1.0 and policy.residual is None
        with pytest.raises(ValueError, match="opens each session with the probe policy"):
            policy.predict(np.zeros(23, np.float32))
        if json.loads(model_path.with_name("best.json").read_text())["timesteps"] == 0:
            untrained += 1
            played, _ = run_episode(env, policy.for_env(env), 3)
            gap = np.abs(np.subtract(played.final_center_m, probe.final_center_m)).max()
            assert 0 < gap < 1e-3, gap
    assert untrained == 2
