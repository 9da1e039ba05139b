"""How the batched vector env spends a step on threads, and what its scheduling buys.

    .venv/bin/python scripts/bench_batch_schedule.py [--repeats 7]
    .venv/bin/python scripts/bench_batch_schedule.py --fixed-shares train --config C ...
    .venv/bin/python scripts/bench_batch_schedule.py --pooled-shares train --config C ...

Three measurements, on ``RehabCircle-v0`` sessions of 10 s under the fixed circle (the
same as ``rehab-gym bench``'s batched figures), printed, never asserted:

1. **The scheduling, A/B/C.** The batched env as it is (one queue of the step's
   environments, each thread taking the next and running its whole step, taking turns
   at Python: :mod:`rehab_gym.compiled.handover`) against two earlier schedulings, which
   both run every part that runs Python on the calling thread, every environment's
   path and draws first and every summary and score last, and the compiled calls in
   between in fixed contiguous shares, the first on the calling thread: the previous
   release's, which hands the other shares to workers that wait spinning on flags
   without the GIL ("fixed shares"), and the one of two releases back, which submits
   them to a ``ThreadPoolExecutor`` whose workers sleep on a lock between steps
   ("pooled shares"). They run interleaved with one environment in each repetition,
   their order rotating, at N = 2, 4 and 8. The earlier schedulings are rebuilt here,
   in subclasses; the package no longer has them.
2. **The parts of a step at N = 2**, medians over the steps of 3 sessions: when each
   part (planning the path, the interval before its compiled call, the call, the
   interval after it, scoring) starts and ends, and on which thread. Beside them the
   same parts of one environment alone.
3. **Where the threads' time goes at N = 2 and 8** (``--accounts``: this alone): per
   step, each thread's time in the environments' Python (planning the path, the
   interval's job and summary, scoring), in the compiled calls (with the wait for the
   turn at Python after each) and the rest (idle, the queue, the batch's own Python),
   against N times one environment's own, so that the per-environment cost is split
   into its causes: the compiled calls slower together than alone (the machine's cores
   shared, the waits for the turn), the Python slower, and the rest (the batch's own
   Python, which one thread runs while the others wait, and idle time).

With ``--fixed-shares`` (or ``--pooled-shares``) it runs the ``rehab-gym`` command that
follows (``train ...``) with that earlier scheduling instead, for the training figure's
comparison. Only in this process: with ``--backend ray`` or ``--vec-env subproc`` it
would not apply, so those are refused.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import threading
import time
import weakref
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor, wait
from typing import Any

import numpy as np
from numba import njit, types

from rehab_gym.compiled.session_loop import run_interval
from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv
from rehab_gym.envs.session_env import run_job
from rehab_gym.envs.vector import SPIN_TURNS, RehabCircleVectorEnv

ACTION = np.array([0.0, 0.0, 0.0, 1 / 3], np.float32)  # the prescription, at the origin
KW: dict[str, Any] = {"patients": "default", "session_s": 10.0}
STEPS = 100


_CLOSE_EXTRAS = RehabCircleVectorEnv.close_extras
_yield_core = types.ExternalFunction("sched_yield", types.intc())


@njit(cache=True, nogil=True)
def _wait_change(flags, k, old, turns):  # type: ignore[no-untyped-def]
    """The previous release's wait: spin while ``flags[k] == old`` (False after ``turns``)."""
    n = 0
    while flags[k] == old:
        _yield_core()
        n += 1
        if n >= turns:
            return False
    return True


@njit(cache=True, nogil=True)
def _post_and_run(flags, value, plan, initial, ticks, finish):  # type: ignore[no-untyped-def]
    """The previous release's post: the workers' go, then the calling thread's first call."""
    flags[:] = value
    return run_interval(plan, initial, ticks, finish)


def _run_all(jobs: list[Any]) -> list[Any]:
    return [run_job(job) for job in jobs]


class _PartsFirst(RehabCircleVectorEnv):
    """The earlier schedulings' step: every environment's path and interval start on the
    calling thread, the compiled calls in contiguous shares (:meth:`_run_jobs`), then
    every interval's end and score on the calling thread."""

    def step_each(self, actions: Any, which: list[int] | None = None) -> list[Any]:
        idx = list(range(self.num_envs)) if which is None else list(which)
        envs = [self.envs[i] for i in idx]
        for env, a in zip(envs, actions, strict=True):
            env._check_action(a)
        paths = [env._begin_step(a) for env, a in zip(envs, actions, strict=True)]
        started = [env._start_interval(path) for env, path in zip(envs, paths, strict=True)]
        have = [k for k, (job, _) in enumerate(started) if job is not None]
        jobs = [started[k][0] for k in have]
        ran = self._run_jobs(jobs)
        ends = [result for _, result in started]
        for k, job, result in zip(have, jobs, ran, strict=True):
            ends[k] = envs[k]._end_interval(job, result)
        out = []
        for i, env, (summary, reason) in zip(idx, envs, ends, strict=True):
            obs, reward, terminated, truncated, info = env._finish_step(summary, reason)
            self._elapsed[i] += 1
            if self.max_episode_steps is not None and self._elapsed[i] >= self.max_episode_steps:
                truncated = True
            out.append((obs, reward, terminated, truncated, info))
        return out

    def _shares(self, jobs: list[Any]) -> list[list[Any]]:
        shares = min(self.threads, len(jobs))
        ends = [len(jobs) * (k + 1) // shares for k in range(shares)]
        starts = [0, *ends[:-1]]
        return [jobs[a:b] for a, b in zip(starts, ends, strict=True)]

    def _run_jobs(self, jobs: list[Any]) -> list[Any]:
        raise NotImplementedError

    def close_extras(self, **kwargs: Any) -> None:
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown()
            self._pool = None
        _CLOSE_EXTRAS(self, **kwargs)  # the batch's own (it may be patched: main())


class FixedShares(_PartsFirst):
    """The previous release's: the other shares to workers that wait for them spinning on
    flags without the GIL, posted from inside the calling thread's first compiled call."""

    def _run_jobs(self, jobs: list[Any]) -> list[Any]:
        if min(self.threads, len(jobs)) <= 1:
            return _run_all(jobs)
        own, *others = self._shares(jobs)
        if self._workers is None:
            self._workers = _FixedWorkers(self.threads - 1)  # type: ignore[assignment]
            weakref.finalize(self, self._workers.stop)
        return self._workers.run(own, others)  # type: ignore[no-any-return,call-arg,arg-type]


class PooledShares(_PartsFirst):
    """Two releases back: the other shares submitted to a ``ThreadPoolExecutor`` of
    ``threads - 1`` workers, which sleep on a lock until a share comes."""

    def _run_jobs(self, jobs: list[Any]) -> list[Any]:
        if min(self.threads, len(jobs)) <= 1:
            return _run_all(jobs)
        if getattr(self, "_pool", None) is None:
            self._pool = ThreadPoolExecutor(self.threads - 1, thread_name_prefix="rehab_gym")
        own, *shares = self._shares(jobs)
        others = []
        try:
            for share in shares:
                others.append(self._pool.submit(_run_all, share))
            ran = _run_all(own)
        finally:
            wait(others)
        for share in others:
            ran.extend(share.result())
        return ran


#: the previous release's workers (``rehab_gym.envs.vector`` of that release)
class _FixedWorkers:
    """``n`` worker threads, each running its share of a step's compiled calls.

    A worker waits for its share spinning without the GIL (:func:`_wait_change`,
    yielding the core at every turn)
    and sleeps on a condition once it has spun :data:`SPIN_TURNS` turns in vain; the
    thread that steps waits for the workers' results the same way. ``go[k]`` and
    ``done[k]`` hold the number of the step worker ``k`` was last given and last
    finished (``-1`` in ``go``: stop). The threads hold no reference to the batch:
    its ``close`` stops them, and so does its collection when nobody closed it."""

    def __init__(self, n: int) -> None:
        self.go = np.zeros(n, np.int64)
        self.done = np.zeros(n, np.int64)
        self.step = 0
        self.shares: list[list[Any]] = [[] for _ in range(n)]
        self.results: list[list[Any] | BaseException] = [[] for _ in range(n)]
        self.cond = threading.Condition()
        self.asleep = [False] * n
        self.caller_asleep = False
        self.threads = [
            threading.Thread(target=_serve, args=(self, k), name=f"rehab_gym_{k + 1}", daemon=True)
            for k in range(n)
        ]
        for thread in self.threads:
            thread.start()

    def run(self, own: list[Any], shares: list[list[Any]]) -> list[Any]:
        """``run_job`` of each of ``own`` on the calling thread and of each of
        ``shares[k]`` on worker ``k``: every result, in order. No share is left
        running when this returns or raises; a worker's ``BaseException`` is raised
        here once every share is done."""
        self.step += 1
        step = self.step
        for k in range(len(self.threads)):
            self.shares[k] = shares[k] if k < len(shares) else []
        posted = False
        if any(self.asleep):  # wake the sleepers now: they need the GIL, then the core
            self._post(step)
            posted = True
        ran: list[Any] = []
        try:
            for job in own:
                if posted:
                    ran.append(run_job(job))
                    continue
                # the first call posts the shares once it has let go of the GIL, so
                # the workers find it free
                try:
                    ran.append(_post_and_run(self.go, step, *job.args))
                except Exception as exc:  # as run_job returns it
                    ran.append(exc)
                finally:
                    posted = True
                    if self.go[0] != step:  # the call failed before it posted
                        self._post(step)
                    else:
                        self._wake_sleepers()  # one may have fallen asleep just before
        finally:
            if not posted:
                self._post(step)
            self._wait(step)
        for k in range(len(shares)):
            result, self.results[k] = self.results[k], []
            if isinstance(result, BaseException):
                raise result
            ran.extend(result)
        return ran

    def _post(self, step: int) -> None:
        self.go[:] = step
        self._wake_sleepers()

    def _wake_sleepers(self) -> None:
        if any(self.asleep):
            with self.cond:
                self.cond.notify_all()

    def _wait(self, step: int) -> None:
        """Until every worker has finished ``step``."""
        for k, thread in enumerate(self.threads):
            if _wait_change(self.done, k, step - 1, SPIN_TURNS):
                continue
            with self.cond:
                self.caller_asleep = True
                try:
                    while self.done[k] != step:
                        if not thread.is_alive():  # it cannot be: _serve catches all
                            raise RuntimeError(f"the batch's worker {thread.name} stopped")
                        self.cond.wait(0.1)
                finally:
                    self.caller_asleep = False

    def stop(self) -> None:
        """Stop the threads (after their current share). At the interpreter's exit it
        does not wait for them: daemon threads may then never end."""
        with self.cond:
            self.go[:] = -1
            self.cond.notify_all()
        if sys.is_finalizing():
            return
        for thread in self.threads:
            if thread is not threading.current_thread():
                thread.join()


def _serve(workers: _FixedWorkers, k: int) -> None:
    """Worker ``k``'s loop: wait for a step, run its share, note it done."""
    seen = 0
    while True:
        if not _wait_change(workers.go, k, seen, SPIN_TURNS):
            with workers.cond:
                workers.asleep[k] = True
                while workers.go[k] == seen:
                    workers.cond.wait()
                workers.asleep[k] = False
        step = int(workers.go[k])
        if step < 0:
            return
        seen = step
        try:
            workers.results[k] = _run_all(workers.shares[k])
        except BaseException as exc:  # raised on the calling thread, after every share
            workers.results[k] = exc
        workers.shares[k] = []
        workers.done[k] = step
        if workers.caller_asleep:
            with workers.cond:
                workers.cond.notify_all()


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
    kinds = {
        "now": RehabCircleVectorEnv,
        "fixed shares": FixedShares,
        "pooled shares": PooledShares,
    }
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


@contextlib.contextmanager
def _wrapped(targets: list[tuple[Any, str, str]], wrap: Any) -> Iterator[None]:
    """Inside the block each ``(owner, attribute, label)`` of ``targets`` is
    ``wrap(label, original)``; after it, however it ends, the original again."""
    saved = [getattr(owner, attr) for owner, attr, _ in targets]
    for (owner, attr, label), inner in zip(targets, saved, strict=True):
        setattr(owner, attr, wrap(label, inner))
    try:
        yield
    finally:
        for (owner, attr, _), inner in zip(targets, saved, strict=True):
            setattr(owner, attr, inner)


def parts() -> None:
    """When each part of a step begins and ends, on which thread, relative to the step's
    start (medians over 3 sessions): one environment alone, and the batch of 2."""
    import threading

    from rehab_gym.compiled import handover, session_loop
    from rehab_gym.envs.session_env import TherapySessionEnv

    clock = time.perf_counter
    events: list[tuple[str, bool, float, float]] = []  # part, on a worker, start, end
    here = threading.get_ident()
    hooked = [
        (TherapySessionEnv, "_start_interval", "interval, before the compiled call"),
        (TherapySessionEnv, "_end_interval", "interval, after it"),
        (TherapySessionEnv, "_begin_step", "planning the path"),
        (TherapySessionEnv, "_finish_step", "scoring"),
        (session_loop, "run_interval", "the compiled call"),
        (handover, "run_in_turn", "the compiled call, in its turn"),
    ]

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

    with _wrapped(hooked, timed):
        env = RehabCircleEnv(**KW)
        alone = table(lambda: env.step(ACTION), lambda: env.reset(seed=0))
        venv = RehabCircleVectorEnv(2, env_class=RehabCircleEnv, threads=2, **KW)
        actions = np.repeat(ACTION[None], 2, axis=0)
        batch = table(lambda: venv.step(actions), lambda: venv.reset(seed=0))
        venv.close()
    for title, medians in (("one environment alone", alone), ("N = 2 on 2 threads", batch)):
        print(f"{title}, median us from the step's start:")
        for k, v in sorted(medians.items(), key=lambda kv: kv[1]):
            print(f"  {k:62s} {v * 1e6:7.0f}")


#: the parts of an environment's step that run Python around its compiled call, in a
#: batch and alone alike: planning the path, the interval's job (the path's preparation
#: and the draws), its summary, and scoring
_PYTHON_PARTS = (
    ("TherapySessionEnv", "_begin_step"), ("CoupledSession", "interval_job"),
    ("CoupledSession", "interval_summary"), ("TherapySessionEnv", "_finish_step"),
)  # fmt: skip


def account_targets() -> list[tuple[Any, str, str]]:
    """What :func:`accounts` times, as ``(owner, attribute, kind)``: the
    :data:`_PYTHON_PARTS` (kind ``python``), and the compiled call alone and in its turn
    (kind ``compiled``)."""
    from rehab_gym.compiled import handover, session_loop
    from rehab_gym.envs.session_env import TherapySessionEnv
    from rehab_gym.session import CoupledSession

    owners = {"TherapySessionEnv": TherapySessionEnv, "CoupledSession": CoupledSession}
    return [(owners[owner], name, "python") for owner, name in _PYTHON_PARTS] + [
        (session_loop, "run_interval", "compiled"),
        (handover, "run_in_turn", "compiled"),
    ]


def accounts(n: int = 8, threads: int = 2, sessions: int = 3) -> None:
    """Medians over the steps of ``sessions`` sessions of one environment alone and of a
    batch of ``n`` on ``threads`` threads: each thread's time per step in Python, in the
    compiled calls and the rest, and the batch's excess over ``n`` environments' own
    time split into those (section 3 of the module's docstring). The medians of the
    parts need not add up to the median step."""
    clock = time.perf_counter
    spent: dict[tuple[int, str], float] = {}  # (thread, kind): seconds in this step

    def timed(kind: str, inner: Any) -> Any:
        def call(*args, **kwargs):  # type: ignore[no-untyped-def]
            t = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                key = (threading.get_ident(), kind)
                spent[key] = spent.get(key, 0.0) + clock() - t

        return call

    def steps(run_step: Any, reset: Any) -> list[dict[str, Any]]:
        rows = []
        for _ in range(sessions):
            reset()
            for _ in range(STEPS - 1):
                spent.clear()
                t0 = clock()
                run_step()
                rows.append({"wall": clock() - t0, "spent": dict(spent)})
        return rows

    with _wrapped(account_targets(), timed):
        env = RehabCircleEnv(**KW)
        alone = steps(lambda: env.step(ACTION), lambda: env.reset(seed=0))
        venv = RehabCircleVectorEnv(n, env_class=RehabCircleEnv, threads=threads, **KW)
        actions = np.repeat(ACTION[None], n, axis=0)
        batch = steps(lambda: venv.step(actions), lambda: venv.reset(seed=0))
        venv.close()

    def med(values: Any) -> float:
        return statistics.median(values) * 1e6

    one = {k: med(sum(v for (_, kk), v in r["spent"].items() if kk == k) for r in alone)
           for k in ("python", "compiled")}  # fmt: skip
    one["wall"] = med(r["wall"] for r in alone)
    one["rest"] = one["wall"] - one["python"] - one["compiled"]
    print(f"one environment alone, median us per step: step {one['wall']:.0f}, "
          f"Python {one['python']:.0f}, compiled {one['compiled']:.0f}, "
          f"rest {one['rest']:.0f}")  # fmt: skip
    wall = med(r["wall"] for r in batch)
    print(f"N = {n} on {threads} threads, median us per step: step {wall:.0f}; per-env cost "
          f"{wall / (n * one['wall'] / threads):.3f} x one env's / {threads} threads")  # fmt: skip
    idents = sorted(
        {t for r in batch for (t, _) in r["spent"]}, key=lambda t: t != threading.get_ident()
    )
    totals = {"python": 0.0, "compiled": 0.0, "rest": 0.0}
    for k, ident in enumerate(idents):
        name = "calling thread" if k == 0 else f"worker {k}"
        got = {kind: med(r["spent"].get((ident, kind), 0.0) for r in batch)
               for kind in ("python", "compiled")}  # fmt: skip
        rest = med(r["wall"] - r["spent"].get((ident, "python"), 0.0)
                   - r["spent"].get((ident, "compiled"), 0.0) for r in batch)  # fmt: skip
        for kind, v in (*got.items(), ("rest", rest)):
            totals[kind] += v
        print(f"  {name:15s} Python {got['python']:6.0f}  compiled {got['compiled']:6.0f}  "
              f"rest {rest:6.0f}")  # fmt: skip
    excess = threads * wall - n * one["wall"]
    print(f"  the threads' time, {threads} x step = {threads * wall:.0f}, less {n} x one "
          f"environment's step = {excess:+.0f} us:")  # fmt: skip
    for kind in ("compiled", "python", "rest"):
        print(f"    {kind:9s} {totals[kind]:7.0f} against {n} x {one[kind]:.0f} = "
              f"{n * one[kind]:.0f}: {totals[kind] - n * one[kind]:+.0f}")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--accounts", action="store_true",
        help="only section 3: where the threads' time goes at N = 2 and 8",
    )  # fmt: skip
    earlier = parser.add_mutually_exclusive_group()
    earlier.add_argument(
        "--fixed-shares", nargs=argparse.REMAINDER, metavar="COMMAND",
        help="run `rehab-gym COMMAND` with the previous release's scheduling",
    )  # fmt: skip
    earlier.add_argument(
        "--pooled-shares", nargs=argparse.REMAINDER, metavar="COMMAND",
        help="run `rehab-gym COMMAND` with the scheduling of two releases back",
    )  # fmt: skip
    args = parser.parse_args()
    for command, cls in ((args.fixed_shares, FixedShares), (args.pooled_shares, PooledShares)):
        if command is None:
            continue
        from rehab_gym.cli import main as cli

        if {"--backend", "--vec-env"} & {a.split("=")[0] for a in command}:
            parser.error("the earlier schedulings run here, with the batched env: "
                         "no --backend, --vec-env")  # fmt: skip
        for name in ("step_each", "_shares", "_run_jobs", "close_extras"):
            setattr(RehabCircleVectorEnv, name, getattr(cls, name))
        return cli(command)
    if not args.accounts:
        scheduling(args.repeats)
        parts()
    for n in (2, 8):
        accounts(n)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
