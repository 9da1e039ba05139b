"""How the batched vector env spends a step on threads, and what its scheduling buys.

    .venv/bin/python scripts/bench_batch_schedule.py [--repeats 7]
    .venv/bin/python scripts/bench_batch_schedule.py --pool-only train --config C ...

Two measurements, on ``RehabCircle-v0`` sessions of 10 s under the fixed circle (the
same as ``rehab-gym bench``'s batched figures), printed, never asserted:

1. **The scheduling, A/B.** The batched env as it is (the calling thread runs the first
   share of the sessions, a worker each other share) against the scheduling of the
   release before (every interval handed to a pool of ``threads`` workers while the
   calling thread waits), interleaved with one environment in each repetition, at
   N = 2, 4 and 8. The earlier scheduling is rebuilt here, in a subclass; the package
   no longer has it.
2. **The parts of a step at N = 2**, medians over the steps of 3 sessions: planning,
   each thread's interval (the compiled loop, and the Python and compiled calls before
   and after it), the worker's start after the plan, the calling thread's wait for it,
   and scoring. Beside them the same parts of one environment alone.

With ``--pool-only`` it runs the ``rehab-gym`` command that follows (``train ...``) with
the earlier scheduling instead, for the training figure's comparison. Only in this
process: with ``--backend ray`` or ``--vec-env subproc`` it would not apply, so those
are refused.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Any

import numpy as np

import rehab_gym.session as session_module
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.vector import RehabCircleVectorEnv

ACTION = np.array([0.0, 0.0, 0.0, 1 / 3], np.float32)  # the prescription, at the origin
KW: dict[str, Any] = {"patients": "default", "session_s": 10.0}
STEPS = 100


class PoolOnly(RehabCircleVectorEnv):
    """The earlier scheduling: every interval to a pool of ``threads`` workers (the
    batch's own pool, so that ``close`` and copies treat it as theirs)."""

    def _executor(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="rehab_gym")
        return self._pool

    def _run_intervals(self, envs: list, paths: list) -> list:  # type: ignore[type-arg]
        if self.threads == 1 or len(envs) < 2:
            return [e._simulate(p) for e, p in zip(envs, paths, strict=True)]
        return list(self._executor().map(lambda e, p: e._simulate(p), envs, paths))


def _rate_batch(venv: RehabCircleVectorEnv) -> float:
    venv.reset(seed=0)
    actions = np.repeat(ACTION[None], venv.num_envs, axis=0)
    start = time.perf_counter()
    for _ in range(STEPS):
        venv.step(actions)
    return venv.num_envs * STEPS / (time.perf_counter() - start)


def _rate_one(env: RehabCircleEnv) -> float:
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(STEPS):
        env.step(ACTION)
    return STEPS / (time.perf_counter() - start)


def scheduling(repeats: int) -> None:
    one = RehabCircleEnv(**KW)
    for n in (2, 4, 8):
        before = PoolOnly(n, env_class=RehabCircleEnv, autoreset_mode="SameStep", **KW)
        now = RehabCircleVectorEnv(n, env_class=RehabCircleEnv, autoreset_mode="SameStep", **KW)
        _rate_one(one), _rate_batch(before), _rate_batch(now)  # warm
        runs = []
        for k in range(repeats):  # the two schedulings' order alternates against drift
            alone = _rate_one(one)
            if k % 2:
                shares = _rate_batch(now)
                pool_only = _rate_batch(before)
            else:
                pool_only = _rate_batch(before)
                shares = _rate_batch(now)
            runs.append((alone, pool_only, shares))
        gain = [c / b for _, b, c in runs]
        print(
            f"N = {n}: one env {statistics.median(r[0] for r in runs):.0f}/s; "
            f"pool only {statistics.median(b / a for a, b, _ in runs):.2f}x one env; "
            f"shares {statistics.median(c / a for a, _, c in runs):.2f}x one env; "
            f"shares / pool only {statistics.median(gain):.3f} [{min(gain):.3f} .. {max(gain):.3f}]"
        )
        before.close()
        now.close()


def parts() -> None:
    clock = time.perf_counter
    loops: dict[int, tuple[float, float]] = {}
    inner = session_module.CoupledSession._run_compiled

    def timed_loop(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        t = clock()
        out = inner(self, *args, **kwargs)
        loops[id(self)] = (t, clock())
        return out

    def interval(env: RehabCircleEnv, path: Any) -> tuple[Any, tuple[float, float]]:
        t = clock()
        out = env._simulate(path)
        return out, (t, clock())

    session_module.CoupledSession._run_compiled = timed_loop  # type: ignore[method-assign]
    try:
        alone: list[dict[str, float]] = []
        env = RehabCircleEnv(**KW)
        for _ in range(3):
            env.reset(seed=0)
            for _ in range(STEPS - 1):
                loops.clear()
                t0 = clock()
                path = env._begin_step(ACTION)
                t1 = clock()
                ran, (s0, s1) = interval(env, path)
                t2 = clock()
                env._finish_step(*ran)
                t3 = clock()
                a, b = loops[id(env.session)]
                alone.append({"plan": t1 - t0, "before": a - s0, "loop": b - a,
                              "after": s1 - b, "score": t3 - t2, "step": t3 - t0})  # fmt: skip
        venv = RehabCircleVectorEnv(2, env_class=RehabCircleEnv, threads=2, **KW)
        envs, pool = venv.envs, venv._executor()
        actions = np.repeat(ACTION[None], 2, axis=0)
        rows: list[dict[str, float]] = []
        for _ in range(3):
            venv.reset(seed=0)
            for _ in range(STEPS - 1):
                loops.clear()
                t0 = clock()
                for e, a in zip(envs, actions, strict=True):
                    e._check_action(a)
                paths = [e._begin_step(a) for e, a in zip(envs, actions, strict=True)]
                t1 = clock()
                worker = pool.submit(interval, envs[1], paths[1])
                ran0, (m0, m1) = interval(envs[0], paths[0])
                t2 = clock()
                wait([worker])
                t3 = clock()
                ran1, (w0, w1) = worker.result()
                for e, ran in zip(envs, (ran0, ran1), strict=True):
                    e._finish_step(*ran)
                t4 = clock()
                (a0, b0), (a1, b1) = loops[id(envs[0].session)], loops[id(envs[1].session)]
                rows.append({
                    "plan (both)": t1 - t0, "worker's start after the plan": w0 - t1,
                    "calling thread: before the loop": a0 - m0, "calling thread: loop": b0 - a0,
                    "calling thread: after the loop": m1 - b0, "worker: before the loop": a1 - w0,
                    "worker: loop": b1 - a1, "worker: after the loop": w1 - b1,
                    "wait for the worker": t3 - t2, "score (both)": t4 - t3, "step": t4 - t0,
                })  # fmt: skip
        venv.close()
    finally:
        session_module.CoupledSession._run_compiled = inner  # type: ignore[method-assign]
    print("one environment alone, median us:")
    for k in alone[0]:
        print(f"  {k:34s} {statistics.median(r[k] for r in alone) * 1e6:7.0f}")
    print("N = 2 on 2 threads, median us:")
    for k in rows[0]:
        print(f"  {k:34s} {statistics.median(r[k] for r in rows) * 1e6:7.0f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--pool-only", nargs=argparse.REMAINDER, metavar="COMMAND",
        help="run `rehab-gym COMMAND` with the earlier scheduling",
    )  # fmt: skip
    args = parser.parse_args()
    if args.pool_only is not None:
        from rehab_gym.cli import main as cli

        if {"--backend", "--vec-env"} & {a.split("=")[0] for a in args.pool_only}:
            parser.error("--pool-only runs here, with the batched env: no --backend, --vec-env")
        RehabCircleVectorEnv._executor = PoolOnly._executor  # type: ignore[method-assign]
        RehabCircleVectorEnv._run_intervals = PoolOnly._run_intervals  # type: ignore[method-assign]
        return cli(args.pool_only)
    scheduling(args.repeats)
    parts()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
