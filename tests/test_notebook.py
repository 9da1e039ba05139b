"""The walkthrough notebook: committed with its outputs, and those are what a fresh run prints.

``notebooks/walkthrough.ipynb`` is committed executed, so that a reader who opens it where
it is stored (a code host renders the saved outputs) sees its tables and figures.

* :func:`test_committed_notebook_has_its_outputs` (fast) reads the committed file: the
  outputs of one run, in order, from a clean kernel; every figure; no error; nothing on
  stderr (no warning); under 1 MB.
* :func:`test_walkthrough_executes` (slow) runs the notebook from a clean kernel and checks
  that it shows what its text says it shows: the env's docstring sections whole, the
  session length the v0 agent was trained on, the baseline's effort against the same
  episode replayed here, and the claims its explanations make about the v0 table (the
  agent shrinks the circle) and the v1 contest.
* :func:`test_committed_outputs_are_a_fresh_run` (slow) compares the committed printed
  outputs with that fresh run's.

How they are compared: each code cell's printed text (stdout), with every number masked
and runs of blanks made one, must be equal; each number must equal the fresh one to
within one unit of its last printed digit (an integer: 1). Not to the last digit:
``reset(seed)`` gives bit-identical sessions on one machine, but on another the results
differ in the last bits of float64 (numba compiles the simulator for the host's CPU, NumPy
picks its SIMD kernels by CPU: README, "The ground truth"), and a figure rounded for print
can then change its last digit where the value lies near a rounding boundary. A change
that moves a printed figure by more than that (of the simulator, a policy, a model or a
cell) makes the committed outputs stale, and fails here. The figures are required, not
compared: their PNG bytes depend on matplotlib's version and the fonts.

To refresh the committed outputs after such a change, run this file:
``.venv/bin/python tests/test_notebook.py`` executes the notebook as the test does and
writes it in place (without timing metadata, so that a refresh changes only outputs).
"""

from __future__ import annotations

import inspect
import re
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "walkthrough.ipynb"
MAX_BYTES = 1_000_000
#: a printed number (sign, digits, optional decimals)
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?")
#: the v1 table's rows: policy, effort, N_EMG, gap_closed, radius mm, return, final
#: centre (x, y, z) mm, its distance from the oracle's centre in mm
V1_ROW = re.compile(
    r"^(\S+) +(\d\.\d{4}) +(\d\.\d{3}) +([-+]\d\.\d{3}) +(\d+\.\d) +(-?\d+\.\d) +"
    r"\( *([-+]\d+\.\d), +([-+]\d+\.\d), +([-+]\d+\.\d)\), +(\d+\.\d)$",
    re.M,
)


def execute(nb: Any) -> Any:
    """``nb`` executed in place from a clean kernel, in the notebook's folder."""
    from nbclient import NotebookClient

    NotebookClient(
        nb,
        timeout=900,
        kernel_name="python3",
        record_timing=False,
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    ).execute()
    return nb


def code_cells(nb: Any) -> list[Any]:
    return [c for c in nb.cells if c.cell_type == "code"]


def printed(cell: Any, stream: str = "stdout") -> str:
    return "".join(
        o.get("text", "")
        for o in cell.get("outputs", [])
        if o.output_type == "stream" and o.name == stream
    )


def figures(cell: Any) -> int:
    return sum("image/png" in o.get("data", {}) for o in cell.get("outputs", []))


def shows_a_figure(cell: Any) -> bool:
    return "plt.show()" in cell.source


def skeleton(text: str) -> str:
    """``text`` with every number masked and every run of blanks made one."""
    return re.sub(r"\s+", " ", NUMBER.sub("#", text)).strip()


def decimals(token: str) -> int:
    return len(token.partition(".")[2])


def numbers_differ(committed: str, fresh: str) -> list[str]:
    """The printed numbers of ``committed`` farther than one unit of their last printed
    digit from those of ``fresh`` (the texts' skeletons are equal)."""
    out = []
    for a, b in zip(NUMBER.findall(committed), NUMBER.findall(fresh), strict=True):
        unit = 10.0 ** -max(decimals(a), decimals(b))
        if abs(float(a) - float(b)) > 1.01 * unit:
            out.append(f"{a} (committed) vs {b} (fresh)")
    return out


def baseline_effort_truth(session_s: float) -> float:
    """The notebook's baseline episode (test-003, ``session_s``, seed 7), played here step
    by step: the mean ground-truth effort of its decisions."""
    import gymnasium as gym

    from rehab_gym.agents.baseline import NestedPolynomialBaseline
    from rehab_gym.task.action_map import ActionMap

    with warnings.catch_warnings():  # after importing gymnasium, whose own filter comes first
        warnings.filterwarnings("ignore", ".*RehabCircle-v0 is out of date")
        env = gym.make("RehabCircle-v0", patients="test-003", session_s=session_s)
    policy = NestedPolynomialBaseline(ActionMap.of(env))
    obs, _ = env.reset(seed=7)
    efforts, start, done = [], True, False
    while not done:
        action, _ = policy.predict(obs, None, np.array([start]), deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        efforts.append(info["effort_truth"])
        start, done = False, terminated or truncated
    return float(np.mean(efforts))


def test_committed_notebook_has_its_outputs() -> None:
    import nbformat

    assert NOTEBOOK.stat().st_size < MAX_BYTES, "the committed notebook is too large"
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = code_cells(nb)
    # one run, cell after cell, from a clean kernel: the counts 1, 2, ..., n
    assert [c.get("execution_count") for c in code] == list(range(1, len(code) + 1)), (
        "the committed notebook is not one run from a clean kernel: "
        "run `.venv/bin/python tests/test_notebook.py`"
    )
    for i, cell in enumerate(code, 1):
        kinds = [o.output_type for o in cell.get("outputs", [])]
        assert kinds, f"code cell [{i}] has no saved output"
        assert "error" not in kinds, f"code cell [{i}] saved an error"
        assert not printed(cell, "stderr"), f"code cell [{i}] wrote to stderr"
        assert figures(cell) == shows_a_figure(cell), f"code cell [{i}]: figure missing or extra"
    assert sum(map(figures, code)) >= 2
    # the timing of a run is not kept (a refresh would change every cell's metadata)
    assert not any("execution" in c.metadata for c in code), (
        "the committed notebook keeps execution timings (`jupyter execute --inplace` saves "
        "them): refresh it with `.venv/bin/python tests/test_notebook.py`"
    )


@pytest.fixture(scope="module")
def fresh() -> tuple[Any, float]:
    """The notebook executed now from a clean kernel, and its wall time (s)."""
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    start = time.perf_counter()
    execute(nb)
    return nb, time.perf_counter() - start


@pytest.mark.slow
def test_walkthrough_executes(fresh: tuple[Any, float], report) -> None:  # type: ignore[no-untyped-def]
    import yaml

    from rehab_gym.envs.rehab_circle_v0 import RehabCircleEnv

    nb, wall_s = fresh
    report(f"walkthrough notebook: executed in {wall_s:.1f} s")
    code = code_cells(nb)
    assert all(c.get("execution_count") for c in code)  # every cell ran
    assert not [o for c in code for o in c.get("outputs", []) if o.output_type == "error"]
    for cell in code:
        assert figures(cell) == shows_a_figure(cell)
    # the README's filter silences gymnasium's notice about v0
    assert "out of date" not in "".join(printed(c, "stderr") for c in code)
    text = "".join(printed(c) for c in code)

    # the env's docstring: its Description and Rewards sections, whole
    sections = inspect.cleandoc(RehabCircleEnv.__doc__ or "").split("\n## ")
    for name in ("Description", "Rewards"):
        section = next(s for s in sections if s.startswith(name + "\n"))
        assert f"## {section}\n" in text
    # the session the v0 agent was trained on (its observation's time is t / session_s)
    config = NOTEBOOK.parents[1] / "models" / "ppo_rehab_circle" / "config.yaml"
    session_s = float(yaml.safe_load(config.read_text())["env"]["session_s"])
    assert f"session {session_s:.0f} s, {round(session_s / 0.1)} decisions of 0.1 s" in text

    # the baseline's episode: the effort the notebook prints is the episode's own
    effort = float(re.search(r"effort \(truth\) (\d\.\d{4})", text).group(1))
    assert effort == pytest.approx(baseline_effort_truth(session_s), abs=5e-5)
    # its fit: a good fit, a least-effort point
    r2 = float(re.search(r"^R2 (-?\d\.\d{3})", text, re.M).group(1))
    assert r2 > 0.5
    assert "critical points in the explored box" in text and "least-effort point" in text

    # the v0 table: every policy on the same episode; the baseline's row is its episode
    # above, and the oracle circle needs less effort than the fixed one at the same radius
    found = re.findall(
        r"^(fixed|baseline|oracle|ppo) +(\d\.\d{4}) +(\d\.\d{3}) +(\d+\.\d) +(\d+\.\d) +"
        r"(-?\d+\.\d) +(-?\d+\.\d)$",
        text,
        re.M,
    )
    assert [row[0] for row in found] == ["fixed", "baseline", "oracle", "ppo"]
    eff, radius, final, ret, shortfall = (
        {row[0]: float(row[i]) for row in found} for i in (1, 3, 4, 5, 6)
    )
    assert eff["baseline"] == effort
    assert eff["oracle"] < eff["fixed"]
    assert radius["fixed"] == radius["oracle"] == 50.0
    assert shortfall["fixed"] == shortfall["oracle"] == 0.0
    # what the explanation says: PPO shrinks the circle to about two thirds of the
    # prescription and keeps it there, so its effort is below the oracle's; its return is
    # the worst, and without the charge for the radius it would beat the fixed circle's
    assert 30.0 < radius["ppo"] < 37.5 and final["ppo"] < 40.0
    assert eff["ppo"] < eff["oracle"]
    assert ret["ppo"] == min(ret.values())
    assert ret["ppo"] - shortfall["ppo"] > ret["fixed"]

    # the v1 contest at the prescribed radius
    rows = {m[0]: [float(v) for v in m[1:]] for m in V1_ROW.findall(text)}
    ppo_v1 = "PPO(seed_1/best_model)"
    assert list(rows) == ["FixedCircle", "NestedPolynomialBaseline", "OracleCircle", ppo_v1]
    eff1 = {name: r[0] for name, r in rows.items()}
    gap = {name: r[2] for name, r in rows.items()}
    distance = {name: r[-1] for name, r in rows.items()}
    assert all(r[3] == 50.0 for r in rows.values())  # every circle at the prescription
    assert gap["FixedCircle"] == 0.0 and gap["OracleCircle"] == 1.0
    assert distance["OracleCircle"] == 0.0
    assert eff1["OracleCircle"] == min(eff1.values())  # the oracle is a bound
    # what the text says: the baseline ends above the fixed circle, the agent closes most
    # of the gap without ending at the oracle's centre, the returns hardly separate them
    assert gap["NestedPolynomialBaseline"] < 0 and distance["NestedPolynomialBaseline"] > 20.0
    assert eff1["NestedPolynomialBaseline"] > eff1["FixedCircle"]
    assert gap[ppo_v1] > 0.5 and distance[ppo_v1] > 10.0
    # ... near the oracle's x and z, far below it
    dx, dy, dz = np.subtract(rows[ppo_v1][5:8], rows["OracleCircle"][5:8])
    assert abs(dx) < 5.0 and abs(dz) < 5.0 and dy < -20.0
    returns = [r[4] for r in rows.values()]
    assert (max(returns) - min(returns)) < 0.05 * abs(np.mean(returns))


@pytest.mark.slow
def test_committed_outputs_are_a_fresh_run(fresh: tuple[Any, float]) -> None:
    import nbformat

    committed = code_cells(nbformat.read(NOTEBOOK, as_version=4))
    now = code_cells(fresh[0])
    stale = []
    for i, (old, new) in enumerate(zip(committed, now, strict=True), 1):
        a, b = printed(old), printed(new)
        if skeleton(a) != skeleton(b):
            stale.append(f"code cell [{i}] prints other text:\n{a}\n-- now --\n{b}")
        else:
            stale += [f"code cell [{i}]: {d}" for d in numbers_differ(a, b)]
    assert not stale, (
        "the committed outputs are not a fresh run's; refresh them with "
        "`.venv/bin/python tests/test_notebook.py`:\n" + "\n".join(stale)
    )


if __name__ == "__main__":
    import nbformat

    nb = execute(nbformat.read(NOTEBOOK, as_version=4))
    nbformat.validate(nb)
    nbformat.write(nb, NOTEBOOK)
    print(f"{NOTEBOOK}: executed, {NOTEBOOK.stat().st_size / 1e3:.0f} kB")
