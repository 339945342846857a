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

import visynth.demo.cli
import visynth.eval.cli
import visynth.imu_synth.cli
import visynth.sim.cli
import visynth.sim.dataset.cli
import visynth.training.cli
import visynth.vio.cli
from visynth.base.cli import run_command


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

    def run(args: argparse.Namespace) -> int | None:
        if getattr(args, "configure_torch_threads", False):  # a torch-running command (base.threads)
            from visynth.base.threads import configure_threads

            configure_threads(args.threads)
        return args.func(args)

    return run_command(f"visynth {args.command}", run, args)


if __name__ == "__main__":
    sys.exit(main())
