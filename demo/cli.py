"""demo's subcommand: `visynth demo`.

``register(sub)`` adds it to the `visynth` parser (visynth.cli wires it); the handler returns an exit status and
raises ``InputError`` for bad input (the `visynth` command prints it and exits 2). The pipeline is imported inside
the handler, so building the parser stays light.
"""

from __future__ import annotations

import argparse

from visynth.base.cli import add_command, add_quiet_argument, add_seed_argument, add_workers_argument
from visynth.base.errors import InputError
from visynth.base.threads import add_threads_argument
from visynth.training.cli import add_mono_argument, quiet_lightning


def register(sub) -> None:
    p = add_command(
        sub,
        "demo",
        demo_command,
        help="the main job: build data, train the SML, evaluate GA vs GA+SML on held-out scenes, report",
        description="Builds a MuJoCo training set and held-out test sets (training condition, sparsity shift, and a "
        "Blender/Cycles renderer shift when bpy is installed), checks the IMU, trains the SML, evaluates GA "
        "against GA+SML on each test set and writes DIR/report.md and a self-contained DIR/report.html. "
        "Re-running the same command resumes: finished stages are skipped.",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    p.add_argument("--quick", action="store_true", help="the smaller profile (under 5 minutes on 2 CPU cores)")
    p.add_argument("--profile", default=None, help=argparse.SUPPRESS)  # full | quick | tiny (the tests')
    add_mono_argument(p)
    add_workers_argument(p, "sequences rendered at once (default: half the cores)")
    add_seed_argument(p, "root seed of data, training and evaluation (default 0)", default=0)
    add_threads_argument(p)
    add_quiet_argument(p, "no progress bars")


def demo_command(args) -> int:
    from visynth.demo.pipeline import run_demo
    from visynth.demo.settings import DemoConfig

    if args.quick and args.profile not in (None, "quick"):
        raise InputError(f"--quick and --profile {args.profile} contradict each other; give one")
    profile = args.profile or ("quick" if args.quick else "full")
    if args.quiet:
        quiet_lightning()
    result = run_demo(
        DemoConfig(out=args.out, profile=profile, seed=args.seed, mono=args.mono, workers=args.workers),
        progress=not args.quiet,
    )
    print(result.summary_line())
    return 0
