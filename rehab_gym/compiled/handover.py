"""Taking turns at Python between a batch's threads without waking them through the OS.

The batched vector env (:mod:`rehab_gym.envs.vector`) runs whole environment steps on
several threads: each thread takes the next environment of the step, runs its Python
(the path, the draws, the summary, the score) and its compiled decision interval, and
takes the next. Python's GIL lets one thread run Python at a time, and a thread blocked
on it sleeps in the kernel: on this project's 2-core virtual machine waking it took 50 to
100 µs, about a tenth of an interval. So a thread waits for its turn at Python spinning
here, in compiled code that holds no GIL and yields the core at every turn, until no
other thread is in Python, and takes the GIL only then, when it is free. While one thread
runs its Python, the others run their compiled intervals.

``turn`` is an ``int64`` array with one slot per thread (slot 0: the thread that steps),
1 while that thread is in Python (or on its way there) and 0 while it is in compiled code
or idle. Each slot is written by its own thread alone, each write a single aligned 8-byte
store. The slots are a hint, not a lock: Python's GIL alone keeps the threads' Python
apart, and two threads that take their turn at the same instant (or one that has waited
``turns`` turns in vain) only meet at the GIL, where one of them sleeps.
"""

from __future__ import annotations

import sys
from pathlib import Path

from numba import njit, types

from rehab_gym.compiled.cache import announce_if_uncached, drop_stale_cache
from rehab_gym.compiled.session_loop import DEPENDENCIES as _LOOP_DEPENDENCIES
from rehab_gym.compiled.session_loop import run_interval

#: files (package-relative) whose code this module's cached machine code contains:
#: :func:`run_in_turn` runs :func:`~rehab_gym.compiled.session_loop.run_interval`
DEPENDENCIES = ("compiled/session_loop.py", *_LOOP_DEPENDENCIES)
_PACKAGE = Path(__file__).resolve().parents[1]
drop_stale_cache(Path(__file__), tuple(_PACKAGE / f for f in DEPENDENCIES))
announce_if_uncached(Path(__file__))

# the C library's "give the core to another runnable thread" (an opaque call, so the
# flags are read from memory again at every turn of the loops)
_yield_core = types.ExternalFunction(
    "SwitchToThread" if sys.platform == "win32" else "sched_yield", types.intc()
)


@njit(cache=True, nogil=True)
def take_turn(turn, k, turns):  # type: ignore[no-untyped-def]
    """Thread ``k``'s turn at Python: spin, without the GIL, until no other slot of
    ``turn`` is set, then set slot ``k`` (of two that set theirs at once, the lower slot
    keeps its turn). True once taken; after ``turns`` turns in vain, slot ``k`` is set
    anyway and False returned (the thread then waits at the GIL)."""
    n = 0
    while True:
        free = True
        for j in range(turn.shape[0]):
            if j != k and turn[j] != 0:
                free = False
                break
        if free:
            turn[k] = 1
            first = True
            for j in range(k):
                if turn[j] != 0:
                    first = False
                    break
            if first:
                return True
            turn[k] = 0
        _yield_core()
        n += 1
        if n >= turns:
            turn[k] = 1
            return False


@njit(cache=True, nogil=True)
def run_in_turn(turn, k, turns, plan, initial, ticks, finish):  # type: ignore[no-untyped-def]
    """:func:`~rehab_gym.compiled.session_loop.run_interval` with the rest of the
    arguments, by thread ``k``: its slot of ``turn`` cleared for the call (the GIL is
    let go by then), and its turn at Python taken again (:func:`take_turn`) before it
    returns to it."""
    turn[k] = 0
    out = run_interval(plan, initial, ticks, finish)
    take_turn(turn, k, turns)
    return out


@njit(cache=True, nogil=True)
def serve(turn, go, done, k, finished, seen, turns):  # type: ignore[no-untyped-def]
    """Worker ``k`` (slot ``k + 1`` of ``turn``) between two steps: its slot cleared,
    ``done[k] = finished`` (the GIL is let go by then, so the thread that waits for it
    finds it free), then spin while ``go[k] == seen`` and take the turn at Python
    (:func:`take_turn`). False if ``go`` did not change within ``turns`` turns (the
    worker then sleeps instead)."""
    turn[k + 1] = 0
    done[k] = finished
    n = 0
    while go[k] == seen:
        _yield_core()
        n += 1
        if n >= turns:
            return False
    take_turn(turn, k + 1, turns)
    return True


@njit(cache=True, nogil=True)
def await_workers(turn, done, step, turns):  # type: ignore[no-untyped-def]
    """The stepping thread (slot 0 of ``turn``), out of Python, until every ``done`` is
    ``step``, then its turn at Python (:func:`take_turn`). False, with slot 0 set, if
    they were not all done within ``turns`` turns (the thread then sleeps instead)."""
    turn[0] = 0
    n = 0
    for j in range(done.shape[0]):
        while done[j] != step:
            _yield_core()
            n += 1
            if n >= turns:
                turn[0] = 1
                return False
    take_turn(turn, 0, turns)
    return True
