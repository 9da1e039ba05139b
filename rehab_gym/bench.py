"""Benchmarks: how close the environment runs to the physics engine's own speed.

Every figure is the median of ``repeats`` runs with its spread (min-max), measured in
one process on the same machine. Timings are printed, never asserted (``make test`` only
runs ``bench --quick`` as a smoke check).
"""

from __future__ import annotations

import contextlib
import resource
import statistics
import time
from collections.abc import Callable, Iterator
from typing import Any

import mujoco
import numpy as np


def _timed(fn: Callable[[], Any], repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def _stat(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


#: the physics limit and the environment alternate in slices of this much simulated time
SLICE_S = 1.0


def _physics_limit_slices(session_s: float) -> tuple[Callable[[int], None], int, int]:
    """The physics limit: the env's own compiled model (device servos + arm) stepped by
    ``mj_step`` under fixed controls; the servos hold the home pose (``u = Kp q_home``)
    and every muscle gets 0.1. Returns ``run(k)``, which runs slice ``k`` of a session
    (slice 0 starts it), the number of slices and the session's physics steps."""
    from rehab_gym import paper
    from rehab_gym.device.physics import DevicePhysics
    from rehab_gym.physiology.patient import DEFAULT_PATIENT
    from rehab_gym.scene import SceneIndex, build_scene, place_arm_at_tip

    gains = paper.pdg_gains("circle")
    model = build_scene(DEFAULT_PATIENT, pd_gains=gains)
    data = mujoco.MjData(model)
    idx = SceneIndex.of(model)
    device = DevicePhysics(model, data)
    n = round(session_s / model.opt.timestep)
    per_slice = max(1, round(SLICE_S / model.opt.timestep))
    slices = -(-n // per_slice)

    def run(k: int) -> None:
        if k == 0:
            device.reset()
            place_arm_at_tip(model, data, DEFAULT_PATIENT, idx)
            data.ctrl[idx.motors] = gains.kp_array * device.kinematics.home
            data.ctrl[idx.muscles] = 0.1
        mujoco.mj_step(model, data, min(per_slice, n - k * per_slice))

    return run, slices, n


def _environment_slices(session_s: float, slices: int) -> tuple[Callable[[int], None], int]:
    """One session of ``RehabCircle-v0`` under the fixed-circle policy, in ``slices``
    slices (slice 0 resets); returns ``run(k)`` and the session's ``env.step`` count.
    The scene is compiled and the compiled code loaded outside the timing."""
    from rehab_gym.agents.policies import FixedCircle
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    env = RehabCircleEnv(patients="default", session_s=session_s)
    policy = FixedCircle(env.action_map)
    steps = round(session_s / env.decision_s)
    bounds = np.linspace(0, steps, slices + 1).round().astype(int)
    state: dict[str, Any] = {}

    def run(k: int) -> None:
        if k == 0:
            state["obs"], _ = env.reset(seed=0)
        obs = state["obs"]
        for _ in range(bounds[k + 1] - bounds[k]):
            action, _ = policy.predict(obs)
            obs, *_ = env.step(action)
        state["obs"] = obs

    for k in range(slices):  # a first session outside the timing
        run(k)
    return run, steps


@contextlib.contextmanager
def _timing_compiled_calls() -> Iterator[list[float]]:
    """Within the block, every call of the one environment's compiled decision interval
    (:func:`rehab_gym.compiled.session_loop.run_interval`, as
    :meth:`rehab_gym.session.CoupledSession.run_interval` calls it) adds its wall time to
    the list yielded (one entry); the call itself is unchanged."""
    from rehab_gym.compiled import session_loop

    compiled = session_loop.run_interval
    spent = [0.0]

    def timed(*args: Any) -> Any:
        start = time.perf_counter()
        try:
            return compiled(*args)
        finally:
            spent[0] += time.perf_counter() - start

    session_loop.run_interval = timed
    try:
        yield spent
    finally:
        session_loop.run_interval = compiled


def physics_and_environment(session_s: float, repeats: int) -> dict[str, Any]:
    """The physics limit and the environment for the same simulated time, interleaved.

    Each repetition runs one session of each, alternating in slices of :data:`SLICE_S`
    simulated seconds, and sums each one's wall time: both see the machine in the same
    states, which matters on a shared machine whose speed drifts. The overhead ratio
    (environment wall time / physics-limit wall time) is computed per repetition, and
    split in two: the environment's compiled decision intervals alone against the
    physics limit (what is left with no Python at all: the patient's plan, the path, the
    armband, the state read-outs), and the rest, the Python around the calls.
    """
    physics, slices, n = _physics_limit_slices(session_s)
    env, steps = _environment_slices(session_s, slices)
    p_walls, e_walls, c_walls = [], [], []
    for _ in range(repeats):
        p_wall = e_wall = 0.0
        with _timing_compiled_calls() as compiled:
            for k in range(slices):
                p_wall += _timed(lambda k=k: physics(k), 1)[0]
                e_wall += _timed(lambda k=k: env(k), 1)[0]
        p_walls.append(p_wall)
        e_walls.append(e_wall)
        c_walls.append(compiled[0])
    ratios = [e / p for e, p in zip(e_walls, p_walls, strict=True)]
    compiled_ratios = [c / p for c, p in zip(c_walls, p_walls, strict=True)]
    python_ratios = [(e - c) / p for e, c, p in zip(e_walls, c_walls, p_walls, strict=True)]
    return {
        "physics_limit": {
            "wall_s": _stat(p_walls),
            "sim_s_per_wall_s": _stat([session_s / w for w in p_walls]),
            "physics_steps": n,
        },
        "environment": {
            "wall_s": _stat(e_walls),
            "sim_s_per_wall_s": _stat([session_s / w for w in e_walls]),
            "env_steps_per_s": _stat([steps / w for w in e_walls]),
            "env_steps": steps,
        },
        "slice_s": SLICE_S,
        "overhead_ratio": _stat(ratios),
        "overhead_compiled_ratio": _stat(compiled_ratios),
        "overhead_python_ratio": _stat(python_ratios),
        "compiled_interval_wall_s": _stat(c_walls),
    }


def vectorised(n_steps: int, repeats: int) -> dict[str, Any]:
    """SB3 ``SubprocVecEnv`` with 2 workers: aggregate environment steps per second."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    venv = SubprocVecEnv([lambda: RehabCircleEnv(patients="default") for _ in range(2)])
    venv.reset()
    actions = np.zeros((2, 4), np.float32)
    actions[:, 3] = 1 / 3  # the prescription's radius

    def run() -> None:
        for _ in range(n_steps):
            venv.step(actions)

    walls = _timed(run, repeats)
    venv.close()
    return {"workers": 2, "steps_per_s": _stat([2 * n_steps / w for w in walls])}


def _two_rollouts(session_s: float) -> tuple[Callable[[], None], Callable[[], None]]:
    """The machine's own ceiling for two sessions on two threads: the physics limit's
    scene and controls (:func:`_physics_limit_slices`), two sessions rolled out by
    MuJoCo's ``mujoco.rollout``, one after the other on one ``MjData`` or side by side
    on two (its thread pool). Returns ``(serial, threaded)``."""
    from mujoco import rollout

    from rehab_gym import paper
    from rehab_gym.device.physics import DevicePhysics
    from rehab_gym.physiology.patient import DEFAULT_PATIENT
    from rehab_gym.scene import SceneIndex, build_scene, place_arm_at_tip

    gains = paper.pdg_gains("circle")
    model = build_scene(DEFAULT_PATIENT, pd_gains=gains)
    data = mujoco.MjData(model)
    idx = SceneIndex.of(model)
    device = DevicePhysics(model, data)
    device.reset()
    place_arm_at_tip(model, data, DEFAULT_PATIENT, idx)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    n = round(session_s / model.opt.timestep)
    ctrl = np.zeros((2, n, model.nu))
    ctrl[:, :, idx.motors] = gains.kp_array * device.kinematics.home
    ctrl[:, :, idx.muscles] = 0.1
    initial = np.stack([state, state])
    datas = [mujoco.MjData(model) for _ in range(2)]
    pool, one = rollout.Rollout(nthread=2), rollout.Rollout(nthread=0)

    def serial() -> None:
        one.rollout(model, datas[0], initial, ctrl, nstep=n, chunk_size=1)

    def threaded() -> None:
        pool.rollout(model, datas, initial, ctrl, nstep=n, chunk_size=1)

    return serial, threaded


#: the batch sizes :func:`batched` measures
BATCH_SIZES = (1, 2, 4, 8)

#: at most this many of the cores available are timed one by one (:func:`_core_speeds`)
MAX_CORES_TIMED = 8


def _core_speeds(run: Callable[[], None]) -> list[float] | None:
    """``run()``'s speed (1 / wall time) with the calling thread on each core available
    in turn (at most :data:`MAX_CORES_TIMED`), its affinity restored after; ``None``
    where a thread's cores cannot be chosen (not Linux) or there is one core. The cores
    of a shared virtual machine need not be equally fast, and two threads can do no
    more than the sum of their two cores' speeds."""
    import os

    if not hasattr(os, "sched_setaffinity"):
        return None
    mask = os.sched_getaffinity(0)
    if len(mask) < 2:
        return None
    speeds = []
    try:
        for core in sorted(mask)[:MAX_CORES_TIMED]:
            os.sched_setaffinity(0, {core})
            speeds.append(1.0 / _timed(run, 1)[0])
    finally:
        os.sched_setaffinity(0, mask)
    return speeds


def batched(session_s: float, repeats: int) -> dict[str, Any]:
    """The batched vector env (:mod:`rehab_gym.envs.vector`) at :data:`BATCH_SIZES`
    against one environment, interleaved: each repetition runs one session of one
    environment, then one of every batch (all under the fixed circle, from the same
    seeds, so every variant simulates the same sessions), and the ratios are taken per
    repetition. ``batched_speedup_2`` = batch of 2 / one environment (steps per second);
    ``per_env_cost_ratio_8`` = (the batch of 8's wall time per environment step) /
    (one environment's / the cores), 1 when 8 sessions use every core fully.
    ``physics_two_threads_speedup`` is what the machine gives bare physics on two
    threads (:func:`_two_rollouts`), measured in the same repetitions: the ceiling
    ``batched_speedup_2`` is to be read against. ``slowest_core_speed`` is the same bare
    physics on one thread pinned to each core in turn, the slowest core's speed over the
    fastest's (``None`` where cores cannot be chosen): two threads give at most 1 plus
    it (:func:`_core_speeds`)."""
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
    from rehab_gym.envs.vector import RehabCircleVectorEnv, available_cores

    single = RehabCircleEnv(patients="default", session_s=session_s)
    steps = single.max_decisions
    action = np.array([0.0, 0.0, 0.0, 1 / 3], np.float32)  # the prescription, at the origin
    batches = {
        n: RehabCircleVectorEnv(n, env_class=RehabCircleEnv, patients="default",
                                session_s=session_s, autoreset_mode="SameStep")
        for n in BATCH_SIZES
    }  # fmt: skip

    def run_single() -> None:
        single.reset(seed=0)
        for _ in range(steps):
            single.step(action)

    def run_batch(n: int) -> None:
        venv = batches[n]
        venv.reset(seed=0)
        actions = np.repeat(action[None], n, axis=0)
        for _ in range(steps):
            venv.step(actions)

    serial, threaded = _two_rollouts(session_s)
    run_single()  # the scenes built and the compiled code loaded outside the timing
    for n in BATCH_SIZES:
        run_batch(n)
    serial()
    threaded()
    rates: dict[int, list[float]] = {n: [] for n in BATCH_SIZES}
    one: list[float] = []
    ceiling: list[float] = []
    slowest: list[float] = []
    for _ in range(repeats):
        one.append(steps / _timed(run_single, 1)[0])
        for n in BATCH_SIZES:
            rates[n].append(n * steps / _timed(lambda n=n: run_batch(n), 1)[0])
        ceiling.append(_timed(serial, 1)[0] / _timed(threaded, 1)[0])
        speeds = _core_speeds(serial)
        if speeds is not None:
            slowest.append(min(speeds) / max(speeds))
    for venv in batches.values():
        venv.close()
    cores = available_cores()
    return {
        "physics_two_threads_speedup": _stat(ceiling),
        "slowest_core_speed": _stat(slowest) if slowest else None,
        "cores": cores,
        "threads": {str(n): batches[n].threads for n in BATCH_SIZES},
        "session_s": session_s,
        "one_env_steps_per_s": _stat(one),
        "batched_steps_per_s": {str(n): _stat(rates[n]) for n in BATCH_SIZES},
        "batched_speedup_2": _stat([b / a for a, b in zip(one, rates[2], strict=True)]),
        "per_env_cost_ratio_8": _stat([cores * a / b for a, b in zip(one, rates[8], strict=True)]),
    }


def reference_reacher(n_steps: int, repeats: int) -> dict[str, Any]:
    """gymnasium's ``Reacher-v5`` ``env.step`` calls per second (a figure RL users know)."""
    import gymnasium as gym

    try:
        env = gym.make("Reacher-v5")
    except Exception as err:  # gymnasium's MuJoCo envs may not load with this MuJoCo
        return {"error": f"{type(err).__name__}: {err}"}
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)

    def run() -> None:
        for _ in range(n_steps):
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                env.reset()

    walls = _timed(run, repeats)
    env.close()
    return {"steps_per_s": _stat([n_steps / w for w in walls])}


def characterisation(repeats: int) -> dict[str, Any]:
    """Fit the nested polynomial on 56 s of 200 Hz samples and find all critical points."""
    from rehab_gym.effort import fit_nested_polynomial, list_critical_points
    from rehab_gym.trajectories import VerticalSpiral

    rng = np.random.default_rng(0)
    t = np.arange(0, 56.0, 1 / 200)
    p = VerticalSpiral()(t).position
    x = np.stack([p[:, 0], p[:, 2], p[:, 1]], axis=1) + rng.normal(0, 1e-3, (t.size, 3))
    y = 300 + 2e4 * np.sum((x - [0.01, -0.01, 0.02]) ** 2, axis=1) + rng.normal(0, 5, t.size)
    lo, hi = x.min(axis=0), x.max(axis=0)

    def run() -> None:
        poly = fit_nested_polynomial(x, y, 2, ("x", "z", "y"))
        list_critical_points(poly, lo, hi)

    walls = _timed(run, repeats)
    return {"samples": int(t.size), "ms": _stat([1e3 * w for w in walls])}


def emg_filter(n: int, repeats: int) -> dict[str, Any]:
    """The paper's kernel filter, streaming (recursive) and direct (convolution) forms."""
    from rehab_gym.physiology.emg_filter import kernel_filter_direct, kernel_filter_streaming

    x = np.abs(np.random.default_rng(0).normal(size=(n, 8)))
    stream = _timed(lambda: kernel_filter_streaming(x), repeats)
    direct = _timed(lambda: kernel_filter_direct(x), repeats)
    return {
        "samples": n * 8,
        "streaming_samples_per_s": _stat([n * 8 / w for w in stream]),
        "direct_samples_per_s": _stat([n * 8 / w for w in direct]),
    }


#: the parts of ``env.step`` the profile reports: (label, function name, defining module)
PROFILE_PARTS = (
    ("env.step, all", "step", "rehab_gym/envs/session_env.py"),
    ("  session: CoupledSession.run_interval", "run_interval", "rehab_gym/session.py"),
    ("    Python: the draws and the call's arguments", "interval_job", "rehab_gym/session.py"),
    ("      armband: random draws", "draw", "rehab_gym/physiology/emg.py"),
    (
        "    compiled, one call: path, loop (mj_step + patient), EMG, sums",
        "run_interval",
        "compiled/session_loop.py",
    ),
    ("    Python: the summary", "interval_summary", "rehab_gym/session.py"),
    ("  reward, observation, info", "_score", "rehab_gym/envs/session_env.py"),
)


def environment_profile(session_s: float) -> dict[str, Any]:
    """cProfile of ``env.step`` under the fixed circle: cumulative seconds of its parts.

    cProfile adds its own cost to every Python call, so the shares are indicative; the
    timings of :func:`environment` are the ones to quote.
    """
    import cProfile
    import pstats

    from rehab_gym.agents.policies import FixedCircle
    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    env = RehabCircleEnv(patients="default", session_s=session_s)
    policy = FixedCircle(env.action_map)
    steps = round(session_s / env.decision_s)
    obs, _ = env.reset(seed=0)
    env.step(policy.predict(obs)[0])  # loads the compiled loop outside the profile
    obs, _ = env.reset(seed=0)
    profiler = cProfile.Profile()
    profiler.enable()
    for _ in range(steps):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    totals: dict[str, float] = {}
    for (path, _line, func), (_cc, _nc, _tt, cumulative, _callers) in stats.items():
        for label, name, module in PROFILE_PARTS:
            if func == name and path.endswith(module):  # built-ins have the path "~"
                totals[label] = totals.get(label, 0.0) + cumulative
    whole = totals.get(PROFILE_PARTS[0][0], 0.0) or 1.0
    return {
        "env_steps": steps,
        "parts": [
            {"part": label, "s": totals.get(label, 0.0), "share": totals.get(label, 0.0) / whole}
            for label, _, _ in PROFILE_PARTS
        ],
    }


def peak_memory_mb() -> float:
    """Peak resident memory of this process so far (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_all(quick: bool = False, profile: bool = False) -> dict[str, Any]:
    session = 5.0 if quick else 60.0
    reps = 2 if quick else 7
    res: dict[str, Any] = {"quick": quick, "session_s": session, "repeats": reps}
    res.update(physics_and_environment(session, reps))
    res["peak_memory_one_env_mb"] = peak_memory_mb()
    res["vectorised"] = vectorised(50 if quick else 300, reps)
    res["batched"] = batched(1.0 if quick else 10.0, reps)
    res["reference_reacher_v5"] = reference_reacher(500 if quick else 5000, reps)
    res["characterisation"] = characterisation(reps)
    res["emg_filter"] = emg_filter(20_000 if quick else 200_000, reps)
    if profile:
        res["profile"] = environment_profile(session)
    return res
