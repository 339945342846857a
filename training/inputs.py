"""Model inputs: one frame's relative inverse depth + sparse metric depth -> everything the SML eats, and the SML's
prediction back at the frame's size. Training's precompute and Dataset, `visynth infer`, `visynth eval` and the
studies all build their inputs here, so a model is scored exactly as it was trained.

    align_and_scaffold   GA (training.align) and scale-map scaffolding (training.scaffold) at the frame's size
    NormStats            per-dataset mean / std of GA inverse depth and of the [0, 1]-rescaled scaffolding
    normalized_inputs    the C x H x W network input (the channels of a training.sml.InputSpec)
    resize_*, cover_size how maps, masks and sparse points change size (sparse points are moved, never blended)
    NetworkSize          the scale the network runs at: the checkpoint's training scale (default), native, or HxW
    SmlPredictor         a checkpoint + its statistics: one frame in, metric inverse depth and scales out

Scale agreement: training resizes each cached frame, keeping its aspect, to the smallest size that covers
``data.train_size`` and crops it; so a network trained at 96x128 on 192x256 frames learned features of
half-resolution images. ``NetworkSize("train")`` runs a frame at that same scale (the whole frame, resized to
cover the recorded train size, rounded to multiples of 32), rather than at the frame's native size.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from visynth.base.checks import parse_size
from visynth.base.errors import InputError
from visynth.training.align import (
    MIN_POINTS,
    DepthRange,
    GlobalAlignment,
    apply_scale_shift,
    fit_global_alignment,
    global_align,
    sparse_inverse_depth,
)
from visynth.training.data import RobustConfig, image_size
from visynth.training.onnx import OnnxSml, check_runtime
from visynth.training.scaffold import (
    ScaffoldOptions,
    ScaffoldStatus,
    interpolate_knots,
    knots_from_maps,
    reach_beyond_hull,
    robust_knots,
    scaffold_result,
)
from visynth.training.sml import (
    STRIDE,
    InputSpec,
    fold_batch_norm,
    model_from_checkpoint,
    read_checkpoint,
    stack_inputs,
)

RGB_CHANNELS = frozenset({"gradients", "grayscale", "rgb"})  # input channels made from the image


# ------------------------------------------------------------------------------------------- per-frame inputs


@dataclass(frozen=True)
class AlignedInputs:
    """GA and scaffolding of one frame, at the frame's own size."""

    ga_inv: np.ndarray  # clamped globally aligned inverse depth, float32
    scaffold: np.ndarray  # scale map, float32 (1 outside the hull; all ones when degenerate)
    sparse_inv: np.ndarray  # float32, 0 where invalid
    sparse_valid: np.ndarray  # bool
    ga: GlobalAlignment
    scaffold_status: ScaffoldStatus

    @property
    def n_points(self) -> int:
        return int(self.ga.n_points)

    @property
    def degenerate(self) -> bool:
        """Fewer than MIN_POINTS valid sparse points: GA and scaffold are the identity."""
        return self.n_points < MIN_POINTS


def align_and_scaffold(
    mono_inv: np.ndarray,
    sparse_depth_m: np.ndarray,
    sparse_valid: np.ndarray | None,
    valid_range: DepthRange,
    prediction_range: DepthRange,
    fit_filter=None,
) -> AlignedInputs:
    """Relative inverse depth + sparse metric depth -> GA inverse depth and scale-map scaffolding.

    ``fit_filter(fit, z, v, pixels=...)`` (the frame's own GlobalAlignment, its valid points' relative and sparse
    inverse depths and their flat pixel indices -> a GlobalAlignment), when given, replaces the frame's own fit
    before it is applied: temporal GA (training.temporal) passes its online filter here."""
    mono_inv = np.asarray(mono_inv, np.float32)
    if mono_inv.shape != np.shape(sparse_depth_m):
        raise InputError(
            f"monocular depth is {mono_inv.shape}, sparse depth is {np.shape(sparse_depth_m)}; they must match"
        )
    sparse_inv, valid = sparse_inverse_depth(sparse_depth_m, sparse_valid, valid_range)
    if fit_filter is None:
        ga_inv, fit = global_align(mono_inv, sparse_inv, valid, prediction_range)
    else:
        fit = fit_filter(
            fit_global_alignment(mono_inv, sparse_inv, valid),
            mono_inv[valid],
            sparse_inv[valid],
            pixels=np.flatnonzero(valid),
        )
        ga_inv = apply_scale_shift(mono_inv, fit.scale, fit.shift, prediction_range)
    scaffolded = scaffold_result(ga_inv, sparse_inv, valid)
    return AlignedInputs(ga_inv.astype(np.float32), scaffolded.scale_map, sparse_inv, valid, fit, scaffolded.status)


def target_inverse_depth(depth_m: np.ndarray, valid_range: DepthRange) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth metres -> (inverse depth, 0 outside the valid range; validity). The one target of `train`,
    `train-mono` and `eval-mono`."""
    depth = np.asarray(depth_m)
    valid = (depth > valid_range.min_depth) & (depth < valid_range.max_depth)
    return inverse_of_valid(depth, valid), valid


def inverse_of_valid(depth_m: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """1 / depth (float32) where ``valid``, 0 elsewhere."""
    depth = np.asarray(depth_m)
    inverse = np.zeros(depth.shape, np.float32)
    inverse[valid] = 1.0 / depth[valid]
    return inverse


def sml_scaffold(
    scaffold: np.ndarray,
    ga_inv: np.ndarray,
    sparse_inv: np.ndarray,
    sparse_valid: np.ndarray,
    options: ScaffoldOptions,
) -> np.ndarray:
    """The scaffolding as the SML sees it: the paper's map ``scaffold``, interpolated again from robust knots when
    ``options.neighbours`` > 1 (training.scaffold.robust_knots), with each anchor's scale reaching
    ``options.reach`` image widths beyond the hull (reach_beyond_hull). The one place training (training.cache)
    and prediction (SmlPredictor) build it."""
    if options.paper:
        return scaffold
    knots = knots_from_maps(ga_inv, sparse_inv, sparse_valid)
    if options.neighbours > 1:
        knots = robust_knots(knots, options.neighbours)
        result = interpolate_knots(knots, scaffold.shape)
        if result.fallback:  # too few or collinear knots: the paper's map is all ones, and so is this one
            return scaffold
        scaffold = result.scale_map
    return reach_beyond_hull(scaffold, knots, options.reach)


def unit_range(scale_map: np.ndarray) -> np.ndarray:
    """Rescale a map to [0, 1] by its own min and max (the reference's normalize_unit_range); a constant map
    (e.g. an identity scaffold) gives zeros."""
    scale_map = np.asarray(scale_map, np.float32)
    lo, hi = float(scale_map.min()), float(scale_map.max())
    if not hi - lo > 1e-12 * max(1.0, abs(hi)):
        return np.zeros_like(scale_map)
    return ((scale_map - lo) / (hi - lo)).astype(np.float32)


@dataclass(frozen=True)
class NormStats:
    """Per-dataset mean / std of GA inverse depth and of the [0, 1]-rescaled scaffolding (training split)."""

    ga_mean: float
    ga_std: float
    scaffold_mean: float
    scaffold_std: float

    def __post_init__(self) -> None:
        values = dataclasses.asdict(self)
        if not all(np.isfinite(v) for v in values.values()) or self.ga_std <= 0 or self.scaffold_std <= 0:
            raise InputError(f"normalisation statistics must be finite with std > 0, got {values}")

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "NormStats":
        try:
            return cls(**{f.name: float(d[f.name]) for f in dataclasses.fields(cls)})
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{where}: expected normalisation statistics {[f.name for f in dataclasses.fields(cls)]}, got {d!r}"
            ) from None

    @classmethod
    def parse(cls, text: str) -> "NormStats":
        """'ga_mean,ga_std,scaffold_mean,scaffold_std'."""
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if len(values) != 4:
            raise InputError(f"--norm {text!r}: expected four numbers GA_MEAN,GA_STD,SCAFFOLD_MEAN,SCAFFOLD_STD")
        return cls(*values)


def normalized_inputs(
    spec: InputSpec, stats: NormStats, ga_inv: np.ndarray, scaffold_unit: np.ndarray, **images
) -> np.ndarray:
    """The SML's C x H x W input: GA depth and the [0, 1]-rescaled scaffolding standardised with ``stats``, then
    the other named channels, made from ``images`` (rgb=, sparse_valid=; training.sml.stack_inputs). Training and
    inference both build their inputs here."""
    ga_n = (np.asarray(ga_inv, np.float32) - np.float32(stats.ga_mean)) / np.float32(stats.ga_std)
    sc_n = (np.asarray(scaffold_unit, np.float32) - np.float32(stats.scaffold_mean)) / np.float32(stats.scaffold_std)
    return stack_inputs(spec, ga_n, sc_n, **images)


# ------------------------------------------------------------------------------------------- resizing


def resize_linear(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bilinear (pixel-centre aligned) resize of a dense map or image to (H, W)."""
    height, width = size
    if image.shape[:2] == (height, width):
        return image
    interpolation = cv2.INTER_AREA if image.shape[0] > height and image.dtype == np.uint8 else cv2.INTER_LINEAR
    return cv2.resize(image, (width, height), interpolation=interpolation)


def resize_nearest(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resize (pixel centres) for ground truth and masks: no value is ever mixed."""
    height, width = size
    if image.shape[:2] == (height, width):
        return image
    source = image.view(np.uint8) if image.dtype == bool else image
    out = cv2.resize(source, (width, height), interpolation=cv2.INTER_NEAREST_EXACT)
    return out.view(bool) if image.dtype == bool else out


def resize_sparse(
    values: np.ndarray, valid: np.ndarray, size: tuple[int, int], *, inverse: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Move each sparse point to the pixel of the resized grid its centre falls in (never interpolated, so no
    point is lost to blending and none is invented). When several points land in one pixel (shrinking), the
    nearer one wins, as a depth sensor's z-buffer would: the larger value when ``values`` is inverse depth
    (``inverse``, the SML's inputs), the smaller when it is depth in metres."""
    height, width = size
    if values.shape == (height, width):
        return values, valid
    rows, cols = np.nonzero(valid)
    new_rows = np.minimum(((rows + 0.5) * height / values.shape[0]).astype(np.int64), height - 1)
    new_cols = np.minimum(((cols + 0.5) * width / values.shape[1]).astype(np.int64), width - 1)
    kept = values[rows, cols]
    target = new_rows * width + new_cols
    # Sort by target pixel, nearest first within a pixel; np.unique's first index per pixel is then the winner
    # (fancy assignment with repeated indices has no defined order).
    order = np.lexsort((-kept if inverse else kept, target))
    pixels, first = np.unique(target[order], return_index=True)
    winners = order[first]
    out = np.zeros((height, width), values.dtype)
    out_valid = np.zeros((height, width), bool)
    out.flat[pixels] = kept[winners]
    out_valid.flat[pixels] = True
    return out, out_valid


def scale_intrinsics(K: np.ndarray, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    sy, sx = to_size[0] / from_size[0], to_size[1] / from_size[1]
    K = np.array(K, np.float64)
    K[0, 0] *= sx
    K[1, 1] *= sy
    K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5  # pixel centres at integer coordinates
    K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return K


def cover_size(size: tuple[int, int], target: tuple[int, int]) -> tuple[int, int]:
    """The smallest aspect-keeping size (H, W) that covers ``target`` (resize, then crop)."""
    scale = max(target[0] / size[0], target[1] / size[1])
    return max(target[0], int(round(size[0] * scale))), max(target[1], int(round(size[1] * scale)))


def network_size(height: int, width: int) -> tuple[int, int]:
    """A size rounded to the nearest multiples of the SML's stride (at least one stride)."""
    return max(STRIDE, int(round(height / STRIDE)) * STRIDE), max(STRIDE, int(round(width / STRIDE)) * STRIDE)


# ------------------------------------------------------------------------------------------- SML prediction


@dataclass(frozen=True)
class NetworkSize:
    """The size a whole frame is resized to before the SML runs (``--network-size``).

    train    the checkpoint's training scale: the frame resized to cover its recorded ``data.train_size`` (as the
             training crops were cut), rounded to multiples of 32; a checkpoint without a record runs native
    native   the frame's own size rounded to multiples of 32
    HxW      a fixed size, multiples of 32 (e.g. 288x384)
    """

    mode: str = "train"
    size: tuple[int, int] | None = None

    @classmethod
    def parse(cls, text: str | None) -> "NetworkSize":
        text = "train" if text is None else str(text).strip().lower()
        if text in ("train", "native"):
            return cls(text)
        try:
            return cls("fixed", parse_size(text, "--network-size", multiple=STRIDE))
        except InputError as e:
            raise InputError(f"{e}; or train, or native") from None

    def __str__(self) -> str:
        return f"{self.size[0]}x{self.size[1]}" if self.mode == "fixed" else self.mode

    def resolve(self, frame: tuple[int, int], train_size: tuple[int, int] | None) -> tuple[int, int]:
        if self.mode == "fixed":
            return self.size
        if self.mode == "train" and train_size is not None:
            return network_size(*cover_size(frame, train_size))
        return network_size(*frame)


def inference_network(model):
    """The network as the prediction path runs it: BatchNorm folded into the convolutions and channels-last
    memory (oneDNN's fast convolution path on the CPU; cuDNN's on NVIDIA GPUs). Same outputs up to float rounding;
    bench/sml.py times it beside VI-Depth's released forward."""
    return fold_batch_norm(model).to(memory_format=torch.channels_last)


def _train_size(data: dict, where: str) -> tuple[int, int] | None:
    value = data.get("train_size")
    return None if value is None else image_size(value, f"{where}: hyper_parameters.data.train_size")


class ScaffoldPredictor:
    """Stands where ``SmlPredictor`` stands, with no network: GA inverse depth x the scaffolding an SML with
    ``options`` (training.scaffold.ScaffoldOptions) eats, which is what a ``scale_base: scaffolding`` SML returns
    before any training (scripts/scaffold_only.py, scripts/error_budget.py)."""

    needs_previous = False  # eats no previous frame's scale map (training.previous_scale)

    def __init__(self, options: ScaffoldOptions) -> None:
        self.options = options

    def predict(self, aligned: AlignedInputs, rgb, previous_scale=None) -> tuple[np.ndarray, np.ndarray]:
        scales = sml_scaffold(aligned.scaffold, aligned.ga_inv, aligned.sparse_inv, aligned.sparse_valid, self.options)
        return aligned.ga_inv * scales, scales


class SmlPredictor:
    """A trained SML with its normalisation statistics and training scale: the one path from a frame's GA depth
    and scaffolding to the SML's metric inverse depth and scales (training.infer, eval.run and the studies).

    ``model`` is the checkpoint's network; ``network`` the copy that runs (training.inputs.inference_network).
    The frame's maps are resized to ``network_size`` (sparse points moved to their new pixel), stacked by
    ``normalized_inputs`` as in training, run, and brought back to the frame's size: depth bicubic (as VI-Depth
    does) then clamped to the prediction range again, since bicubic interpolation can overshoot; scales bilinear.
    ``prediction_range`` None: the checkpoint's own depth range. ``norm`` overrides the stored statistics.
    ``runtime`` "onnx": the network runs on ONNX Runtime (training.onnx.OnnxSml, exported from ``model``).
    """

    def __init__(
        self,
        checkpoint: str | Path,
        *,
        prediction_range: DepthRange | None = None,
        device: str = "cpu",
        norm: NormStats | None = None,
        network_size: NetworkSize | None = None,
        runtime: str = "torch",
    ) -> None:
        self.runtime = check_runtime(runtime, device)
        path = Path(checkpoint)
        checkpoint = read_checkpoint(path)  # once: a training checkpoint holds the optimiser state too
        hyper = checkpoint.get("hyper_parameters") or {}
        hyper = hyper if isinstance(hyper, dict) else {}
        depth_range = None if prediction_range is None else (prediction_range.min_depth, prediction_range.max_depth)
        self.model = model_from_checkpoint(checkpoint, path, depth_range=depth_range).to(device).eval()
        del checkpoint
        if self.runtime == "onnx":
            self.network = OnnxSml(self.model)
        else:
            self.network = inference_network(self.model)
        if self.model.inputs is None:
            raise InputError(
                f"{path}: the checkpoint's {self.model.in_channels} input channels are not named; "
                "only ga_depth,scaffolding (2 channels) can be assumed"
            )
        self.inputs: InputSpec = self.model.inputs
        stored = hyper.get("normalization")
        if norm is not None:
            self.stats, self.stats_source = norm, "--norm"
        elif stored is not None:
            self.stats = NormStats.from_dict(stored, f"{path}: hyper_parameters.normalization")
            self.stats_source = "checkpoint"
        else:
            raise InputError(
                f"{path}: the checkpoint holds no normalisation statistics (hyper_parameters."
                "normalization, written by `visynth train`); give them with "
                "--norm GA_MEAN,GA_STD,SCAFFOLD_MEAN,SCAFFOLD_STD"
            )
        data = hyper.get("data")
        self.trained_with: dict = data if isinstance(data, dict) else {}
        self.train_size = _train_size(self.trained_with, str(path))
        self.network_size = network_size or NetworkSize()
        self.prediction_range = DepthRange(*self.model.depth_range)
        self.path = path
        self.device = device
        self.sizes_used: dict[tuple[int, int], int] = {}

    @property
    def label(self) -> str:
        text = self.path.name
        mono = self.trained_with.get("mono")
        if mono:
            text += f" (trained with {mono}{' — STAND-IN' if self.trained_with.get('mono_is_stand_in') else ''})"
        return text

    @property
    def scaffold_options(self) -> ScaffoldOptions:
        """The scaffolding the checkpoint's network eats (its recorded scaffold_reach and scaffold_neighbours)."""
        return ScaffoldOptions(self.model.scaffold_reach, self.model.scaffold_neighbours)

    def training_note(self) -> str:
        """The training sparse sources (with their weights), robustness options, scale base and scaffold options
        the checkpoint records."""
        base = {"ga": "scales multiply GA (VI-Depth's head)", "scaffolding": "scales multiply the scaffolding"}
        base = base[self.model.scale_base]
        if not self.scaffold_options.paper:
            base += f"; scaffolding: {self.scaffold_options.describe()}"
        sources = self.trained_with.get("train_sparse")
        if not sources:
            return f"SML training sparse sources: not recorded in the checkpoint; {base}"
        text = "SML trained on sparse " + ", ".join(f"{s['source']} ({s['weight']:.0%})" for s in sources)
        robust = self.trained_with.get("robust")
        if robust is None:
            return f"{text}; robustness options not recorded; {base}"
        try:
            described = RobustConfig(**robust).describe()
        except (InputError, TypeError):
            described = f"unreadable record {robust!r}"
        draws = self.trained_with.get("mono_draws", 1)
        if draws != 1:
            described += f"; {draws} draws of the stand-in"
        low, high = self.trained_with.get("scene_scale", (1.0, 1.0))
        if (low, high) != (1.0, 1.0):
            described += f"; scenes scaled x{low:g}..x{high:g}"
        return f"{text}; robustness: {described}; {base}"

    def size_for(self, frame: tuple[int, int]) -> tuple[int, int]:
        return self.network_size.resolve(tuple(frame), self.train_size)

    def scale_note(self) -> str:
        """Which size the network ran at, and why (every output that carries SML results says it)."""
        used = ", ".join(f"{h}x{w} ({n} frame{'s' if n != 1 else ''})" for (h, w), n in sorted(self.sizes_used.items()))
        trained = f"{self.train_size[0]}x{self.train_size[1]}" if self.train_size else "not recorded"
        mode = self.network_size.mode
        why = {
            "train": "the checkpoint's training scale (each frame resized to cover its train size)"
            if self.train_size
            else "native size: the checkpoint records no training scale",
            "native": "native size (--network-size native)",
            "fixed": f"a fixed size (--network-size {self.network_size})",
        }[mode]
        runtime = "; run by ONNX Runtime" if self.runtime == "onnx" else ""
        return f"SML network size {used or 'none yet'}: {why}; train size {trained}{runtime}"

    def scale_record(self) -> dict:
        return {
            "network_size": str(self.network_size),
            "train_size": list(self.train_size) if self.train_size else None,
            "sizes_used": [[h, w, n] for (h, w), n in sorted(self.sizes_used.items())],
            "runtime": self.runtime,
        }

    def previous_scale_message(self, why: str = "") -> str:
        """The one refusal for a previous-scale SML run where no sequence with VIO poses feeds it."""
        return (
            f"{self.path}: the SML eats the previous frame's warped scale map (input previous_scale), so it runs "
            "along sequences with the VIO's poses: `visynth eval` on a visynth dataset with a stored sparse set made "
            f"by a VIO (vio/<name>/trajectory.tum beside sparse/<name>/, e.g. --sparse xivo_150_vio){why}"
        )

    @property
    def needs_previous(self) -> bool:
        """Whether the network eats the previous frame's warped scale map (training.previous_scale)."""
        return self.inputs.previous_scale

    def predict(
        self, aligned: AlignedInputs, rgb: np.ndarray | None, previous_scale: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(metric inverse depth, scales), both H x W float32 at the frame's size. ``previous_scale``: the
        previous frame's scale map warped into this one, at the frame's size (training.previous_scale), for a
        network that eats it (all ones for a sequence's first frame), None for any other."""
        height, width = aligned.ga_inv.shape
        if (previous_scale is not None) != self.needs_previous:
            raise InputError(
                self.previous_scale_message()
                if self.needs_previous
                else f"{self.path}: the SML has no previous_scale input (inputs {list(self.inputs.channels)})"
            )
        size = self.size_for((height, width))
        self.sizes_used[size] = self.sizes_used.get(size, 0) + 1
        ga = resize_linear(aligned.ga_inv, size)
        reached = sml_scaffold(
            aligned.scaffold,
            aligned.ga_inv,
            aligned.sparse_inv,
            aligned.sparse_valid,
            self.scaffold_options,
        )
        scaffold_unit = resize_linear(unit_range(reached), size)  # rescaled over the whole frame first
        scaffold = resize_linear(reached, size)
        _, sparse_valid = resize_sparse(aligned.sparse_inv, aligned.sparse_valid, size)
        rgb_in = resize_linear(rgb, size) if rgb is not None and RGB_CHANNELS & set(self.inputs.channels) else None
        previous = resize_linear(np.asarray(previous_scale, np.float32), size) if previous_scale is not None else None
        x = normalized_inputs(
            self.inputs, self.stats, ga, scaffold_unit, rgb=rgb_in, sparse_valid=sparse_valid, previous_scale=previous
        )
        with torch.inference_mode():
            x_t = torch.from_numpy(x)[None].to(self.device).contiguous(memory_format=torch.channels_last)
            ga_t = torch.from_numpy(np.ascontiguousarray(ga, np.float32))[None, None].to(self.device)
            sc_t = torch.from_numpy(np.ascontiguousarray(scaffold, np.float32))[None, None].to(self.device)
            inverse, scales = self.network(x_t, ga_t, sc_t)
            if size != (height, width):
                inverse = F.interpolate(inverse.float(), size=(height, width), mode="bicubic", align_corners=False)
                scales = F.interpolate(scales.float(), size=(height, width), mode="bilinear", align_corners=False)
            inverse = inverse.clamp(self.prediction_range.min_inverse, self.prediction_range.max_inverse)
        return inverse[0, 0].float().cpu().numpy(), scales[0, 0].float().cpu().numpy()
