"""``visynth dataset build | info | verify``: ``register(subparsers)`` adds the ``dataset`` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from visynth.base.cli import add_command, add_command_group, add_quiet_argument, add_workers_argument


def register(subparsers) -> None:
    sub = add_command_group(
        subparsers,
        "dataset",
        "whole datasets: many scenes and sequences, splits, a manifest",
        "dataset_command",
        "SUBCOMMAND",
        description="Build, inspect and verify datasets of many sequences.",
    )

    b = add_command(
        sub,
        "build",
        _run_build,
        help="generate every sequence of a dataset config (resumes an interrupted build)",
        description="Generate DIR/<split>/<scene_id>/<sequence_id>/ for every sequence of the config, "
        "with DIR/manifest.json. Re-running the same command resumes; failed sequences are "
        "retried.",
    )
    src = b.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", type=Path, help="dataset config YAML (copy one of sim/dataset/presets/)")
    src.add_argument("--preset", help="a shipped config: tartanair-style | void-like")
    b.add_argument("--out", type=Path, required=True, help="the dataset folder")
    add_workers_argument(b, "sequences at once (default: half the CPU cores locally, the cluster's CPUs on Ray)")
    b.add_argument("--executor", default="local", help="local (process pool, default) | ray")
    b.add_argument(
        "--ray-address", help="an existing Ray cluster (e.g. ray://head:10001 or auto); default: a local Ray instance"
    )
    add_quiet_argument(b)

    i = add_command(sub, "info", _run_info, "counts, sizes, splits, failures and a contact sheet of sample frames")
    i.add_argument("dataset", type=Path, metavar="DIR")
    i.add_argument("--sheet", type=Path, help="contact sheet PNG to write (default DIR/contact_sheet.png)")
    i.add_argument("--max-sequences", type=int, default=8, help="rows of the contact sheet (default 8)")
    i.add_argument("--no-sheet", action="store_true", help="print the counts only")

    v = add_command(
        sub, "verify", _run_verify, "checksums, completeness, splits, depth/pose consistency; exit 2 on problems"
    )
    v.add_argument("dataset", type=Path, metavar="DIR")
    v.add_argument("--pairs", type=int, default=3, help="frame pairs per sequence for the depth/pose check (default 3)")
    add_workers_argument(v, "threads for hashing and checks (default 4)", default=4)


def _run_build(args: argparse.Namespace) -> int:
    from visynth.sim.dataset.build import build
    from visynth.sim.dataset.config import load_config, preset_path

    config = load_config(args.config if args.config is not None else preset_path(args.preset))
    s = build(
        config,
        args.out,
        workers=args.workers,
        executor=args.executor,
        ray_address=args.ray_address,
        progress=not args.quiet,
    )
    rate = f"; {s.frames_rendered / s.seconds:.1f} frames/s" if s.frames_rendered and s.seconds > 0 else ""
    print(
        f"{s.out}: {s.complete} of {s.total} sequences complete ({s.skipped} already done, {s.ran} made now, "
        f"{s.frames_rendered} frames rendered in {s.seconds:.1f} s{rate}), {s.failed} failed"
    )
    for sid, error in s.failures:
        print(f"  failed: {sid}: {error}", file=sys.stderr)
    return 1 if s.failed else 0


def _run_info(args: argparse.Namespace) -> int:
    from visynth.base.errors import InputError
    from visynth.base.io import IMAGE_SUFFIXES, claim_output
    from visynth.sim.dataset.info import contact_sheet, dataset_info, format_info

    info = dataset_info(args.dataset)
    sheet = None
    if not args.no_sheet:  # the sheet's settings and path, checked before anything is printed
        if args.max_sequences < 1:
            raise InputError(f"--max-sequences must be at least 1, got {args.max_sequences}")
        sheet = claim_output(args.sheet or args.dataset / "contact_sheet.png", "--sheet", "file", IMAGE_SUFFIXES)
    print(format_info(info))
    if sheet is not None:
        shown = contact_sheet(args.dataset, sheet, args.max_sequences)
        print(f"wrote {sheet} ({len(shown)} sequences)")
    return 0


def _run_verify(args: argparse.Namespace) -> int:
    from visynth.sim.dataset.verify import verify_dataset

    report = verify_dataset(args.dataset, pairs=args.pairs, workers=args.workers)
    if report.ok:
        print(
            f"{report.root}: OK ({report.sequences} sequences, {report.frames} frames: checksums, completeness, "
            f"splits and depth/pose consistency)"
        )
        return 0
    print(f"visynth dataset verify: {report.root}: {len(report.problems)} problem(s):", file=sys.stderr)
    for line in report.problems:
        print(f"  {line}", file=sys.stderr)
    return 2
