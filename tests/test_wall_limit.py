"""The suite's wall-clock limit per test (``tests/conftest.py``): a test asleep past its
limit ends the run with its stack on stderr; one that finishes in time leaves no timer
behind for the next. Each case runs pytest in a subprocess, on a test file of its own."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import wall_limit_s

ROOT = Path(__file__).resolve().parents[1]
CONFTEST = f"""
import sys
sys.path.insert(0, {str(ROOT)!r})
from tests.conftest import _wall_limit, pytest_configure, pytest_unconfigure  # noqa: F401
"""


def _pytest(
    tmp_path: Path, tests: str, cap: str | None = None
) -> tuple[subprocess.CompletedProcess, float]:  # type: ignore[type-arg]
    """pytest run on ``tests`` in ``tmp_path`` (``cap``: ``REHAB_GYM_TEST_WALL_LIMIT_S``);
    what it printed and its wall-clock time."""
    (tmp_path / "conftest.py").write_text(CONFTEST)
    (tmp_path / "test_case.py").write_text(tests)
    env = {k: v for k, v in os.environ.items() if k != "REHAB_GYM_TEST_WALL_LIMIT_S"}
    if cap is not None:
        env["REHAB_GYM_TEST_WALL_LIMIT_S"] = cap
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-W",
         "ignore::pytest.PytestUnknownMarkWarning", "test_case.py"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    return done, time.monotonic() - start


ASLEEP = """
import time
import pytest

@pytest.mark.wall_limit(1)
def test_asleep_past_its_limit():
    time.sleep(60)
"""


def test_a_test_asleep_past_its_limit_ends_the_run_with_its_stack(tmp_path: Path) -> None:
    done, wall = _pytest(tmp_path, ASLEEP)
    assert done.returncode != 0
    assert wall < 60, "the run waited for the test's sleep to end"
    assert "Timeout" in done.stderr and "test_asleep_past_its_limit" in done.stderr


UNMARKED = ASLEEP.replace("@pytest.mark.wall_limit(1)\n", "")


def test_the_environment_caps_the_limit_of_every_test(tmp_path: Path) -> None:
    done, wall = _pytest(tmp_path, UNMARKED, cap="1")
    assert done.returncode != 0 and wall < 60
    assert "test_asleep_past_its_limit" in done.stderr


IN_TIME = """
import time
import pytest

@pytest.fixture(scope="module")
def slow_to_close():  # closed after the test's own limit has run out
    yield
    time.sleep(3)

@pytest.mark.wall_limit(2)
def test_quick(slow_to_close):
    time.sleep(0.1)
"""


def test_a_test_finished_in_time_leaves_no_timer_behind(tmp_path: Path) -> None:
    done, _ = _pytest(tmp_path, IN_TIME)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 passed" in done.stdout


def test_the_limits_read(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("REHAB_GYM_TEST_WALL_LIMIT_S", raising=False)
    assert wall_limit_s(None) == 1800.0
    assert wall_limit_s(300) == 300.0
    monkeypatch.setenv("REHAB_GYM_TEST_WALL_LIMIT_S", "60")
    assert wall_limit_s(None) == 60.0
    assert wall_limit_s(300) == 60.0
    assert wall_limit_s(5) == 5.0
    for bad in ("soon", "0", "-3", "nan"):
        monkeypatch.setenv("REHAB_GYM_TEST_WALL_LIMIT_S", bad)
        with pytest.raises(pytest.UsageError, match="REHAB_GYM_TEST_WALL_LIMIT_S"):
            wall_limit_s(None)
