"""How the batched vector env spends a step on threads, and what its scheduling buys.

    .venv/bin/python scripts/bench_batch_schedule.py [--repeats 7]
    .venv/bin/python scripts/bench_batch_schedule.py --pool-only train --config C ...
    .venv/bin/python scripts/bench_batch_schedule.py --pooled-shares train --config C ...

Two measurements, on ``RehabCircle-v0`` sessions of 10 s under the fixed circle (the
same as ``rehab-gym bench``'s batched figures), printed, never asserted:

1. **The scheduling, A/B/C.** The batched env as it is (the calling thread runs every
   part that runs Python and the first share of the compiled calls, a worker each
   other share's, handed over by spinning flags: :mod:`rehab_gym.compiled.handover`)
   against two earlier schedulings: the same shares handed to a
   ``ThreadPoolExecutor`` whose workers sleep on a lock between steps (the previous
   release's), and every interval, Python and compiled, handed to a pool of
   ``threads`` workers while the calling thread waits (three releases back). They run
   interleaved with one environment in each repetition, their order rotating, at
   N = 2, 4 and 8. The earlier schedulings are rebuilt here, in subclasses; the
   package no longer has them.
2. **The parts of a step at N = 2**, medians over the steps of 3 sessions: when each
   part (planning the path, the interval before its compiled call, the call, the
   interval after it, scoring) starts and ends, and on which thread. Beside them the
   same parts of one environment alone.

With ``--pool-only`` (or ``--pooled-shares``) it runs the ``rehab-gym`` command that
follows (``train ...``) with that earlier scheduling instead, for the training figure's
comparison. Only in this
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

from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.vector import RehabCircleVectorEnv, _run_all

ACTION = np.array([0.0, 0.0, 0.0, 1 / 3], np.float32)  # the prescription, at the origin
KW: dict[str, Any] = {"patients": "default", "session_s": 10.0}
STEPS = 100


_CLOSE_EXTRAS = RehabCircleVectorEnv.close_extras


class PoolOnly(RehabCircleVectorEnv):
    """The scheduling of three releases back: every interval to a pool of ``threads``
    workers."""

    def _executor(self) -> ThreadPoolExecutor:
        if getattr(self, "_pool", None) is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="rehab_gym")
        return self._pool

    def _run_intervals(self, envs: list, paths: list) -> list:  # type: ignore[type-arg]
        if self.threads == 1 or len(envs) < 2:
            return [e._simulate(p) for e, p in zip(envs, paths, strict=True)]
        return list(self._executor().map(lambda e, p: e._simulate(p), envs, paths))

    def close_extras(self, **kwargs: Any) -> None:
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown()
            self._pool = None
        _CLOSE_EXTRAS(self, **kwargs)  # the batch's own (it may be patched: main())


class PooledShares(PoolOnly):
    """The previous release's: the same shares as now, the calling thread's first, each
    other share submitted to a ``ThreadPoolExecutor`` of ``threads - 1`` workers, which
    sleep on a lock until a share comes."""

    def _executor(self) -> ThreadPoolExecutor:
        if getattr(self, "_pool", None) is None:
            self._pool = ThreadPoolExecutor(self.threads - 1, thread_name_prefix="rehab_gym")
        return self._pool

    _run_intervals = RehabCircleVectorEnv._run_intervals

    def _run_jobs(self, jobs: list) -> list:  # type: ignore[type-arg]
        shares = min(self.threads, len(jobs))
        if shares <= 1:
            return _run_all(jobs)
        ends = [len(jobs) * (k + 1) // shares for k in range(shares)]
        starts = [0, *ends[:-1]]
        others = []
        try:
            for a, b in zip(starts[1:], ends[1:], strict=True):
                others.append(self._executor().submit(_run_all, jobs[a:b]))
            ran = _run_all(jobs[: ends[0]])
        finally:
            wait(others)
        for share in others:
            ran.extend(share.result())
        return ran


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
    kinds = {"now": RehabCircleVectorEnv, "pooled shares": PooledShares, "pool only": PoolOnly}
    for n in (2, 4, 8):
        venvs = {
            name: cls(n, env_class=RehabCircleEnv, autoreset_mode="SameStep", **KW)
            for name, cls in kinds.items()
        }
        _rate_one(one)
        for venv in venvs.values():
            _rate_batch(venv)  # warm
        names = list(venvs)
        alone: list[float] = []
        rates: dict[str, list[float]] = {name: [] for name in names}
        for k in range(repeats):  # the schedulings' order rotates against drift
            alone.append(_rate_one(one))
            for name in names[k % 3 :] + names[: k % 3]:
                rates[name].append(_rate_batch(venvs[name]))
        parts = [f"N = {n}: one env {statistics.median(alone):.0f}/s"]
        for name in names:
            x_one = statistics.median(r / a for r, a in zip(rates[name], alone, strict=True))
            parts.append(f"{name} {x_one:.2f}x one env")
        for name in names[1:]:
            gain = [a / b for a, b in zip(rates["now"], rates[name], strict=True)]
            parts.append(
                f"now / {name} {statistics.median(gain):.3f} [{min(gain):.3f} .. {max(gain):.3f}]"
            )
        print("; ".join(parts), flush=True)
        for venv in venvs.values():
            venv.close()


def parts() -> None:
    """When each part of a step begins and ends, on which thread, relative to the step's
    start (medians over 3 sessions): one environment alone, and the batch of 2."""
    import threading

    from rehab_gym.compiled import handover, session_loop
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
        "the compiled call that posts the shares": (handover, "post_and_run"),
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
    earlier = parser.add_mutually_exclusive_group()
    earlier.add_argument(
        "--pool-only", nargs=argparse.REMAINDER, metavar="COMMAND",
        help="run `rehab-gym COMMAND` with the scheduling of three releases back",
    )  # fmt: skip
    earlier.add_argument(
        "--pooled-shares", nargs=argparse.REMAINDER, metavar="COMMAND",
        help="run `rehab-gym COMMAND` with the previous release's scheduling",
    )  # fmt: skip
    args = parser.parse_args()
    for command, cls in ((args.pool_only, PoolOnly), (args.pooled_shares, PooledShares)):
        if command is None:
            continue
        from rehab_gym.cli import main as cli

        if {"--backend", "--vec-env"} & {a.split("=")[0] for a in command}:
            parser.error("the earlier schedulings run here, with the batched env: "
                         "no --backend, --vec-env")  # fmt: skip
        for name in ("_executor", "_run_intervals", "_run_jobs", "close_extras"):
            setattr(RehabCircleVectorEnv, name, getattr(cls, name))
        return cli(command)
    scheduling(args.repeats)
    parts()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
