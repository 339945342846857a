"""training's subcommands: train, train-mono, infer."""

from __future__ import annotations

import argparse
from pathlib import Path

from visynth.base.cli import add_command
from visynth.base.threads import add_threads_argument

# The --mono grammar (training.mono.spec.ESTIMATORS; written out here so that building the parser imports no torch).
MONO_HELP = (
    "simulated[:SEED][:KEY=VALUE,...] (a stand-in made from ground truth, labelled as such; KEY a "
    "training.mono.simulated.SimulatedErrors field) | midas_small:WEIGHTS | visynth:CKPT (a `visynth train-mono` "
    "network) | precomputed:DIR | hf:FOLDER (default: simulated)"
)


def add_mono_argument(p: argparse.ArgumentParser, note: str = "") -> None:
    """``--mono`` (training.mono.spec.MonoChoice), for every command that runs a monocular network."""
    p.add_argument("--mono", default="simulated", help=MONO_HELP + (f"; {note}" if note else ""))


def add_network_size_argument(p: argparse.ArgumentParser) -> None:
    """``--network-size`` (training.inputs.NetworkSize), for every command that runs a trained SML."""
    p.add_argument(
        "--network-size",
        default="train",
        help="the size the SML runs at: train (the checkpoint's training scale; default) | native | HxW",
    )


def add_runtime_argument(p: argparse.ArgumentParser, what: str = "the SML and a learned --mono network") -> None:
    """``--runtime`` (training.onnx.RUNTIMES), for every command that runs a trained SML or monocular network."""
    p.add_argument(
        "--runtime",
        default="torch",
        help=f"what runs {what}: torch (default) | onnx (ONNX Runtime on the CPU, the network exported as "
        "`visynth export-model` does)",
    )


def register(sub) -> None:
    _add_train(sub)
    _add_train_mono(sub)
    _add_infer(sub)
    _add_export_model(sub)


def _add_train(sub) -> None:
    p = add_command(
        sub,
        "train",
        _run_train,
        help="train the ScaleMapLearner (precompute GA + scaffolding once, then Lightning)",
        description="Precompute the SML inputs into an HDF5 cache (reused while the data settings are unchanged), "
        "then train with PyTorch Lightning: checkpoints, CSV and TensorBoard logs under trainer.out_dir. "
        "See training/configs/*.yaml.",
    )
    _add_config_and_resume_arguments(p, "training config YAML (training/configs/tartanair.yaml ...)")
    p.add_argument(
        "--precompute-only", action="store_true", help="build the cache and stop (do this before a long multi-node run)"
    )
    add_threads_argument(p)


def _add_config_and_resume_arguments(p: argparse.ArgumentParser, config_help: str) -> None:
    """``--config``, ``--resume`` and ``--quiet``, for the commands that train (checked by
    ``_check_config_and_resume``; ``--quiet`` applied by ``_quieted``)."""
    p.add_argument("--config", type=Path, required=True, help=config_help)
    p.add_argument("--resume", type=Path, metavar="CKPT", help="continue a run from one of its checkpoints")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bars, model summary or Lightning tips (warnings and the final summary stay)",
    )


def _quieted(config, quiet: bool):
    """``config`` with its trainer's progress bar (and so the model summary) off under --quiet, and Lightning's
    start-up lines silenced; unchanged otherwise."""
    if not quiet:
        return config
    import dataclasses

    quiet_lightning()
    return dataclasses.replace(config, trainer=dataclasses.replace(config.trainer, progress_bar=False))


def _check_files(*named_paths: tuple[str, Path | None]) -> None:
    """Before the heavy imports, so that a mistyped path fails at once: each given (what, path) is a file."""
    from visynth.base.errors import InputError

    for what, path in named_paths:
        if path is not None and path.is_dir():
            raise InputError(f"{path}: is a folder; expected the {what} (a file)")
        if path is not None and not path.is_file():
            raise InputError(f"{path}: {what} not found")


def _check_config_and_resume(args: argparse.Namespace) -> None:
    _check_files(("config file", args.config), ("checkpoint to resume from", args.resume))


def _print_trained(result, checkpoint_hint: str = "") -> None:
    """What a training run left behind (rank 0 only): its last epoch and step, checkpoints and logs."""
    if not result.is_global_zero:
        return
    print(f"trained to epoch {result.epoch}, step {result.global_step}")
    for path in result.checkpoints:
        print(f"checkpoint: {path}" + (f" ({checkpoint_hint}{path})" if checkpoint_hint else ""))
    if getattr(result, "exported", None) is not None:
        print(f"MiDaS-small weights: {result.exported} (--mono midas_small:{result.exported})")
    if result.log_dir is not None:
        print(f"logs: {result.log_dir}")


def _run_train(args: argparse.Namespace) -> int:
    _check_config_and_resume(args)
    from visynth.training.trainer import load_config, run_training

    config = _quieted(load_config(args.config), args.quiet)
    result = run_training(config, resume=args.resume, precompute_only=args.precompute_only)
    if result is None:
        print("precompute done")
    else:
        _print_trained(result)
    return 0


def _add_train_mono(sub) -> None:
    p = add_command(
        sub,
        "train-mono",
        _run_train_mono,
        help="train the monocular relative-depth network (MidasNet_small, the MiDaS recipe)",
        description="Cache RGB + ground-truth inverse depth of every source once, then train MidasNet_small with the "
        "scale-and-shift-invariant + gradient-matching loss (Lightning): checkpoints, CSV and TensorBoard "
        "logs under trainer.out_dir, and midas_small.pt in the official layout. See "
        "training/configs/mono*.yaml and docs/mono.md.",
    )
    _add_config_and_resume_arguments(p, "train-mono config YAML (training/configs/mono_*.yaml)")
    add_threads_argument(p)


def _run_train_mono(args: argparse.Namespace) -> int:
    _check_config_and_resume(args)
    from visynth.training.mono.config import load_mono_config
    from visynth.training.mono.runner import run_mono_training

    config = _quieted(load_mono_config(args.config), args.quiet)
    _print_trained(run_mono_training(config, resume=args.resume), "--mono visynth:")
    return 0


def _add_infer(sub) -> None:
    p = add_command(
        sub,
        "infer",
        _run_infer,
        help="metric depth for one image: monocular depth, GA, scaffolding, SML",
        description="Writes <stem>_depth.npy (float32 m), <stem>_depth_mm.png (16-bit mm), <stem>_ga_depth.npy, "
        "<stem>_picture.png and <stem>_result.json into --out.",
    )
    p.add_argument("--checkpoint", type=Path, required=True, help="an SML checkpoint (visynth or official VI-Depth)")
    p.add_argument("--image", type=Path, required=True, help="the RGB image")
    p.add_argument("--sparse", type=Path, required=True, help="sparse depth: VOID 16-bit PNG (metres x 256) or .npy")
    p.add_argument("--validity", type=Path, help="VOID validity map PNG (default: every non-zero sparse pixel)")
    add_mono_argument(p, "the stand-in needs --gt-depth")
    p.add_argument("--gt-depth", type=Path, help="ground-truth depth (.npy metres or VOID PNG), for --mono simulated")
    p.add_argument(
        "--instances",
        type=Path,
        help="instance ids (.npy) for --mono simulated (default: the seg_left/ file when the image is a "
        "frame of a visynth sequence)",
    )
    p.add_argument("--intrinsics", help="fx,fy,cx,cy or a 3x3 K.txt: also write a coloured point cloud (.ply)")
    p.add_argument("--norm", help="GA_MEAN,GA_STD,SCAFFOLD_MEAN,SCAFFOLD_STD for checkpoints without statistics")
    p.add_argument("--valid-range", help="MIN,MAX metres for sparse points (default: the checkpoint's)")
    add_network_size_argument(p)
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument(
        "--temporal-ga",
        default=None,
        metavar="none|filter[:TAU_S]|kalman[:Q]",
        help="causal temporal GA (training.temporal), carried from call to call in --ga-state",
    )
    p.add_argument("--ga-state", type=Path, help="JSON file of the temporal GA's state: read if present, then written")
    p.add_argument(
        "--time", type=float, help="the image's time in seconds for --temporal-ga (a sequence's frame: its own)"
    )
    add_runtime_argument(p)
    add_threads_argument(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")


def _run_infer(args: argparse.Namespace) -> int:
    _check_files(
        ("checkpoint", args.checkpoint),
        ("image", args.image),
        ("sparse depth", args.sparse),
        ("validity map", args.validity),
        ("ground-truth depth", args.gt_depth),
        ("instance ids", args.instances),
    )
    from visynth.base.config import flag_values
    from visynth.training.infer import infer

    result = infer(args.checkpoint, args.image, args.sparse, args.out, **flag_values(infer, args))
    s = result.summary
    print(f"monocular depth: {s['mono']}")
    print(s["network"]["note"])
    if s["degenerate"]:
        print(f"warning: only {s['sparse_points']} valid sparse points; GA and scaffolding fell back to the identity")
    if s["png_saturated_pixels"]:
        print(
            f"warning: {s['png_saturated_pixels']} pixels beyond 65.535 m saturate the 16-bit mm PNG "
            "(the .npy is exact)"
        )
    for path in (
        result.depth_npy,
        result.depth_png,
        result.ga_npy,
        result.picture,
        result.points_ply,
        result.result_json,
    ):
        if path is not None:
            print(f"wrote {path}")
    return 0


def quiet_lightning() -> None:
    """--quiet: Lightning's start-up lines (GPU/TPU availability, tips) are INFO logs; only warnings remain. The
    model summary is off whenever the progress bar is (training.trainer.build_trainer). One warning goes too:
    torch deprecates ``LeafSpec()``, which Lightning's own ``_pytree`` still calls when it flattens the loaders
    (nothing a user can change); every other warning stays."""
    import logging
    import warnings

    import lightning.pytorch  # noqa: F401  (its import sets its logger to INFO: set the level after it)

    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logging.getLogger(name).setLevel(logging.WARNING)
    warnings.filterwarnings(
        "ignore",
        message=r"`isinstance\(treespec, LeafSpec\)` is deprecated",
        category=FutureWarning,
        module=r"lightning\.pytorch\.utilities\._pytree$",
    )


def _add_export_model(sub) -> None:
    from visynth.training.onnx import OPSET

    p = add_command(
        sub,
        "export-model",
        _run_export_model,
        help="write an SML checkpoint or train-mono network as ONNX (dynamic height and width)",
        description=f"Export the network of CKPT to ONNX (opset {OPSET}, batch, height and width dynamic; height "
        "and width multiples of 32) with the checkpoint's settings in its metadata, and check that ONNX Runtime "
        "gives torch's outputs to 1e-4 relative. See docs/training.md#onnx.",
    )
    p.add_argument("checkpoint", type=Path, metavar="CKPT", help="an SML checkpoint, or a `visynth train-mono` one")
    p.add_argument("--out", type=Path, required=True, help="the .onnx file to write")
    p.add_argument("--opset", type=int, default=OPSET, help=f"ONNX opset (default {OPSET})")
    add_threads_argument(p)


def _run_export_model(args: argparse.Namespace) -> int:
    _check_files(("checkpoint", args.checkpoint))
    from visynth.training.onnx import export_model

    result = export_model(args.checkpoint, args.out, opset=args.opset)
    print(f"wrote {result.path} ({result.kind}, opset {result.opset}, inputs {', '.join(result.inputs)})")
    print(
        f"  ONNX Runtime vs torch at {result.check_size[0]}x{result.check_size[1]}: "
        f"max relative error {result.max_rel_error:.2e}"
    )
    return 0
