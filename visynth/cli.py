"""The ``visynth`` command: the one place that registers every package's subcommands (docs/design.md §2).

Each package's ``cli.py`` adds the commands for the objects it owns and imports only packages below it; this
module, at the top of the dependency picture, wires them together. User errors (``visynth.base.errors.InputError``
and its subclasses) end in one message and exit status 2, without a traceback, and the output folders the command
had claimed (``base.io.claim_output``) are removed again. Any other exception is a bug in visynth: its traceback
is kept, followed by one line that says so and where to report it (exit status 1).
"""

from __future__ import annotations

import argparse
import sys
import traceback

import visynth.demo.cli
import visynth.eval.cli
import visynth.imu_synth.cli
import visynth.sim.cli
import visynth.sim.dataset.cli
import visynth.training.cli
import visynth.vio.cli
from visynth.base.errors import InputError
from visynth.base.io import undo_claims_on_refusal

# Where a traceback from `visynth` goes (README.md, "Reporting a bug").
BUG_REPORT = "visynth's issue tracker, with the command line and this traceback"


class _Parser(argparse.ArgumentParser):
    """argparse's parser whose usage errors (a mistyped flag, ``--frames abc``) end like every other refusal: one
    line naming the setting, exit status 2 (argparse's default prints the whole usage first)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="visynth",
        description="synthetic visual-inertial depth data and the ScaleMapLearner training/evaluation harness",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    imu_commands = visynth.imu_synth.cli.register(sub)  # `imu allan` acts on IMU files ...
    visynth.sim.cli.register(sub, imu_commands)  # ... `imu synth|check` on sequences, so sim adds those
    visynth.sim.dataset.cli.register(sub)
    visynth.vio.cli.register(sub)
    visynth.training.cli.register(sub)
    visynth.eval.cli.register(sub)
    visynth.demo.cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with undo_claims_on_refusal():
            return int(args.func(args) or 0)
    except InputError as e:
        print(f"visynth {args.command}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; re-run the same command to resume", file=sys.stderr)
        return 130
    except Exception as e:  # not the user's input: a bug. Show it whole, then say so in one line.
        traceback.print_exc()
        print(
            f"visynth {args.command}: internal error ({type(e).__name__}): this is a bug in visynth, not in your "
            f"input; please report it to {BUG_REPORT}",
            file=sys.stderr,
        )
        return 1


def _one_line(e: InputError) -> str:
    """The message on one line: a message quoting a library's multi-line text stays one line of the output."""
    return " ".join(str(e).split())


if __name__ == "__main__":
    sys.exit(main())
