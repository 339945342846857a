"""What every package's ``cli.py`` builds its subcommands from (docs/design.md §2): one way to add a command or
a group of commands, and the flags several commands share, each declared here once.

A command's own flags stay in its package's ``cli.py``; a flag moves here when a second package declares it.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from visynth.base.errors import InputError
from visynth.base.io import undo_claims_on_refusal


def add_command(
    sub: argparse._SubParsersAction,
    name: str,
    func: Callable[[argparse.Namespace], int],
    help: str,
    description: str | None = None,
) -> argparse.ArgumentParser:
    """The sub-command ``name`` of ``sub``; `visynth` calls ``func(args)`` when it is chosen."""
    p = sub.add_parser(name, help=help, description=description)
    p.set_defaults(func=func)
    return p


def add_command_group(
    sub: argparse._SubParsersAction, name: str, help: str, dest: str, metavar: str, description: str | None = None
) -> argparse._SubParsersAction:
    """A command that only groups sub-commands (``visynth dataset build``): the subparsers to add them to."""
    p = sub.add_parser(name, help=help, description=description)
    return p.add_subparsers(dest=dest, required=True, metavar=metavar)


def add_sequence_argument(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """The positional ``SEQ``: a sequence folder, for the commands that act on one."""
    p.add_argument("sequence", type=Path, metavar="SEQ", help=help)


def add_seed_argument(p: argparse.ArgumentParser, help: str | None = None, default: int | None = None) -> None:
    p.add_argument("--seed", type=int, default=default, help=help)


def add_workers_argument(p: argparse.ArgumentParser, help: str, default: int | None = None) -> None:
    p.add_argument("--workers", type=int, default=default, help=help)


def add_overwrite_argument(p: argparse.ArgumentParser, help: str | None = None) -> None:
    p.add_argument("--overwrite", action="store_true", help=help)


def add_quiet_argument(p: argparse.ArgumentParser, help: str | None = "no progress bar") -> None:
    p.add_argument("--quiet", action="store_true", help=help)


# Where a traceback from `visynth` or a bench script goes (README.md, "Reporting a bug").
BUG_REPORT = "visynth's issue tracker, with the command line and this traceback"


def run_command(prog: str, func: Callable[..., int | None], *args) -> int:
    """``func(*args)``'s exit status, ended as every visynth command ends (`visynth` itself and the bench scripts):
    bad input (``InputError``) is one line on stderr, ``<prog>: error: <message>``, status 2, no traceback, and the
    output folders the command had claimed (``base.io.claim_output``) go again; any other exception is a bug: its
    traceback, then one line that says so and where to report it (status 1)."""
    try:
        with undo_claims_on_refusal():
            return int(func(*args) or 0)
    except InputError as e:
        print(f"{prog}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; re-run the same command to resume", file=sys.stderr)
        return 130
    except Exception as e:  # not the user's input: a bug. Show it whole, then say so in one line.
        traceback.print_exc()
        print(
            f"{prog}: internal error ({type(e).__name__}): this is a bug in visynth, not in your input; please "
            f"report it to {BUG_REPORT}",
            file=sys.stderr,
        )
        return 1


def one_line(e: InputError) -> str:
    """The message on one line: a message quoting a library's multi-line text stays one line of the output."""
    return " ".join(str(e).split())
