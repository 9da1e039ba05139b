"""A fingerprint of the simulator's sources, for caches of results computed on it.

Ground-truth results (the oracle's circles, the population's centre) are expensive to
compute and hold only for the simulator that computed them. :func:`simulator_hash`
digests what decides them: the code of the modules that simulate (the device, the
patient, the scene, the session loop and its compiled form, the task and the
environments, the oracle's search) and their data (the paper's numbers, the device's
MJCF). Python modules are digested as their syntax tree with docstrings removed, so
editing documentation or comments keeps the caches, and any change to what runs
invalidates them. No hand-bumped version number is involved. A module within those
folders that decides no such result (:data:`NOT_DECIDING`: the batched vector env) is
left out, so that its changes keep the caches.
"""

from __future__ import annotations

import ast
import hashlib
from functools import cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
#: what decides a ground-truth result, relative to the package (folders: every file):
#: ``physics`` for results of the simulated device and patient alone (effort maps),
#: ``session`` adds the task and the environments (the v1 oracle's sessions)
SIMULATOR_SOURCES = {
    "physics": (
        "compiled", "device", "physiology", "data/dhgt_paper.json", "geometry.py",
        "interval.py", "oracle.py", "paper.py", "scene.py", "session.py", "trajectories.py",
    ),
    "session": (
        "compiled", "device", "envs", "physiology", "task", "data/dhgt_paper.json",
        "geometry.py", "interval.py", "oracle.py", "paper.py", "scene.py", "session.py",
        "trajectories.py",
    ),
}  # fmt: skip
#: files within :data:`SIMULATOR_SOURCES` that decide no ground-truth result, with why
NOT_DECIDING = {
    "envs/vector.py": "the batch of environments: the ground truth is searched on single "
    "environments, and the batch gives their sessions bit for bit (tests/test_vector_env.py)",
    "compiled/handover.py": "the batch's threads taking turns at Python (envs/vector.py)",
}


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            first = body[0] if body else None
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                node.body = body[1:] or [ast.Pass()]
    return tree


def _digest(path: Path) -> bytes:
    data = path.read_bytes()
    if path.suffix == ".py":
        tree = _strip_docstrings(ast.parse(data, filename=str(path)))
        return ast.dump(tree, annotate_fields=False, include_attributes=False).encode()
    return data


def simulator_files(scope: str = "session") -> list[Path]:
    """The files :func:`simulator_hash` digests, sorted: :data:`SIMULATOR_SOURCES`
    ``[scope]`` (folders: their Python, XML and JSON files), less :data:`NOT_DECIDING`."""
    if scope not in SIMULATOR_SOURCES:
        raise ValueError(f"scope must be one of {sorted(SIMULATOR_SOURCES)}, got {scope!r}")
    files: list[Path] = []
    for name in SIMULATOR_SOURCES[scope]:
        p = PACKAGE / name
        if p.is_dir():
            files.extend(
                f for f in p.rglob("*") if f.is_file() and f.suffix in (".py", ".xml", ".json")
            )
        else:
            files.append(p)
    skipped = {PACKAGE / name for name in NOT_DECIDING}
    return sorted(f for f in files if f not in skipped)


@cache
def simulator_hash(scope: str = "session") -> str:
    """The first 16 hex digits of the SHA-256 of :func:`simulator_files` ``(scope)``."""
    h = hashlib.sha256()
    for f in simulator_files(scope):
        h.update(str(f.relative_to(PACKAGE)).encode())
        h.update(b"\0")
        h.update(_digest(f))
        h.update(b"\0")
    return h.hexdigest()[:16]
