"""``scripts/bench_batch_schedule.py``'s accounts of the threads' time: they count each
environment's parts once, on the thread that ran them, and leave the package as it was;
their timings are never asserted."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_batch_schedule.py"
_spec = importlib.util.spec_from_file_location("bench_batch_schedule_script", SCRIPT)
assert _spec is not None and _spec.loader is not None
schedule = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = schedule
_spec.loader.exec_module(schedule)

pytestmark = pytest.mark.wall_limit(300)  # the batch's threads, as tests/test_vector_env.py's


def _hooked():  # type: ignore[no-untyped-def]
    return [getattr(owner, attr) for owner, attr, _ in schedule.account_targets()]


def test_the_accounts_name_every_thread_and_leave_the_package_unpatched(monkeypatch, capsys):
    monkeypatch.setattr(schedule, "STEPS", 4)
    before = _hooked()
    schedule.accounts(n=3, threads=2, sessions=1)
    assert _hooked() == before
    out = capsys.readouterr().out
    assert "one environment alone" in out and "N = 3 on 2 threads" in out
    assert re.search(r"calling thread +Python +\d+ +compiled +\d+ +rest +-?\d+", out)
    assert re.search(r"worker 1 +Python +\d+ +compiled +\d+ +rest +-?\d+", out)
    for kind in ("compiled", "python", "rest"):
        assert re.search(rf"{kind} +\d+ against 3 x \d+ = \d+: [+-]\d+", out)


def test_each_environments_parts_are_counted_once_on_the_thread_that_ran_them(monkeypatch):
    """One environment alone: its four Python parts and its compiled call each run once a
    step, so the counts of the hooks are the steps'."""
    import threading

    from rehab_gym.envs.session_env import TherapySessionEnv
    from rehab_gym.session import CoupledSession

    calls: list[tuple[str, int]] = []
    owners = {"TherapySessionEnv": TherapySessionEnv, "CoupledSession": CoupledSession}
    for owner, name in schedule._PYTHON_PARTS:
        inner = getattr(owners[owner], name)

        def counted(*args, _inner=inner, _name=name, **kwargs):  # type: ignore[no-untyped-def]
            calls.append((_name, threading.get_ident()))
            return _inner(*args, **kwargs)

        monkeypatch.setattr(owners[owner], name, counted)
    env = schedule.RehabCircleEnv(**schedule.KW)
    env.reset(seed=0)
    for _ in range(3):
        env.step(schedule.ACTION)
    names = [name for _, name in schedule._PYTHON_PARTS]
    assert sorted(calls) == sorted((name, threading.get_ident()) for name in names * 3)
