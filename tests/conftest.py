"""Shared fixtures."""

from __future__ import annotations

import faulthandler
import os
from pathlib import Path

# headless offscreen rendering; must be set before MuJoCo is imported
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

from rehab_gym.device.physics import DevicePhysics

#: a test still running after this many seconds of wall-clock time stops the whole run,
#: with every thread's stack on stderr: a hand-over between threads that is lost would
#: otherwise hang it, asleep, where a limit on CPU time (mutmut's) never ends it. A test
#: may ask for a tighter limit (``@pytest.mark.wall_limit(seconds)``); the environment
#: variable ``REHAB_GYM_TEST_WALL_LIMIT_S`` caps every limit (``scripts/mutation.sh``).
WALL_LIMIT_S = 1800.0


def wall_limit_s(marked: float | None) -> float:
    """The wall-clock limit of a test marked with ``marked`` seconds (``None``: not
    marked), under the cap ``REHAB_GYM_TEST_WALL_LIMIT_S`` when set."""
    limit = WALL_LIMIT_S if marked is None else float(marked)
    cap = os.environ.get("REHAB_GYM_TEST_WALL_LIMIT_S")
    if cap:
        try:
            capped = float(cap)
        except ValueError:
            raise pytest.UsageError(
                f"REHAB_GYM_TEST_WALL_LIMIT_S must be a number of seconds, got {cap!r}"
            ) from None
        if not capped > 0:
            raise pytest.UsageError(f"REHAB_GYM_TEST_WALL_LIMIT_S must be > 0, got {cap!r}")
        limit = min(limit, capped)
    return limit


#: a copy of the run's own stderr, which the test's captured output does not swallow
_STDERR = pytest.StashKey[int]()


def pytest_configure(config):  # type: ignore[no-untyped-def]
    wall_limit_s(None)  # a cap that is not a number stops the run before its first test
    capture = config.pluginmanager.getplugin("capturemanager")
    if capture is not None:  # its capture has begun: stderr is itself again while suspended
        capture.suspend_global_capture()
    try:
        config.stash[_STDERR] = os.dup(2)
    finally:
        if capture is not None:
            capture.resume_global_capture()


def pytest_unconfigure(config):  # type: ignore[no-untyped-def]
    fd = config.stash.get(_STDERR, None)
    if fd is not None:
        faulthandler.cancel_dump_traceback_later()
        os.close(fd)


@pytest.fixture(autouse=True, scope="session")
def _sb3_logdir(tmp_path_factory):  # type: ignore[no-untyped-def]
    """The folder SB3's logger makes for a model that learns with no log folder of its
    own (``SB3_LOGDIR``, read in this process and in subprocesses; otherwise a new
    ``SB3-<time>`` folder in the temp dir at every ``learn``): one in the run's own
    temporary folder, which pytest removes with its old runs' (even after a run that a
    wall-clock limit ended)."""
    if "SB3_LOGDIR" in os.environ:  # the user's own
        yield
        return
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3_logs"))
    try:
        yield
    finally:
        os.environ.pop("SB3_LOGDIR", None)


@pytest.fixture(autouse=True)
def _wall_limit(request):  # type: ignore[no-untyped-def]
    marker = request.node.get_closest_marker("wall_limit")
    faulthandler.dump_traceback_later(
        wall_limit_s(marker.args[0] if marker else None),
        exit=True,
        file=request.config.stash[_STDERR],
    )
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture
def physics() -> DevicePhysics:
    return DevicePhysics()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_joint_configs(physics: DevicePhysics, rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform samples inside the model's joint ranges, in device coordinates."""
    lo, hi = physics.joint_range[:, 0], physics.joint_range[:, 1]
    q_mj = rng.uniform(lo + 0.05, hi - 0.05, size=(n, 3))
    q = q_mj.copy()
    q[:, 2] = q_mj[:, 1] + q_mj[:, 2]  # q3 = q2 + elbow_rel
    return q


@pytest.fixture
def report(capsys):
    """Print a measured number to the terminal, uncaptured, so test logs show it."""

    def _print(*args: object) -> None:
        with capsys.disabled():
            print(*args)

    return _print


#: committed results no test may rewrite (a run on a changed simulator would add to them)
COMMITTED = (
    "models/oracles.json",
    "rehab_gym/data/population.json",
    "rehab_gym/data/probe_v1.json",
)


def _stamps() -> dict[str, tuple[int, int]]:
    root = Path(__file__).resolve().parents[1]
    out = {}
    for name in COMMITTED:
        p = root / name
        out[name] = (p.stat().st_mtime_ns, p.stat().st_size) if p.exists() else (0, 0)
    return out


@pytest.fixture(autouse=True)
def _committed_results_are_left_alone():  # type: ignore[no-untyped-def]
    before = _stamps()
    yield
    changed = [n for n, s in _stamps().items() if s != before[n]]
    assert not changed, f"a test rewrote committed results: {changed} (use a copy in tmp_path)"


def acts_as_the_model_on(policy, mine, theirs, through=None) -> None:
    """``policy`` on the bare env ``mine`` takes, step for step, the actions its model
    takes on SB3's wrappers ``theirs`` over the same sessions, across an episode's end
    (10 decisions a session: the second episode starts at step 10). With ``through``
    (a map of the model's action to the env's, as a residual's), the policy's action is
    the model's through it, and differs from the model's own (applied once, not zero
    times)."""
    import numpy as np

    theirs.seed(4)
    stacked = theirs.reset()
    obs, _ = mine.reset(seed=4)
    start = True
    for _ in range(15):
        a_mine, _ = policy.predict(obs, None, np.array([start]))
        a_theirs, _ = policy.model.predict(stacked, deterministic=True)
        if through is None:
            assert np.array_equal(a_mine, a_theirs[0])
        else:
            assert np.array_equal(a_mine, through(a_theirs[0]))
            assert not np.allclose(a_mine, a_theirs[0], atol=1e-3)
        obs, _, terminated, truncated, _ = mine.step(a_mine)
        stacked, _, _, _ = theirs.step(a_theirs)
        start = terminated or truncated
        if start:
            obs, _ = mine.reset()


def main_status(argv: list[str]) -> int:
    """``rehab-gym``'s exit status for ``argv``, argparse's refusals (``SystemExit``)
    included."""
    from rehab_gym.cli import main

    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def one_line_error(capsys, code: int, *needles: str) -> str:  # type: ignore[no-untyped-def]
    """The one line a refused command wrote on stderr (exit status 2, no traceback),
    checked to hold every one of ``needles``."""
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def steps_to_the_end(env) -> tuple[int, dict]:  # type: ignore[no-untyped-def]
    """Reset ``env`` (seed 0) and step it at action 0 until it terminates: the number
    of steps and the last info. It must never be truncated (no time limit is given), and
    no step before the last may give a ``termination_reason``."""
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for n in range(1, 10_000):
        _, _, terminated, truncated, info = env.step(action)
        assert not truncated
        if terminated:
            return n, info
        assert "termination_reason" not in info
    raise AssertionError("the session did not end")
