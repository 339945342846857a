"""Metric depth for one image with a trained SML: monocular depth -> GA -> scaffolding -> SML (`visynth infer`).

Outputs in ``--out`` (named after the image):

    <stem>_depth.npy        float32 metres (SML), the image's size
    <stem>_depth_mm.png     16-bit PNG, millimetres (0 = none; values above 65.535 m saturate and are counted)
    <stem>_ga_depth.npy     float32 metres after global alignment only (the baseline)
    <stem>_picture.png      RGB | sparse points | GA depth | SML depth, with colour bars in metres
    <stem>_points.ply       coloured 3-D points of the SML depth (only with --intrinsics)
    <stem>_result.json      what was run: checkpoint, monocular estimator (labelled when a stand-in), GA fit,
                            degenerate-frame flags, normalisation statistics, ranges, intrinsics

The sparse input is a VOID-encoded depth PNG (sim.formats.void); the validity map is optional (default: every
non-zero sparse pixel). The SML runs through training.inputs.SmlPredictor, the path `visynth eval` uses: inputs
built as in training, at the checkpoint's training scale by default (``--network-size``), the output resized back
(bicubic) as the reference does. The simulated stand-in gets the frame's instance ids, as in eval: from
``--instances`` (a .npy of ids), or found beside an image inside a visynth sequence (seg_left/).
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visynth.base.devices import torch_device
from visynth.base.errors import InputError
from visynth.base.io import atomic_path, atomic_write, claim_output
from visynth.sim.formats.depth import check_depth_finite
from visynth.sim.formats.void import read_depth_png, read_validity_png
from visynth.sim.sequence.codec import write_npy, write_png
from visynth.sim.sequence.layout import META, seg_path
from visynth.sim.sequence.reader import load_sequence
from visynth.training import align
from visynth.training.data import depth_range
from visynth.training.datasets import intrinsics_matrix, read_rgb_image
from visynth.training.datasets.void import read_intrinsics
from visynth.training.inputs import NetworkSize, NormStats, SmlPredictor, align_and_scaffold
from visynth.training.mono.coherent import FrameView
from visynth.training.mono.spec import MonoChoice
from visynth.training.onnx import check_runtime
from visynth.training.sources import frame_name, mono_name, sequence_key
from visynth.training.temporal import TemporalGA

MM_PER_M = 1000.0
PNG_MAX_MM = np.iinfo(np.uint16).max


@dataclass(frozen=True)
class InferResult:
    depth_npy: Path
    depth_png: Path
    ga_npy: Path
    picture: Path
    result_json: Path
    points_ply: Path | None
    summary: dict


def parse_intrinsics(text: str | None) -> np.ndarray | None:
    """'fx,fy,cx,cy' or a 3x3 numpy text file (VOID's K.txt) -> K."""
    if text is None:
        return None

    path = Path(text)
    if path.is_file():
        return read_intrinsics(path)
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 4 or min(values[:2]) <= 0:
        raise InputError(f"--intrinsics {text!r}: expected fx,fy,cx,cy (pixels, fx and fy > 0) or a 3x3 K.txt file")
    return intrinsics_matrix(*values)


def read_depth_file(path: str | os.PathLike, what: str) -> np.ndarray:
    """Metric depth from a .npy (metres) or a VOID 16-bit PNG (metres x 256)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: {what} file not found")
    if path.suffix.lower() == ".png":
        depth = read_depth_png(path)
    elif path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as error:
            raise InputError(f"{path}: not a readable .npy array ({error})") from None
        if depth.ndim != 2 or depth.dtype.kind != "f":
            raise InputError(f"{path}: expected an H x W float array of metres, got {depth.dtype} {depth.shape}")
    else:
        raise InputError(f"{path}: {what} must be a .npy (metres) or a VOID 16-bit .png")
    return check_depth_finite(np.asarray(depth, np.float32), str(path))


def sequence_frame(image: Path) -> tuple[Path, int] | None:
    """(sequence folder, frame index) when ``image`` is a frame of a visynth sequence (image_left/NNNNNN_left.png
    beside the sequence's meta.json), else None."""
    import re

    found = re.fullmatch(r"(\d+)_left", image.stem)
    if found and image.parent.name == "image_left" and (image.parent.parent / META).is_file():
        return image.parent.parent, int(found.group(1))
    return None


def mono_frame_name(image: Path) -> str:
    """The name the monocular estimator gets (the stand-in seeds its errors by it): for a sequence's frame the
    name eval and training give that frame (training.sources), so the stand-in errs alike in all three."""
    frame = sequence_frame(image)
    if frame is None:
        return image.stem
    seq, index = frame
    return mono_name(frame_name(sequence_key(seq, seq.parent), index))


def frame_view(image: Path):
    """The stand-in's view of a visynth sequence's frame (training.mono.coherent.FrameView: the sequence's key as
    eval and training name it, the frame's time, pose and K), so its errors are the world-anchored ones eval
    and training see; None for any other image."""
    frame = sequence_frame(image)
    if frame is None:
        return None
    folder, index = frame
    seq = load_sequence(folder)
    if not 0 <= index < len(seq):
        raise InputError(f"{image}: frame {index} is not in {folder} ({len(seq)} frames)")
    return FrameView(sequence_key(folder, folder.parent), float(seq.times[index]), np.asarray(seq.poses[index]), seq.K)


def _online_ga(temporal_ga, ga_state, time_s, image: Path):
    """(filter, sequence, time, state file) for ``--temporal-ga`` with ``--ga-state``, the filter loaded from the
    file when it exists; None for per-frame GA. A sequence's frame brings its sequence and time; any other
    image needs ``--time`` (and belongs to the state file's sequence)."""
    ga = TemporalGA.parse(temporal_ga)
    if ga.needs_frame:
        raise InputError(
            f"--temporal-ga {ga.text}: the window carries a sequence's points by its VIO poses; run it with "
            "`visynth eval --temporal-ga` (infer takes filter or kalman)"
        )
    if not ga.enabled:
        if ga_state is not None:
            raise InputError("--ga-state carries temporal GA from call to call: give --temporal-ga too")
        return None
    if ga_state is None:
        raise InputError(
            "--temporal-ga in infer needs --ga-state FILE.json: the filter's state, read before and written after "
            "each image, so a sequence's frames run online one call at a time"
        )
    state_path = Path(ga_state)
    ga_filter = ga.make()
    state = None
    if state_path.is_file():
        try:
            state = json.loads(state_path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise InputError(f"{state_path}: unreadable temporal GA state ({error})") from None
        if not isinstance(state, dict) or state.get("temporal_ga", {}).get("text") != ga.text:
            raise InputError(f"{state_path}: a state of another temporal GA setting (this call: {ga.text})")
        ga_filter.load_state(state, str(state_path))
    view = frame_view(image)
    if view is not None:
        sequence, frame_time = view.sequence, view.time_s if time_s is None else float(time_s)
    else:
        if time_s is None:
            raise InputError(f"{image}: not a visynth sequence's frame; with --temporal-ga give its --time in seconds")
        sequence, frame_time = (state or {}).get("sequence") or "images", float(time_s)
    return ga_filter, sequence, frame_time, state_path


def read_instances(path: str | os.PathLike | None, image: Path) -> tuple[np.ndarray | None, Path | None]:
    """Instance ids for the stand-in: ``path`` (a .npy of integer ids), else the seg_left/ file of a visynth
    sequence frame the image belongs to, else none."""
    if path is None:
        frame = sequence_frame(image)
        if frame is None:
            return None, None
        path = seg_path(*frame)
        if not path.is_file():
            return None, None
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: instance ids file not found")
    try:
        ids = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as error:
        raise InputError(f"{path}: not a readable .npy array of instance ids ({error})") from None
    if ids.ndim != 2 or ids.dtype.kind not in "iu":
        raise InputError(f"{path}: expected an H x W integer array of instance ids, got {ids.dtype} {ids.shape}")
    return ids, path


def _default_valid_range(model_range: tuple[float, float]) -> align.DepthRange:
    if tuple(model_range) == (align.VOID_PREDICTION_RANGE.min_depth, align.VOID_PREDICTION_RANGE.max_depth):
        return align.VOID_VALID_RANGE
    near, far = model_range
    return align.DepthRange(max(0.2, near), min(align.TARTANAIR_VALID_RANGE.max_depth, far))


def _colour_limits(*maps: np.ndarray) -> tuple[float, float]:
    values = np.concatenate([m[np.isfinite(m) & (m > 0)].ravel() for m in maps])
    lo, hi = np.percentile(values, [1, 99]) if values.size else (0.0, 1.0)
    return float(lo), float(max(hi, lo + 1e-6))


def write_picture(path: Path, rgb, sparse_depth, sparse_valid, ga_depth, sml_depth, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = _colour_limits(ga_depth, sml_depth, sparse_depth[sparse_valid])
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.9), constrained_layout=True)
    axes[0].imshow(rgb)
    axes[0].set_title("RGB")
    axes[1].imshow(rgb.mean(axis=2), cmap="gray", alpha=0.35, vmin=0, vmax=255)
    rows, cols = np.nonzero(sparse_valid)
    points = axes[1].scatter(cols, rows, c=sparse_depth[rows, cols], cmap="turbo", vmin=lo, vmax=hi, s=6)
    axes[1].set_xlim(-0.5, rgb.shape[1] - 0.5)
    axes[1].set_ylim(rgb.shape[0] - 0.5, -0.5)
    axes[1].set_title(f"sparse depth ({rows.size} points)")
    fig.colorbar(points, ax=axes[1], label="m", shrink=0.85)
    for ax, depth, name in ((axes[2], ga_depth, "GA depth"), (axes[3], sml_depth, "SML depth")):
        shown = ax.imshow(depth, cmap="turbo", vmin=lo, vmax=hi)
        ax.set_title(name)
        fig.colorbar(shown, ax=ax, label="m", shrink=0.85)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title, fontsize=9)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def write_ply(path: Path, depth_m: np.ndarray, rgb: np.ndarray, K: np.ndarray) -> int:
    """Back-project every pixel with depth into camera coordinates (OpenCV axes, metres); binary PLY with colour."""
    rows, cols = np.nonzero(depth_m > 0)
    z = depth_m[rows, cols].astype(np.float32)
    x = (cols - K[0, 2]) / K[0, 0] * z
    y = (rows - K[1, 2]) / K[1, 1] * z
    vertex = np.empty(
        z.size, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    )
    vertex["x"], vertex["y"], vertex["z"] = x, y, z
    colour = rgb[rows, cols]
    vertex["red"], vertex["green"], vertex["blue"] = colour[:, 0], colour[:, 1], colour[:, 2]
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {z.size}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    atomic_write(path, header.encode("ascii") + vertex.tobytes())
    return int(z.size)


def infer(
    checkpoint: str | os.PathLike,
    image: str | os.PathLike,
    sparse: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    validity: str | os.PathLike | None = None,
    mono: str = "simulated",
    gt_depth: str | os.PathLike | None = None,
    instances: str | os.PathLike | None = None,
    intrinsics: str | None = None,
    norm: str | None = None,
    valid_range: str | None = None,
    network_size: str | None = None,
    device: str = "cpu",
    runtime: str = "torch",
    temporal_ga: str | None = None,
    ga_state: str | os.PathLike | None = None,
    time: float | None = None,
) -> InferResult:
    checkpoint, image, sparse = Path(checkpoint), Path(image), Path(sparse)
    device = torch_device(device)
    out = claim_output(out_dir, "--out")
    choice = MonoChoice.parse(mono)
    online = _online_ga(temporal_ga, ga_state, time, image)
    if choice.name == "simulated" and gt_depth is None:
        raise InputError(
            "--mono simulated is a stand-in made from ground truth: give the frame's depth with --gt-depth"
        )
    norm_stats = NormStats.parse(norm) if norm is not None else None
    size = NetworkSize.parse(network_size)
    check_runtime(runtime, device)
    K = parse_intrinsics(intrinsics)
    if valid_range is not None:
        depth_range(valid_range.split(","), "--valid-range")
    rgb = read_rgb_image(image)
    sparse_depth = read_depth_file(sparse, "sparse depth")
    sparse_valid = read_validity_png(validity) if validity is not None else sparse_depth > 0
    gt = read_depth_file(gt_depth, "ground-truth depth") if gt_depth is not None else None
    ids, ids_path = read_instances(instances, image)
    for name, path, array in (
        ("sparse depth", sparse, sparse_depth),
        ("validity map", validity, sparse_valid),
        ("ground-truth depth", gt_depth, gt),
        ("instance ids", ids_path, ids),
    ):
        if array is not None and array.shape != rgb.shape[:2]:
            raise InputError(
                f"{path}: the {name} is {array.shape[1]}x{array.shape[0]}, the image {image} is "
                f"{rgb.shape[1]}x{rgb.shape[0]}; they must have the same size"
            )
    # The network last: every file and setting above is checked before the checkpoint is loaded.
    predictor = SmlPredictor(checkpoint, device=device, norm=norm_stats, network_size=size, runtime=runtime)
    if predictor.needs_previous:
        raise InputError(predictor.previous_scale_message("; `visynth infer` runs one image"))
    prediction = predictor.prediction_range
    if valid_range is not None:
        valid = depth_range(valid_range.split(","), "--valid-range")
    elif predictor.trained_with.get("valid_range"):
        valid = depth_range(predictor.trained_with["valid_range"], f"{checkpoint}: hyper_parameters.data.valid_range")
    else:
        valid = _default_valid_range((prediction.min_depth, prediction.max_depth))
    estimator = choice.build(device, runtime)
    extra = {}
    if getattr(estimator, "wants_view", False):
        view = frame_view(image)
        if view is not None:
            extra["view"] = view
    mono_inv = estimator.predict(rgb, name=mono_frame_name(image), depth=gt, instances=ids, **extra)
    fit_filter = None
    if online is not None:
        ga_filter, sequence, time_s, state_path = online
        fit_filter = functools.partial(ga_filter.update, sequence, time_s)
    aligned = align_and_scaffold(mono_inv, sparse_depth, sparse_valid, valid, prediction, fit_filter)
    if online is not None:
        state = {"temporal_ga": TemporalGA.parse(temporal_ga).to_dict(), **ga_filter.state_dict()}
        atomic_write(state_path, json.dumps(state) + "\n")
    sml_inv, _ = predictor.predict(aligned, rgb)
    sml_depth = (1.0 / sml_inv).astype(np.float32)
    ga_depth = (1.0 / aligned.ga_inv).astype(np.float32)

    stem = image.stem
    paths = {
        k: out / f"{stem}_{k}" for k in ("depth.npy", "depth_mm.png", "ga_depth.npy", "picture.png", "result.json")
    }
    millimetres = np.rint(sml_depth.astype(np.float64) * MM_PER_M)
    saturated = int(np.sum(millimetres > PNG_MAX_MM))
    write_npy(paths["depth.npy"], sml_depth)
    write_png(paths["depth_mm.png"], np.clip(millimetres, 0, PNG_MAX_MM).astype(np.uint16))
    write_npy(paths["ga_depth.npy"], ga_depth)
    title = f"{image.name} | SML {checkpoint.name} | monocular depth: {estimator.label}"
    if aligned.degenerate:
        title += f" | DEGENERATE: {aligned.n_points} sparse points, GA and scaffold are the identity"
    write_picture(paths["picture.png"], rgb, sparse_depth, aligned.sparse_valid, ga_depth, sml_depth, title)
    ply = None
    if K is not None:
        ply = out / f"{stem}_points.ply"
        write_ply(ply, sml_depth, rgb, K)
    summary = {
        "image": str(image),
        "sparse": str(sparse),
        "validity": str(validity) if validity else None,
        "checkpoint": str(checkpoint),
        "mono": estimator.label,
        "mono_is_stand_in": bool(estimator.is_stand_in),
        "instances": str(ids_path) if ids_path is not None else None,
        "sparse_points": aligned.n_points,
        "degenerate": aligned.degenerate,
        "ga": {
            "scale": float(aligned.ga.scale),
            "shift": float(aligned.ga.shift),
            "status": align.AlignStatus(int(aligned.ga.status)).name,
        },
        "scaffold_status": aligned.scaffold_status.name,
        "temporal_ga": TemporalGA.parse(temporal_ga).to_dict()
        | ({"state_file": str(online[3]), "sequence": online[1], "time_s": online[2]} if online else {}),
        "normalization": predictor.stats.to_dict(),
        "network": {**predictor.scale_record(), "note": predictor.scale_note()},
        # The outputs are at the sensor's size: the SML's prediction is upsampled back to it.
        "sensor_size": [int(v) for v in aligned.ga_inv.shape[:2]],
        "valid_range_m": [valid.min_depth, valid.max_depth],
        "prediction_range_m": [prediction.min_depth, prediction.max_depth],
        "png_saturated_pixels": saturated,
        "intrinsics": K.tolist() if K is not None else None,
        "depth_m": {
            "min": float(sml_depth.min()),
            "median": float(np.median(sml_depth)),
            "max": float(sml_depth.max()),
        },
    }
    atomic_write(paths["result.json"], json.dumps(summary, indent=1) + "\n")
    return InferResult(
        paths["depth.npy"],
        paths["depth_mm.png"],
        paths["ga_depth.npy"],
        paths["picture.png"],
        paths["result.json"],
        ply,
        summary,
    )
