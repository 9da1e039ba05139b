"""Where the compiled decision interval's time goes beyond ``mj_step``.

    .venv/bin/python scripts/bench_compiled_split.py [--repeats 5] [--inner 200]

``rehab-gym bench`` splits one environment's overhead ratio into its compiled decision
intervals and the Python around them. This script splits the compiled part further. It
takes one decision interval of ``RehabCircle-v0`` under the fixed circle (the 51st of a
session of the default patient, seed 0), keeps the arguments of its compiled call and
MuJoCo's state before it, and times, from that same state every time, interleaved:

1. the whole call, :func:`rehab_gym.compiled.session_loop.run_interval` (the path
   sampled and prepared, the ticks, the summary's sums and the EMG);
2. its ticks alone, :func:`~rehab_gym.compiled.session_loop.run_ticks` (the patient's
   plan, the servos' read-outs and limits, ``mj_step``, the state written out);
3. the ticks without the patient's plan (the muscles keep the controls of the interval
   in the buffer);
4. ``mujoco.mj_step`` alone for the same number of steps, from Python in one call, as
   ``rehab-gym bench``'s physics limit runs it.

Printed per physics step and against ``mj_step`` alone, never asserted. The differences
are the costs of the parts: 1 − 2 the path and the sums, 2 − 3 the patient's plan,
3 − 4 what every step adds to ``mj_step``.

A second table splits the plan's MuJoCo calls on the patient's arm model, per tick, at
the interval's own planned postures, from compiled loops (no Python between calls):
``mj_fwdPosition`` (the arm's tendon geometry), two of its stages alone
(``mj_kinematics``, ``mj_tendon``), and the inverse dynamics from the position stage on
(``mj_inverseSkip``), against the plan's whole cost per tick (2 − 3 above).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np
from numba import njit

from rehab_gym.agents.policies import FixedCircle
from rehab_gym.compiled import session_loop
from rehab_gym.compiled.mujoco_c import _model_data_call, mj_inverse_skip
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv


def position(name: str) -> int:
    """The position of argument ``name`` among
    :func:`~rehab_gym.compiled.session_loop.run_ticks`' arguments."""
    return session_loop.run_ticks.py_func.__code__.co_varnames.index(name)


_HAS_PATIENT = position("has_patient")
_N_TICKS = position("n_ticks")
_STEPS_PER_TICK = position("steps_per_tick")
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_POSITION_STAGE = int(mujoco.mjtStage.mjSTAGE_POS)
#: the position of the planned ticks' ``targets`` in ``run_ticks``' ``plan`` (the order in
#: which :func:`~rehab_gym.compiled.session_loop._plan` unpacks it)
PLAN_TARGETS = 6
#: the plan's MuJoCo calls on the arm model that the second table times
ARM_CALLS = ("mj_fwdPosition", "mj_kinematics", "mj_tendon", "mj_inverseSkip")


def _posture_loop(name: str) -> Callable[..., None]:
    """A compiled loop that calls MuJoCo's ``name`` on the arm model once per planned
    posture, ``repeats`` times over. Before each call it sets the arm's ``qpos`` to the
    posture; ``mj_kinematics`` and ``mj_tendon`` alone so do their own work only
    (``mj_tendon`` wraps the tendons at the sites the last kinematics placed: the same
    work). ``mj_inverseSkip`` runs from the position stage the arm data holds (the last
    ``mj_fwdPosition``'s), whose cost hardly depends on the posture."""
    skip = name == "mj_inverseSkip"
    call = mj_inverse_skip if skip else _model_data_call(name)

    @njit(nogil=True)
    def loop(m, d, qpos, postures, repeats):  # type: ignore[no-untyped-def]
        for _ in range(repeats):
            for j in range(postures.shape[0]):
                if not skip:
                    for i in range(3):
                        qpos[i] = postures[j, i]
                    call(m, d)
                else:
                    call(m, d, _POSITION_STAGE, 0)

    return loop  # type: ignore[no-any-return]


def arm_parts(session: Any, call: tuple[Any, ...]) -> tuple[dict[str, Callable[[int], None]], int]:
    """For each of :data:`ARM_CALLS`, a function that runs it ``repeats`` times at every
    planned posture of the kept interval (the plan's targets, ``targets[j, 0]``), on the
    session's own arm model; and the number of postures (the interval's ticks)."""
    controller = session.controller
    am, ad = controller.arm_model, controller.arm_data
    targets = call[2][position("plan")][PLAN_TARGETS]
    postures = np.ascontiguousarray(targets[:, 0, :])
    m, d = np.uint64(am._address), np.uint64(ad._address)
    parts = {}
    for name in ARM_CALLS:
        loop = _posture_loop(name)
        parts[name] = lambda repeats, loop=loop: loop(m, d, ad.qpos, postures, repeats)
    return parts, len(postures)


def capture(warm_steps: int = 50) -> tuple[Any, Any, tuple[Any, ...], np.ndarray]:
    """The session, its model, one interval's compiled-call arguments and the state
    before that call."""
    env = RehabCircleEnv(patients="default", session_s=60.0)
    policy = FixedCircle(env.action_map)
    obs, _ = env.reset(seed=0)
    for _ in range(warm_steps):
        obs, *_ = env.step(policy.predict(obs)[0])
    session = env.session
    assert session is not None
    kept: dict[str, Any] = {}
    compiled = session_loop.run_interval

    def keep(*args: Any) -> Any:
        kept["args"] = args
        kept["state"] = np.empty(mujoco.mj_stateSize(session.model, _STATE))
        mujoco.mj_getState(session.model, session.data, kept["state"], _STATE)
        return compiled(*args)

    session_loop.run_interval = keep
    try:
        env.step(policy.predict(obs)[0])
    finally:
        session_loop.run_interval = compiled
    return env, session, kept["args"], kept["state"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="rounds of the four, interleaved")
    parser.add_argument("--inner", type=int, default=200, help="calls of each per round")
    args = parser.parse_args()

    env, session, call, state = capture()
    model, data = session.model, session.data
    ticks = call[2]
    steps = ticks[_N_TICKS] * ticks[_STEPS_PER_TICK]
    no_plan = (*ticks[:_HAS_PATIENT], False, *ticks[_HAS_PATIENT + 1 :])
    parts: dict[str, Callable[[], Any]] = {
        "run_interval (whole call)": lambda: session_loop.run_interval(*call),
        "run_ticks": lambda: session_loop.run_ticks(*ticks),
        "run_ticks, no patient plan": lambda: session_loop.run_ticks(*no_plan),
        "mj_step alone": lambda: mujoco.mj_step(model, data, steps),
    }
    for name, fn in list(parts.items())[:3]:  # each runs to the end from the kept state
        mujoco.mj_setState(model, data, state, _STATE)
        status = fn()
        status = status[0] if isinstance(status, tuple) else status
        if status != session_loop.COMPLETED:
            raise SystemExit(f"{name} stopped early at step {status}")
    per_step: dict[str, list[float]] = {name: [] for name in parts}
    for _ in range(args.repeats):
        for name, fn in parts.items():
            wall = 0.0
            for _ in range(args.inner):
                mujoco.mj_setState(model, data, state, _STATE)
                start = time.perf_counter()
                fn()
                wall += time.perf_counter() - start
            per_step[name].append(wall / args.inner / steps * 1e6)
    arm, n_postures = arm_parts(session, call)
    for fn in arm.values():
        fn(1)  # compiled outside the timing
    per_tick: dict[str, list[float]] = {name: [] for name in arm}
    for _ in range(args.repeats):
        for name, fn in arm.items():
            start = time.perf_counter()
            fn(args.inner)
            per_tick[name].append((time.perf_counter() - start) / args.inner / n_postures * 1e6)
    env.close()
    base = statistics.median(per_step["mj_step alone"])
    print(
        f"one decision interval: {steps} physics steps, {ticks[_N_TICKS]} ticks; "
        f"median [min .. max] of {args.repeats} rounds of {args.inner} calls"
    )
    for name, values in per_step.items():
        med = statistics.median(values)
        print(
            f"{name:28s} {med:6.2f} us/step  [{min(values):.2f} .. {max(values):.2f}]"
            f"  {med / base:.3f} x mj_step"
        )
    spt = ticks[_STEPS_PER_TICK]
    plan = (
        statistics.median(per_step["run_ticks"])
        - statistics.median(per_step["run_ticks, no patient plan"])
    ) * spt
    print(f"the patient's plan, per tick, on its arm model ({n_postures} planned postures)")
    print(f"{'the plan (run_ticks less no plan)':34s} {plan:6.2f} us/tick")
    for name, values in per_tick.items():
        med = statistics.median(values)
        print(f"{name:34s} {med:6.2f} us/tick  [{min(values):.2f} .. {max(values):.2f}]")


if __name__ == "__main__":
    main()
