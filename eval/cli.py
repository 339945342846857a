"""eval's subcommands: `visynth eval`, `visynth eval-mono`, `visynth study sparsity|transfer`, `visynth bench
pipeline` (`visynth demo` is demo.cli's).

``register(sub)`` adds them to the `visynth` parser (visynth.cli wires it); handlers return an exit status and raise
``InputError`` for bad input (the `visynth` command prints it and exits 2). Heavy imports stay inside handlers.
"""

from __future__ import annotations

import argparse

from visynth.base.cli import add_command, add_command_group, add_quiet_argument, add_seed_argument
from visynth.base.threads import add_threads_argument
from visynth.training.cli import add_mono_argument, add_network_size_argument, add_runtime_argument


def register(sub) -> None:
    _register_eval(sub)
    _register_eval_mono(sub)
    _register_study(sub)
    _register_bench(sub)


# The flags `visynth eval` and `visynth eval-mono` share: what to evaluate on, and where the results go.


def _add_dataset_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dataset",
        required=True,
        metavar="KIND:PATH",
        help="void:RELEASE_ROOT | nyuv2:LABELED_MAT | tartanair:ROOT | visynth:FOLDER",
    )


def _add_split_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--split", default=None, help="void / nyuv2: train | test (default test); visynth: DIR/<split>/")


def _add_max_frames_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-frames", type=int, default=None, help="evaluate only the first N frames")


def _add_out_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output folder")


# ------------------------------------------------------------------------------------------- eval


def _register_eval(sub) -> None:
    p = add_command(
        sub,
        "eval",
        eval_command,
        help="evaluate GA only and GA+SML on a dataset (tables, figures, the paper's numbers beside ours)",
        description="Evaluate GA only and GA+SML on the same pixels; writes results.md / .csv / .json, frames.csv "
        "(per-frame metrics) and figures/frames.png in the paper's row layout.",
    )
    p.add_argument(
        "--checkpoint",
        required=True,
        metavar="CKPT",
        help="SML checkpoint (from `visynth train`, or an official VI-Depth one), or 'none' for GA only",
    )
    _add_dataset_argument(p)
    p.add_argument(
        "--protocol",
        default=None,
        help="void | nyuv2 | tartanair | synthetic (default: the dataset's own; visynth: synthetic)",
    )
    p.add_argument(
        "--sparse",
        default=None,
        help="void: 150|500|1500 (default 150); nyuv2: uniform:N|harris_kmeans:N; tartanair: PATTERN:POINTS"
        "[:SOURCE]; visynth: a stored set NAME or PATTERN:POINTS[:SOURCE]",
    )
    add_mono_argument(p)
    p.add_argument(
        "--depth-model",
        default=None,
        help="the network that made precomputed / hf depth (e.g. dpt_hybrid), to show the paper's rows",
    )
    _add_split_argument(p)
    _add_max_frames_argument(p)
    p.add_argument("--figures", type=int, default=3, help="frames drawn in figures/frames.png (0: none; default 3)")
    p.add_argument(
        "--norm",
        default=None,
        metavar="GA_MEAN,GA_STD,SC_MEAN,SC_STD",
        help="SML input normalisation, for checkpoints that do not store it",
    )
    add_network_size_argument(p)
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    add_runtime_argument(p)
    add_threads_argument(p)
    add_seed_argument(p, "root seed for drawn sparse points and the stand-in", default=0)
    p.add_argument(
        "--save-predictions",
        action="store_true",
        help="also write predictions/NNNNNN.npz (GA, SML and ground-truth depth of each scored frame)",
    )
    add_temporal_arguments(p)
    add_quiet_argument(p)
    _add_out_argument(p)


def add_temporal_arguments(p: argparse.ArgumentParser, metrics: bool = True) -> None:
    """--temporal (the metrics over consecutive frames) and --temporal-ga (causal temporal GA)."""
    if metrics:
        p.add_argument(
            "--temporal",
            action="store_true",
            help="also score temporal consistency: TAE, iTAE and GA jitter over consecutive frames (ground-truth "
            "poses; docs/evaluation.md)",
        )
    p.add_argument(
        "--temporal-ga",
        default=None,
        metavar="none|filter[:TAU_S]|kalman[:Q]|window[:N]",
        help="GA per frame (none, the default) or causal over each sequence: filter (time constant TAU_S s, "
        "default 0.5), kalman (process noise Q per sqrt(s), default 0.05) or window (least squares over the last N "
        "frames' points carried by the VIO's poses, default 10; needs a stored VIO sparse set); training.temporal",
    )


def _print_result(result) -> int:
    """The result table, then where each output file went."""
    print(result.table.to_markdown())
    for what, path in result.paths.items():
        print(f"{what}: {path}")
    return 0


def eval_command(args) -> int:
    from visynth.training.sources import DatasetArg

    dataset = DatasetArg.parse(args.dataset)  # before the heavy imports: a mistyped dataset fails at once
    from visynth.eval.run import eval_config_from_args, run_eval

    config = eval_config_from_args(args, dataset)
    result = run_eval(config, progress=not args.quiet)
    status = _print_result(result)
    if result.temporal is not None:
        print(result.temporal.to_markdown())
    return status


def eval_config_from_argv(argv: list[str]):
    """The EvalConfig that `visynth eval ARGV` runs (ARGV without the command's name), parsed as the command parses
    it: for a caller that records the command line beside its run (demo.evaluate), so the two cannot differ."""
    from visynth.eval.run import eval_config_from_args
    from visynth.training.sources import DatasetArg

    parser = argparse.ArgumentParser(prog="visynth")
    _register_eval(parser.add_subparsers())
    args = parser.parse_args(["eval", *argv])
    return eval_config_from_args(args, DatasetArg.parse(args.dataset))


# ------------------------------------------------------------------------------------------- eval-mono


def _register_eval_mono(sub) -> None:
    p = add_command(
        sub,
        "eval-mono",
        eval_mono_command,
        help="zero-shot relative-depth evaluation of a monocular network (MiDaS protocol)",
        description="Per image: least-squares scale and shift in inverse depth, then AbsRel and delta1 in depth, "
        "beside "
        "a trivial baseline (the training set's mean inverse-depth image, aligned the same way). Writes "
        "results.md / .csv / .json, frames.csv and figures/mono.png. See docs/mono.md.",
    )
    p.add_argument(
        "--checkpoint",
        required=True,
        metavar="CKPT|visynth:CKPT|midas_small:WEIGHTS",
        help="a `visynth train-mono` checkpoint (or the .onnx `visynth export-model` made of one: give --baseline "
        "too), or MiDaS-small weights (midas_v21_small_256.pt)",
    )
    _add_dataset_argument(p)
    _add_split_argument(p)
    p.add_argument("--protocol", default=None, help="void | nyuv2 | tartanair | synthetic (default: the dataset's own)")
    p.add_argument(
        "--baseline",
        default=None,
        metavar="CKPT",
        help="the train-mono checkpoint whose training-set mean inverse-depth image is the baseline "
        "(default: --checkpoint's own; required for midas_small weights)",
    )
    _add_max_frames_argument(p)
    p.add_argument("--figures", type=int, default=4, help="frames drawn in figures/mono.png (0: none)")
    p.add_argument("--device", default="cpu", help="cpu | cuda")
    add_runtime_argument(p, "the network (a .onnx from `visynth export-model` always runs on onnx)")
    add_threads_argument(p)
    add_quiet_argument(p)
    _add_out_argument(p)


def eval_mono_command(args) -> int:
    from visynth.base.config import flag_values
    from visynth.base.errors import InputError
    from visynth.eval.mono import MonoEvalConfig, run_mono_eval

    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be a positive integer, got {args.max_frames}")
    if args.figures < 0:
        raise InputError(f"--figures must be >= 0, got {args.figures}")
    config = MonoEvalConfig(**flag_values(MonoEvalConfig, args))
    return _print_result(run_mono_eval(config, progress=not args.quiet))


# ------------------------------------------------------------------------------------------- study


def _register_study(sub) -> None:
    studies = add_command_group(sub, "study", "sparsity and sim-to-real transfer studies", "study", "STUDY")
    for name, config_class, help, description in (
        (
            "sparsity",
            "SparsityConfig",
            "sweep sparse patterns x densities (x depth sources): GA and GA+SML each",
            "Sweep sparse patterns x densities (x sparse depth sources) over a dataset; "
            "writes sparsity.md / .csv / .json and plots (error vs density, coverage vs error).",
        ),
        (
            "transfer",
            "TransferConfig",
            "one SML per training source (several seeds), each on every test source: a matrix",
            "Train one SML per training source (a domain, or a mix of domains) with each seed, through "
            "`visynth train`'s trainer, and evaluate each on every domain; writes transfer.md / .csv / .json, "
            "transfer_matrix.md / .csv / .json (printed) and plots/transfer_heatmap.png.",
        ),
    ):
        s = add_command(studies, name, study_command, help, description)
        module = "transfer" if name == "transfer" else "studies"
        s.add_argument("--config", required=True, help=f"YAML study config (see eval.{module}.{config_class})")
        s.add_argument("--out", default=None, help="output folder (overrides the config's out)")
        add_threads_argument(s)
        add_quiet_argument(s, help=None)


def study_command(args) -> int:
    from visynth.eval import studies, transfer

    load, run = {
        "sparsity": (studies.load_sparsity_config, studies.run_sparsity_study),
        "transfer": (transfer.load_transfer_config, transfer.run_transfer_study),
    }[args.study]
    if args.quiet:
        from visynth.training.cli import quiet_lightning

        quiet_lightning()
    return _print_result(run(load(args.config, out=args.out), progress=not args.quiet))


# ------------------------------------------------------------------------------------------- bench


def _register_bench(sub) -> None:
    benches = add_command_group(sub, "bench", "runtime benchmarks", "bench", "BENCH")
    b = add_command(
        benches,
        "pipeline",
        bench_pipeline_command,
        help="per-stage runtime: depth inference, GA, scaffolding, SML (paper's table)",
        description="Per-stage runtime of the whole pipeline, beside the paper's Jetson numbers; "
        "on the CPU, and on the GPU when torch sees one.",
    )
    b.add_argument("--device", default="auto", help="auto (CPU, plus CUDA when available) | cpu | cuda")
    b.add_argument("--runs", type=int, default=100, help="timed runs (default 100, as the paper)")
    b.add_argument("--warmup", type=int, default=20, help="warm-up runs dropped first (default 20, as the paper)")
    b.add_argument("--height", type=int, default=480)
    b.add_argument("--width", type=int, default=640)
    b.add_argument("--points", type=int, default=150, help="sparse points (default 150, as the paper)")
    b.add_argument("--midas-weights", default=None, help="midas_v21_small_256.pt (default: random weights)")
    b.add_argument("--sml-checkpoint", default=None, help="an SML checkpoint (default: random weights)")
    add_threads_argument(b)


def bench_pipeline_command(args) -> int:
    from visynth.base.config import flag_values
    from visynth.base.errors import InputError
    from visynth.eval.bench_pipeline import (
        BenchConfig,
        default_devices,
        format_report,
        run_bench,
    )

    if args.device not in ("auto", "cpu", "cuda"):
        raise InputError(f"--device must be auto, cpu or cuda, got {args.device!r}")
    config = BenchConfig(**flag_values(BenchConfig, args))  # no --seed: the config's default
    devices = default_devices() if args.device == "auto" else [args.device]
    print(format_report(run_bench(config, devices), config))
    return 0
