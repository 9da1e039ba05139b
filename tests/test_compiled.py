"""The compiled loops give what their readable references give."""

from __future__ import annotations

import numpy as np
import pytest

from rehab_gym import paper
from rehab_gym.compiled import static_optimization as compiled_so
from rehab_gym.physiology import static_optimization as so
from rehab_gym.physiology.patient import DEFAULT_PATIENT, get_patient
from rehab_gym.session import CoupledSession, SessionLog, UnstableSimulation
from rehab_gym.trajectories import Circle, VerticalSpiral


def _problems(rng: np.random.Generator, n: int, torque_scale: float):
    for _ in range(n):
        a_mat = rng.normal(size=(3, 8)) * rng.uniform(1.0, 60.0)
        r = rng.normal(size=3) * rng.uniform(0.1, torque_scale)
        yield a_mat, r, float(rng.uniform(0.0, 0.05))


def _cost(a, a_mat, r, lower) -> float:
    """The objective both solvers minimise."""
    return float(np.sum((a - lower) ** 2) + so.DEFAULT_MU * np.sum((a_mat @ a - r) ** 2))


def test_compiled_static_optimisation_matches_the_reference(rng) -> None:
    n_newton = 0
    for a_mat, r, lower in _problems(rng, 400, 200.0):
        ref = so.min_activation_batch(a_mat[None], r[None], lower=lower)[0]
        out, warm = np.empty(8), np.zeros(3)
        converged = compiled_so.min_activation(
            a_mat, r, np.full(8, lower), so.DEFAULT_MU, 1e-10, 60, warm, out
        )
        n_newton += converged
        # where the problem is ill-conditioned the minimiser is flat: compare the cost too
        assert _cost(out, a_mat, r, lower) <= _cost(ref, a_mat, r, lower) * (1 + 1e-12) + 1e-15
        np.testing.assert_allclose(out, ref, atol=1e-6)
        assert np.all(out >= lower - 1e-15) and np.all(out <= 1.0 + 1e-15)
    assert 50 < n_newton < 400  # both the Newton path and the fallback were exercised


def test_compiled_fallback_is_scipys_bounded_least_squares(rng) -> None:
    for a_mat, r, lower in _problems(rng, 300, 2000.0):
        upper = np.full(8, 1.0 - lower)
        ref = so._bounded_least_squares(a_mat, r, so.DEFAULT_MU, upper)
        out = np.empty(8)
        compiled_so._bounded_least_squares(a_mat, r, so.DEFAULT_MU, upper, out)
        assert _cost(out, a_mat, r, 0.0) <= _cost(ref, a_mat, r, 0.0) * (1 + 1e-12)
        assert np.all(out >= 0.0) and np.all(out <= upper)


def _patient(name: str | None):
    if name is None:
        return None
    return DEFAULT_PATIENT if name == "default" else get_patient(name)


def _session_log(compiled: bool, patient, trajectory, runs, gains=None) -> dict:
    s = CoupledSession(patient, np.random.default_rng(3), gains=gains, compiled=compiled)
    log = SessionLog()
    for n in runs:
        s.run(trajectory, n, log)
    out = log.arrays()
    out["final_act"] = s.data.act.copy()
    return out


@pytest.mark.parametrize(
    ("patient", "trajectory", "runs"),
    [
        ("test-002", Circle(radius=0.04), [20] * 30),  # the environment's decisions
        ("default", Circle(radius=0.05), [7, 1, 33, 200, 3]),  # uneven cuts
        (None, Circle(radius=0.05), [20] * 10),  # the free device
    ],
)
def test_compiled_session_is_the_reference_session(patient, trajectory, runs) -> None:
    p = _patient(patient)
    ref = _session_log(False, p, trajectory, runs)
    fast = _session_log(True, p, trajectory, runs)
    assert set(ref) == set(fast)
    for key, value in ref.items():
        assert value.shape == fast[key].shape, key
        if value.dtype.kind in "bi":
            assert np.array_equal(value, fast[key]), key
        else:
            np.testing.assert_allclose(fast[key], value, rtol=0, atol=1e-9, err_msg=key)


def test_compiled_session_through_the_vertical_spirals_saturation() -> None:
    """The level jumps saturate the motors: the limit shift acts the same in both forms."""
    gains = paper.pdg_gains("vertical_spiral")
    runs = [20] * 100  # 10 s: the first level jump at 8 s
    ref = _session_log(False, DEFAULT_PATIENT, VerticalSpiral(), runs, gains)
    fast = _session_log(True, DEFAULT_PATIENT, VerticalSpiral(), runs, gains)
    assert ref["saturated"].any()
    for key in ("q", "tip", "torque", "activation"):
        np.testing.assert_allclose(fast[key], ref[key], rtol=0, atol=1e-8, err_msg=key)


def test_compiled_session_reports_a_blown_up_state() -> None:
    s = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(0), compiled=True)
    s.data.qvel[:] = 1e12
    with pytest.raises(UnstableSimulation, match=r"unstable near t = 0\.00"):
        s.run(Circle(radius=0.05), 4)


def test_the_compiled_loop_is_given_only_prepared_ticks() -> None:
    s = CoupledSession(DEFAULT_PATIENT, np.random.default_rng(0))
    ctl = s.controller
    assert ctl is not None
    ctl.begin(Circle(radius=0.05), 0.0, 5)
    with pytest.raises(ValueError, match="prepared ticks"):
        ctl.compiled_args(6)
    ctl.rng = None
    with pytest.raises(RuntimeError, match="no generator"):
        ctl.compiled_args(5)


def test_a_non_finite_request_never_counts_as_converged(rng) -> None:
    a_mat, r, lower = next(_problems(rng, 1, 10.0))
    warm, out = np.array([0.1, -0.2, 0.3]), np.empty(8)
    r[1] = np.nan
    assert not compiled_so.min_activation(a_mat, r, np.full(8, lower), 1e4, 1e-10, 60, warm, out)
    np.testing.assert_array_equal(warm, [0.1, -0.2, 0.3])  # the next tick's warm start is kept


def test_the_loops_cache_is_dropped_when_a_file_it_compiles_in_changes(tmp_path) -> None:
    from rehab_gym.compiled.cache import drop_stale_cache

    module, dep = tmp_path / "loop.py", tmp_path / "dep.py"
    module.write_text("# the loop")
    dep.write_text("CONSTANT = 1")
    cached = tmp_path / "__pycache__" / "loop.run-10.py311.nbi"
    other = tmp_path / "__pycache__" / "dep.f-3.py311.nbi"
    assert drop_stale_cache(module, (dep,))  # no stamp yet
    cached.write_text("code")
    other.write_text("code")
    assert not drop_stale_cache(module, (dep,)) and cached.exists()  # unchanged: kept
    dep.write_text("CONSTANT = 2")
    assert drop_stale_cache(module, (dep,))
    assert not cached.exists() and other.exists()  # only the loop's own cache goes
