"""The ``rehab-gym`` console command: one subcommand per job.

Conventions: every subcommand has ``--help`` and ``--json`` (one JSON object on stdout,
nothing else there; snake_case keys carrying their unit). Human-readable tables go to
stdout without ``--json``; warnings go to stderr. A user error exits with status 2 and
one line on stderr naming the problem.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from rehab_gym import __version__
from rehab_gym.cli import (
    aggregate,
    assess,
    bench,
    characterize,
    compare,
    convert,
    effort_map,
    population,
    probe_fit,
    soak,
    track,
    train,
    video,
    workspace,
)
from rehab_gym.cli.common import UserError

#: subcommand modules; each has ``NAME``, ``HELP``, ``add_arguments`` and ``run``
SUBCOMMANDS = (
    track,
    workspace,
    effort_map,
    assess,
    convert,
    characterize,
    population,
    probe_fit,
    train,
    compare,
    aggregate,
    video,
    bench,
    soak,
)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rehab-gym",
        description="Simulated haptic device, patient and the paper's effort-adaptive therapy.",
    )
    parser.add_argument("--version", action="version", version=f"rehab-gym {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in SUBCOMMANDS:
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except BrokenPipeError:  # e.g. piped into `head`: stop quietly
        sys.stderr.close()
        return 141
    except (UserError, ValueError, OSError) as exc:  # user errors: one line, status 2
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"rehab-gym {args.command}: error: {message}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # a size asked for beyond the machine (numpy names it)
        detail = str(exc).splitlines()[0] if str(exc) else "out of memory"
        print(
            f"rehab-gym {args.command}: error: not enough memory for what was asked "
            f"({detail}): ask for less (a shorter duration, a coarser resolution)",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:
        print(f"rehab-gym {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
