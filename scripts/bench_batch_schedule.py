"""How the batched vector env spends a step on threads, and what its scheduling buys.

    .venv/bin/python scripts/bench_batch_schedule.py [--repeats 7]
    .venv/bin/python scripts/bench_batch_schedule.py --pool-only train --config C ...

Two measurements, on ``RehabCircle-v0`` sessions of 10 s under the fixed circle (the
same as ``rehab-gym bench``'s batched figures), printed, never asserted:

1. **The scheduling, A/B.** The batched env as it is (the calling thread runs every
   part that runs Python and the first share of the compiled calls, a worker each
   other share's) against an earlier scheduling (every interval, Python and compiled,
   handed to a pool of ``threads`` workers while the calling thread waits),
   interleaved with one environment in each repetition, at N = 2, 4 and 8. The earlier
   scheduling is rebuilt here, in a subclass; the package no longer has it.
2. **The parts of a step at N = 2**, medians over the steps of 3 sessions: when each
   part (planning the path, the interval before its compiled call, the call, the
   interval after it, scoring) starts and ends, and on which thread. Beside them the
   same parts of one environment alone.

With ``--pool-only`` it runs the ``rehab-gym`` command that follows (``train ...``) with
the earlier scheduling instead, for the training figure's comparison. Only in this
process: with ``--backend ray`` or ``--vec-env subproc`` it would not apply, so those
are refused.
"""

from __future__ import annotations

import argparse
import statistics
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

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
    """When each part of a step begins and ends, on which thread, relative to the step's
    start (medians over 3 sessions): one environment alone, and the batch of 2."""
    import threading

    from rehab_gym.compiled import session_loop
    from rehab_gym.envs.session_env import TherapySessionEnv

    clock = time.perf_counter
    events: list[tuple[str, bool, float, float]] = []  # part, on a worker, start, end
    here = threading.get_ident()
    hooked = {
        "interval, before the compiled call": (TherapySessionEnv, "_start_interval"),
        "interval, after it": (TherapySessionEnv, "_end_interval"),
        "planning the path": (TherapySessionEnv, "_begin_step"),
        "scoring": (TherapySessionEnv, "_finish_step"),
        "the compiled call": (session_loop, "run_interval"),
    }
    saved = {name: getattr(owner, attr) for name, (owner, attr) in hooked.items()}

    def timed(name: str, inner: Any) -> Any:
        def call(*args, **kwargs):  # type: ignore[no-untyped-def]
            t = clock()
            out = inner(*args, **kwargs)
            events.append((name, threading.get_ident() != here, t, clock()))
            return out

        return call

    def table(run_step: Any, reset: Any) -> dict[str, float]:
        rows: list[dict[str, float]] = []
        for _ in range(3):
            reset()
            for _ in range(STEPS - 1):
                events.clear()
                t0 = clock()
                run_step()
                row = {"step": clock() - t0}
                seen: dict[str, int] = {}
                for name, worker, t, end in events:
                    key = f"{'worker' if worker else 'calling thread'}: {name}"
                    seen[key] = seen.get(key, 0) + 1
                    row[f"{key} #{seen[key]}: start"] = t - t0
                    row[f"{key} #{seen[key]}: end"] = end - t0
                rows.append(row)
        keys = [k for k in rows[0] if all(k in r for r in rows)]
        return {k: statistics.median(r[k] for r in rows) for k in keys}

    for name, (owner, attr) in hooked.items():
        setattr(owner, attr, timed(name, saved[name]))
    try:
        env = RehabCircleEnv(**KW)
        alone = table(lambda: env.step(ACTION), lambda: env.reset(seed=0))
        venv = RehabCircleVectorEnv(2, env_class=RehabCircleEnv, threads=2, **KW)
        actions = np.repeat(ACTION[None], 2, axis=0)
        batch = table(lambda: venv.step(actions), lambda: venv.reset(seed=0))
        venv.close()
    finally:
        for name, (owner, attr) in hooked.items():
            setattr(owner, attr, saved[name])
    for title, medians in (("one environment alone", alone), ("N = 2 on 2 threads", batch)):
        print(f"{title}, median us from the step's start:")
        for k, v in sorted(medians.items(), key=lambda kv: kv[1]):
            print(f"  {k:62s} {v * 1e6:7.0f}")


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
