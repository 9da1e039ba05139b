"""Helpers shared by the subcommands: JSON output, tables, plot paths."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from rehab_gym.io_utils import file_in_the_way


class UserError(Exception):
    """A problem with what the user asked for; reported in one line, exit status 2."""


def add_output_arguments(parser: argparse.ArgumentParser, *, plot: bool = True) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    if plot:
        parser.add_argument("--plot", type=Path, metavar="PATH", help="write a figure (PNG)")


def add_oracle_cache_argument(
    parser: argparse.ArgumentParser,
    help: str = "effort maps kept between runs (default: the committed table)",
) -> None:
    """``--oracle-cache FILE``: the ground-truth table to read and extend (by default
    the committed one, ``DEFAULT_ORACLE_CACHE``)."""
    from rehab_gym.agents.registry import DEFAULT_ORACLE_CACHE

    parser.add_argument(
        "--oracle-cache", type=Path, default=DEFAULT_ORACLE_CACHE, metavar="FILE", help=help
    )


def seed_list(text: str) -> list[int]:
    """A ``--seeds`` value: distinct integers separated by commas (``ValueError``, which
    the CLI reports in one line, otherwise)."""
    try:
        seeds = [int(s) for s in text.split(",")]
    except ValueError:
        raise ValueError(f"--seeds must be integers separated by commas, got {text!r}") from None
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must be distinct, got {text!r}")
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seeds must be non-negative whole numbers, got {text!r}")
    return seeds


def seed(text: str) -> int:
    """A ``--seed`` value: a non-negative whole number (numpy's generators take no other)."""
    try:
        value = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from exc
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative whole number, got {text!r}")
    return value


def _float(text: str, *, allow_zero: bool) -> float:
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise argparse.ArgumentTypeError(f"must be a {kind} number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    return _float(text, allow_zero=False)


def nonnegative_float(text: str) -> float:
    return _float(text, allow_zero=True)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from exc
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive whole number, got {text!r}")
    return value


def emit_json(obj: dict[str, Any]) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def check_output_folder(path: Path, flag: str) -> None:
    """Fail before the work starts if ``path`` cannot be a folder to write into."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path} is a file, not a folder")
    above = file_in_the_way(path)
    if above is not None:
        raise UserError(f"{flag} {path}: {above} is a file, not a folder")


def check_output_file(path: Path, flag: str, suffixes: tuple[str, ...] = ()) -> None:
    """Fail before the work starts if ``path`` cannot be written as a file (one of
    ``suffixes``, when given); a missing folder is made when the file is written
    (:func:`make_parent_folder`)."""
    if suffixes and path.suffix.lower() not in suffixes:
        raise UserError(f"{flag} {path}: use a {' or '.join(suffixes)} file name")
    if path.is_dir():
        raise UserError(f"{flag} {path} is a folder, not a file")
    above = file_in_the_way(path)
    if above is not None:
        raise UserError(f"{flag} {path}: {above} is a file, not a folder")


def check_not_input(path: Path | None, flag: str, source: Path) -> None:
    """Fail before the work starts if writing ``path`` would overwrite the input file
    ``source``: the same path once resolved (symbolic links followed) or the same file
    (a hard link)."""
    if path is None:
        return
    same = path.resolve() == source.resolve()
    if not same and path.exists() and source.exists():
        try:
            same = os.path.samefile(path, source)
        except OSError:
            same = False
    if same:
        raise UserError(
            f"{flag} {path} is the input file {source}: writing it would overwrite the "
            "input; give another path"
        )


def make_parent_folder(path: Path) -> None:
    """Create the folder ``path`` is to be written in, as the commands that write files
    do (after :func:`check_output_file`, which refuses a file in the way)."""
    path.parent.mkdir(parents=True, exist_ok=True)


def check_plot_path(path: Path | None) -> None:
    """Fail before the work starts if the plot cannot be written where asked."""
    if path is None:
        return
    if path.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise UserError(f"--plot {path}: use a .png, .pdf or .svg file name")
    check_output_file(path, "--plot")


def table(rows: list[tuple[str, str]]) -> str:
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
