"""Policies behind one protocol, the evaluator, and the comparison's CI check."""

from __future__ import annotations

import json

import numpy as np
import pytest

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


def test_oracle_policy_holds_its_centre(env) -> None:
    policy = OracleCircle(env.action_map, (-0.02, -0.05, 0.015))
    m, _ = run_episode(env, policy, seed=0)
    np.testing.assert_allclose(m.final_center_m, (-0.02, -0.05, 0.015), atol=1e-6)
    assert m.final_radius_m == pytest.approx(0.05, abs=1e-6)


def test_paired_differences_with_a_confidence_interval() -> None:
    a = [{"patient": f"p{i}", "seed": i, "x": 1.0 + 0.1 * i} for i in range(5)]
    b = [{"patient": f"p{i}", "seed": i, "x": 0.5 + 0.1 * i} for i in range(5)]
    d = paired_differences(a, b, "x")
    assert d.mean == pytest.approx(0.5) and d.n == 5
    assert d.ci_low == pytest.approx(0.5) and d.ci_high == pytest.approx(0.5)


@pytest.mark.parametrize(
    "text, needle",
    [("", "at least one"), ("magic", "unknown policy"), ("ppo:missing.zip", "no model file")],
)
def test_bad_policy_lists(text, needle) -> None:
    with pytest.raises(ValueError, match=needle):
        parse_policies(text)


def test_short_comparison_passes_its_check(tmp_path, capsys, report) -> None:
    """CI's short comparison: baseline below the fixed circle, oracle at least as good."""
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


def test_trained_model_round_trips_exactly(tmp_path) -> None:
    """The committed agent (final and best): save and load give the same actions."""
    from pathlib import Path

    run = Path(__file__).resolve().parents[1] / "models" / "ppo_rehab_circle"
    for model_path in (run / "model.zip", run / "best" / "best_model.zip"):
        _round_trip(model_path, tmp_path)


def _round_trip(model_path, tmp_path) -> None:
    from rehab_gym.agents.trained import TrainedPolicy

    policy = TrainedPolicy.load("ppo", model_path)
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 24)).astype(np.float32)
    actions, _ = policy.predict(obs)
    copy = tmp_path / "copy.zip"
    policy.model.save(str(copy))
    (tmp_path / "copy_vecnormalize.pkl").write_bytes(
        model_path.with_name(f"{model_path.stem}_vecnormalize.pkl").read_bytes()
    )
    again, _ = TrainedPolicy.load("ppo", copy).predict(obs)
    assert actions.shape == (16, 4) and np.array_equal(actions, again)
    assert policy.obs_rms is not None  # the normalisation statistics came with it
