"""What a non-editable install ships: every package of the tree, and its data files."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def declared() -> tuple[set[str], dict[str, str], dict[str, list[str]]]:
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return set(tool["packages"]), tool["package-dir"], tool["package-data"]


def test_every_package_of_the_tree_is_declared() -> None:
    """setuptools' explicit list: a package left out of it works in the editable
    install the project's own set-up makes, and is missing from a wheel."""
    packages, dirs, _ = declared()
    where = {Path(v): k for k, v in dirs.items()}
    found = set()
    for init in [*ROOT.glob("rehab_gym/**/__init__.py"), *ROOT.glob("agents/**/__init__.py")]:
        folder = init.parent.relative_to(ROOT)
        top = next((where[p] for p in where if folder.is_relative_to(p)), None)
        if top is None:
            found.add(".".join(folder.parts))
        else:
            rest = folder.relative_to(next(p for p in where if folder.is_relative_to(p)))
            found.add(".".join([top, *rest.parts]))
    assert found - packages == set()


def test_the_committed_data_files_are_package_data() -> None:
    from fnmatch import fnmatch

    _, _, data = declared()
    patterns = data["rehab_gym"]
    for name in ("population.json", "probe_v1.json", "dhgt_paper.json"):
        assert any(fnmatch(f"data/{name}", p) for p in patterns), name
        assert (ROOT / "rehab_gym" / "data" / name).exists()
