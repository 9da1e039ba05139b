"""Handing a batch's compiled calls to worker threads without waking them through the OS.

The batched vector env (:mod:`rehab_gym.envs.vector`) runs the environments' decision
intervals on threads. A worker blocked on a lock, or on Python's GIL, sleeps in the
kernel, and on this project's 2-core virtual machine waking it took 50 to 100 µs, about
a tenth of an interval. Here a worker waits for its share by spinning in compiled code
that holds no GIL (:func:`wait_change`, which yields the core at every turn), and the
thread that steps posts the share from inside its own first compiled call
(:func:`post_and_run`), once it has let go of the GIL, so that the worker finds the GIL
free when it takes it to start its calls.

The flags are ``int64`` arrays: one slot per worker, written by one thread and read by
another; each write is a single aligned 8-byte store.
"""

from __future__ import annotations

import sys
from pathlib import Path

from numba import njit, types

from rehab_gym.compiled.cache import announce_if_uncached, drop_stale_cache
from rehab_gym.compiled.session_loop import DEPENDENCIES as _LOOP_DEPENDENCIES
from rehab_gym.compiled.session_loop import run_interval

#: files (package-relative) whose code this module's cached machine code contains:
#: :func:`post_and_run` runs :func:`~rehab_gym.compiled.session_loop.run_interval`
DEPENDENCIES = ("compiled/session_loop.py", *_LOOP_DEPENDENCIES)
_PACKAGE = Path(__file__).resolve().parents[1]
drop_stale_cache(Path(__file__), tuple(_PACKAGE / f for f in DEPENDENCIES))
announce_if_uncached(Path(__file__))

# the C library's "give the core to another runnable thread" (an opaque call, so the flag
# is read from memory again at every turn of the loop)
_yield_core = types.ExternalFunction(
    "SwitchToThread" if sys.platform == "win32" else "sched_yield", types.intc()
)


@njit(cache=True, nogil=True)
def wait_change(flags, k, old, turns):  # type: ignore[no-untyped-def]
    """Spin, without the GIL, while ``flags[k] == old``, yielding the core at every turn:
    True once it changed, False after ``turns`` turns (the caller then sleeps instead)."""
    n = 0
    while flags[k] == old:
        _yield_core()
        n += 1
        if n >= turns:
            return False
    return True


@njit(cache=True, nogil=True)
def post_and_run(flags, value, plan, initial, ticks, finish):  # type: ignore[no-untyped-def]
    """Set every slot of ``flags`` to ``value`` (the workers' go), then
    :func:`~rehab_gym.compiled.session_loop.run_interval` with the rest of the
    arguments: the posting happens after this call has let go of the GIL."""
    flags[:] = value
    return run_interval(plan, initial, ticks, finish)
