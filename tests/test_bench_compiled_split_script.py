"""``scripts/bench_compiled_split.py``: it times what it names (the arguments it edits are
the ones it means) and runs to its table; its timings are never asserted."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_compiled_split.py"
_spec = importlib.util.spec_from_file_location("bench_compiled_split_script", SCRIPT)
assert _spec is not None and _spec.loader is not None
split = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(split)


def test_the_kept_call_is_the_sessions_own_and_the_plan_switch_is_has_patient() -> None:
    env, session, call, state = split.capture(warm_steps=2)
    try:
        ticks = call[2]
        assert ticks[0] == session.model._address and ticks[1] == session.data._address
        assert ticks[split._HAS_PATIENT] is True  # the session has a patient
        steps = ticks[split._N_TICKS] * ticks[split._STEPS_PER_TICK]
        assert steps == round(env.decision_s / session.model.opt.timestep)
        # the kept state is the one before the call: its time is the interval's start
        t_start = ticks[split.position("t_start")]
        assert state[0] == t_start
        assert abs(session.time - steps * session.model.opt.timestep - t_start) < 1e-9
        assert np.isfinite(state).all()
    finally:
        env.close()


def test_the_arm_calls_run_on_the_sessions_arm_model_at_the_intervals_planned_postures() -> None:
    env, session, call, _ = split.capture(warm_steps=2)
    try:
        controller = session.controller
        plan = call[2][split.position("plan")]
        assert plan[0] == controller.arm_model._address and plan[1] == controller.arm_data._address
        targets = plan[split.PLAN_TARGETS]
        n_ticks = call[2][split._N_TICKS]
        assert targets.shape == (n_ticks, 5, 3)
        # the kept call planned these ticks: the arm's last planned posture is the last target
        assert np.array_equal(controller.arm_data.qpos, targets[-1, 0])
        parts, n_postures = split.arm_parts(session, call)
        assert list(parts) == list(split.ARM_CALLS) and n_postures == n_ticks
        controller.arm_data.qpos[:] = 0.0
        controller.arm_data.ten_length[:] = 0.0
        parts["mj_fwdPosition"](1)  # at every planned posture, the last one last
        assert np.array_equal(controller.arm_data.qpos, targets[-1, 0])
        reference = mujoco.MjData(controller.arm_model)  # the bindings' own call there
        reference.qpos[:] = targets[-1, 0]
        mujoco.mj_fwdPosition(controller.arm_model, reference)
        assert np.array_equal(controller.arm_data.ten_length, reference.ten_length)
    finally:
        env.close()


def test_the_script_prints_its_two_tables() -> None:
    run = subprocess.run(
        [sys.executable, str(SCRIPT), "--repeats", "1", "--inner", "2"],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    rows = [line for line in run.stdout.splitlines() if "us/step" in line]
    assert len(rows) == 4
    assert [r.split("  ")[0].strip() for r in rows] == [
        "run_interval (whole call)", "run_ticks", "run_ticks, no patient plan", "mj_step alone",
    ]  # fmt: skip
    assert rows[3].rstrip().endswith("1.000 x mj_step")
    tick_rows = [
        line.split("  ")[0].strip() for line in run.stdout.splitlines() if "us/tick" in line
    ]
    assert tick_rows == ["the plan (run_ticks less no plan)", *split.ARM_CALLS]
