"""SML training data: frame sources, the HDF5 precompute cache, and the torch Dataset over that cache.

Sources (``SourceConfig.kind``), each read through its own reader and turned into ``DepthSample`` frames:

    visynth    sequences written by visynth: a folder of sequences, or a dataset built by
               `visynth dataset build` (DIR/<split>/<scene>/<seq>/); every folder holding a meta.json is a
               sequence. ``sparse`` names a stored sparse set (sequence/sparse/<name>/).
    tartanair  TartanAir (training.datasets.tartanair); ``sparse`` is a sim.sparse recipe
               PATTERN:POINTS[:SOURCE], e.g. vins:150:gt (the paper's VINS-Mono-tracker proxy), run per sequence.
    void       the VOID release's list files (training.datasets.void); the sparse depth is VOID's own.
    nyuv2      nyu_depth_v2_labeled.mat + splits.mat (training.datasets.nyuv2); ``sparse`` is a protocol
               uniform:N | harris_kmeans:N (training.datasets.sparse_protocols).

Precompute (``precompute``) runs, once per frame: the monocular estimator (training.mono), global alignment
(training.align) and scaffolding (training.scaffold), and writes the SML's inputs and targets to one HDF5 file
(h5py) under a name that hashes every setting, so a changed setting never reuses a stale cache. Per split:

    ga_inv, scaffold              H x W float32: GA inverse depth (1/m, clamped), scale map (1 outside the hull)
    sparse_inv, sparse_valid      sparse inverse depth (1/m, 0 = none) and its validity
    target_inv, target_valid      ground-truth inverse depth inside the valid range and its validity
    rgb                           H x W x 3 uint8 (only with store_rgb)
    ga_status, ga_scale, ga_shift, n_points, scaffold_status    per frame (non-OK status = identity fallback)
    names, K

The normalisation statistics the reference uses (mean / std of GA depth and of the per-frame [0, 1]-rescaled
scaffolding) are computed over the training split only and stored in the file's attributes. Degenerate frames
(fewer than 3 valid sparse points, or a singular / collinear fit) fall back to the identity (GA scale 1, shift
0; scaffold all ones), are flagged and counted, and never stop the run. The file is written under a temporary
name and renamed when complete.

``CachedFrames`` (a torch Dataset) reads one split: the whole frame is resized to cover the training size and
cropped (random crop and horizontal flip when augmenting, a centre crop otherwise), then normalised.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import os
import socket
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from base.errors import InputError
from base.seeding import stream
from training.align import (
    MIN_POINTS,
    AlignStatus,
    DepthRange,
    GlobalAlignment,
    global_align,
    sparse_inverse_depth,
)
from training.datasets import DepthSample, check_depth_finite
from training.scaffold import ScaffoldStatus, scaffold_result
from training.sml import STRIDE, InputSpec, stack_inputs

CACHE_FORMAT = "visynth-sml-cache"
CACHE_VERSION = 1
SOURCE_KINDS = ("visynth", "tartanair", "void", "nyuv2")
SPLIT_NAMES = ("train", "val")
_PATH_OPTIONS = ("weights", "folder")  # estimator options that name files, resolved to absolute paths


# ------------------------------------------------------------------------------------------- settings


def dataclass_from_mapping(cls, mapping: Any, where: str, **converters):
    """``cls(**mapping)`` with unknown keys reported as an InputError naming ``where`` and the known keys."""
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, Mapping):
        raise InputError(f"{where}: expected a mapping of settings, got {type(mapping).__name__}")
    known = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(mapping) - set(known))
    if unknown:
        raise InputError(f"{where}: unknown setting(s) {unknown}; expected some of {known}")
    values = {k: converters[k](v) if k in converters and v is not None else v for k, v in mapping.items()}
    try:
        return cls(**values)
    except TypeError as error:
        raise InputError(f"{where}: {error}") from None


def _pair(value: Any, what: str, kind=float) -> tuple:
    try:
        a, b = value
        return kind(a), kind(b)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected two numbers [a, b], got {value!r}") from None


def depth_range(value: Any, what: str) -> DepthRange:
    near, far = _pair(value, what)
    try:
        return DepthRange(near, far)
    except InputError as error:
        raise InputError(f"{what}: {error}") from None


@dataclass(frozen=True)
class SourceConfig:
    """Where one split's frames come from (see the module docstring for each kind)."""

    kind: str
    root: str
    split: str | None = None  # visynth: DIR/<split>/ of a built dataset; void / nyuv2: train | test
    sparse: str | None = None
    density: int = 150  # void
    splits_file: str | None = None  # nyuv2: default splits.mat beside the .mat
    sequences: tuple[str, ...] | None = None  # tartanair: sequence names relative to the root
    max_frames: int | None = None  # keep only the first N frames (quick runs)
    depth_only: bool = False  # RGB and ground truth only (monocular training): no sparse depth is read or made

    def __post_init__(self) -> None:
        if self.kind not in SOURCE_KINDS:
            raise InputError(f"data source kind {self.kind!r} is unknown; expected one of {list(SOURCE_KINDS)}")
        if not isinstance(self.root, str) or not self.root:
            raise InputError(f"data source {self.kind}: 'root' must name a folder or file, got {self.root!r}")
        if self.sequences is not None:
            object.__setattr__(self, "sequences", tuple(str(s) for s in self.sequences))
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"data source {self.kind}: max_frames must be a positive integer, got {self.max_frames!r}")
        needs_sparse = {"visynth": "a stored sparse set name, e.g. uniform_50_gt",
                        "tartanair": "a sim.sparse recipe PATTERN:POINTS[:SOURCE], e.g. vins:150:gt",
                        "nyuv2": "a protocol uniform:N or harris_kmeans:N"}
        if self.kind in needs_sparse and not self.sparse and not self.depth_only:
            raise InputError(f"data source {self.kind} ({self.root}): 'sparse' is required: {needs_sparse[self.kind]}")
        if self.kind == "void" and self.sparse:
            raise InputError(f"data source void ({self.root}): VOID ships its own sparse depth; remove 'sparse'")
        if self.kind in ("void", "nyuv2") and self.split is None:
            raise InputError(f"data source {self.kind} ({self.root}): 'split' is required (train or test)")

    def resolved(self) -> "SourceConfig":
        """The same source with absolute paths (relative ones are taken from the working directory)."""
        splits_file = str(Path(self.splits_file).expanduser().resolve()) if self.splits_file else None
        return dataclasses.replace(self, root=str(Path(self.root).expanduser().resolve()), splits_file=splits_file)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["sequences"] = list(self.sequences) if self.sequences is not None else None
        if not self.depth_only:  # absent unless set, so the digests of existing SML caches stay the same
            del d["depth_only"]
        return d


@dataclass(frozen=True)
class MonoConfig:
    """The monocular estimator (training.mono.make_estimator name and its options)."""

    name: str = "simulated"
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        from training.mono import ESTIMATORS

        if self.name not in ESTIMATORS:
            raise InputError(f"mono: unknown estimator {self.name!r}; choose from {sorted(ESTIMATORS)}")
        if not isinstance(self.options, Mapping):
            raise InputError(f"mono: options must be a mapping, got {self.options!r}")
        object.__setattr__(self, "options", dict(self.options))

    def resolved(self, seed: int) -> "MonoConfig":
        options = dict(self.options)
        for key in _PATH_OPTIONS:
            if options.get(key) is not None:
                options[key] = str(Path(options[key]).expanduser().resolve())
        if self.name == "simulated":
            options.setdefault("seed", seed)
        return MonoConfig(self.name, options)

    def build(self):
        from training.mono import make_estimator

        return make_estimator(self.name, **self.options)


def _size(value: Any, what: str) -> tuple[int, int]:
    height, width = _pair(value, what, kind=lambda v: v)
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (height, width)):
        raise InputError(f"{what}: expected [height, width] as positive integers, got {value!r}")
    return height, width


@dataclass(frozen=True)
class DataConfig:
    """The `data:` section of a training config."""

    train: SourceConfig
    val: SourceConfig | None = None
    mono: MonoConfig = field(default_factory=MonoConfig)
    cache_dir: str = "runs/cache"
    cache_size: tuple[int, int] | None = None  # resize frames to [H, W] before caching (None: native size)
    store_rgb: bool = False  # needed for the gradients / grayscale / rgb input channels
    valid_range: tuple[float, float] = (0.2, 50.0)  # metres: sparse points and ground truth (strict)
    train_size: tuple[int, int] = (384, 384)  # [H, W] crops, multiples of 32 (the paper: 384 x 384)
    augment: bool = True  # random crops + horizontal flips on the training split
    batch_size: int = 32  # per device (the paper: 256 in all = 32 x 8 GPUs)
    num_workers: int = 4

    @classmethod
    def from_mapping(cls, mapping: Any, where: str) -> "DataConfig":
        def source(split):
            return lambda v: dataclass_from_mapping(SourceConfig, v, f"{where}: data.{split}")

        return dataclass_from_mapping(
            cls, mapping, f"{where}: data",
            train=source("train"), val=source("val"),
            mono=lambda v: dataclass_from_mapping(MonoConfig, v, f"{where}: data.mono"),
        )

    def __post_init__(self) -> None:
        if not isinstance(self.train, SourceConfig):
            raise InputError("data.train: a source is required (kind, root, ...)")
        depth_range(self.valid_range, "data.valid_range")
        object.__setattr__(self, "valid_range", _pair(self.valid_range, "data.valid_range"))
        object.__setattr__(self, "train_size", _size(self.train_size, "data.train_size"))
        if any(v % STRIDE for v in self.train_size):
            raise InputError(f"data.train_size: height and width must be multiples of {STRIDE}, got {list(self.train_size)}")
        cells = (self.train_size[0] // STRIDE) * (self.train_size[1] // STRIDE)
        if isinstance(self.batch_size, int) and self.batch_size * cells < 2:
            raise InputError(f"data: batch_size {self.batch_size} of {list(self.train_size)} crops leaves BatchNorm one "
                             f"value per channel at the encoder's 1/{STRIDE} level; use batch_size >= 2 or a larger crop")
        if self.cache_size is not None:
            object.__setattr__(self, "cache_size", _size(self.cache_size, "data.cache_size"))
        for name in ("batch_size",):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise InputError(f"data.{name}: expected a positive integer, got {value!r}")
        if not isinstance(self.num_workers, int) or self.num_workers < 0:
            raise InputError(f"data.num_workers: expected an integer >= 0, got {self.num_workers!r}")

    def splits(self) -> tuple[tuple[str, SourceConfig], ...]:
        out = [("train", self.train)]
        if self.val is not None:
            out.append(("val", self.val))
        return tuple(out)


@dataclass(frozen=True)
class PrecomputeSpec:
    """Everything the cache's contents depend on; its hash names the cache file."""

    splits: tuple[tuple[str, SourceConfig], ...]
    mono: MonoConfig
    valid_range: DepthRange
    prediction_range: DepthRange
    cache_size: tuple[int, int] | None = None
    store_rgb: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        names = [name for name, _ in self.splits]
        if not names or names[0] != "train" or len(set(names)) != len(names):
            raise InputError(f"precompute: the splits must start with 'train' and be distinct, got {names}")

    @classmethod
    def from_config(cls, data: DataConfig, prediction_range: tuple[float, float], seed: int) -> "PrecomputeSpec":
        return cls(
            splits=tuple((name, source.resolved()) for name, source in data.splits()),
            mono=data.mono.resolved(seed),
            valid_range=depth_range(data.valid_range, "data.valid_range"),
            prediction_range=depth_range(prediction_range, "model.depth_range"),
            cache_size=data.cache_size,
            store_rgb=data.store_rgb,
            seed=seed,
        )

    def to_dict(self) -> dict:
        return {
            "format": CACHE_FORMAT, "version": CACHE_VERSION,
            "splits": [[name, source.to_dict()] for name, source in self.splits],
            "mono": {"name": self.mono.name, "options": self.mono.options},
            "valid_range": [self.valid_range.min_depth, self.valid_range.max_depth],
            "prediction_range": [self.prediction_range.min_depth, self.prediction_range.max_depth],
            "cache_size": list(self.cache_size) if self.cache_size else None,
            "store_rgb": self.store_rgb, "seed": self.seed,
        }

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, default=str).encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------------------- frame sources


@dataclass(frozen=True)
class SourceFrame:
    sample: DepthSample
    instances: np.ndarray | None = None  # instance ids (visynth only; the simulated estimator uses them)


class FrameSource:
    """The frames of one SourceConfig in order (len() and iteration); ``notes`` tells what was skipped."""

    def __init__(self, config: SourceConfig, seed: int = 0) -> None:
        self.config = config.resolved()
        self.seed = seed
        self.notes: list[str] = []
        reader = {"visynth": self._open_visynth, "tartanair": self._open_tartanair,
                  "void": self._open_void, "nyuv2": self._open_nyuv2}[self.config.kind]
        self._length, self._iterate = reader()
        if self.config.max_frames is not None:
            self._length = min(self._length, self.config.max_frames)
        if self._length == 0:
            raise InputError(f"{self.config.root}: the {self.config.kind} source has no frames")

    def __len__(self) -> int:
        return self._length

    def __iter__(self) -> Iterator[SourceFrame]:
        for k, frame in enumerate(self._iterate()):
            if k >= self._length:
                return
            yield frame

    # visynth --------------------------------------------------------------------------------------

    def _open_visynth(self):
        from sim.sequence import load_sequence, read_meta

        root = Path(self.config.root)
        base = root / self.config.split if self.config.split else root
        if not base.is_dir():
            what = f"split folder {self.config.split!r} of a built dataset" if self.config.split else "folder of sequences"
            raise InputError(f"{base}: not found (expected the {what})")
        sequences = []
        for meta_path in sorted(base.rglob("meta.json")):
            folder = meta_path.parent
            meta = read_meta(folder)
            if not isinstance(meta, dict) or "intrinsics" not in meta:
                continue  # some other tool's meta.json
            if meta.get("status") != "complete":
                self.notes.append(f"skipped incomplete sequence {folder} (status {meta.get('status')!r})")
                continue
            sequences.append(load_sequence(folder))
        if not sequences:
            raise InputError(f"{base}: no complete visynth sequence (no folder with a complete meta.json)")
        name = None if self.config.depth_only else self.config.sparse
        for seq in sequences if name else ():
            if not (seq.root / "sparse" / name).is_dir():
                present = sorted(p.name for p in (seq.root / "sparse").glob("*") if p.is_dir() and not p.name.startswith("."))
                raise InputError(f"{seq.root}: no sparse set {name!r} (has {present or 'none'}; "
                                 "make one with `visynth sparsify` or `visynth generate --sparse`)")

        def iterate():
            for seq in sequences:
                rel = seq.root.relative_to(root).as_posix() if seq.root != root else seq.root.name
                for i in range(len(seq)):
                    yield _visynth_frame(seq, rel, i, name)

        return sum(len(s) for s in sequences), iterate

    # tartanair ------------------------------------------------------------------------------------

    def _open_tartanair(self):
        from sim.frames import tartanair_to_cv_pose
        from sim.sparse.sparsify import SAMPLED_PATTERNS, SparsifySpec, iter_sparsify
        from sim.sparse.store import parse_spec
        from training.datasets.tartanair import TartanAirDataset

        dataset = TartanAirDataset(self.config.root, self.config.sequences)
        if self.config.depth_only:
            return len(dataset), lambda: (SourceFrame(dataset[j]) for j in range(len(dataset)))
        _, pattern, points, source = parse_spec(self.config.sparse)

        def iterate():
            start = 0
            for sequence in dataset.sequences:
                n = len(sequence)
                samples = (dataset[j] for j in range(start, start + n))
                spec = SparsifySpec(pattern, points, source,
                                    int(stream(self.seed, "tartanair", "sparse", sequence.name).integers(2**31 - 1)))
                poses = tartanair_to_cv_pose(sequence.poses_ned) if pattern not in SAMPLED_PATTERNS else None
                # Three views of one lazy stream (each file is read once): images, depths, and the samples
                # themselves to attach each sparse frame to.
                for_rgb, for_depth, for_sample = itertools.tee(samples, 3)
                sparse_frames = iter_sparsify((s.rgb for s in for_rgb), (s.depth_gt_m for s in for_depth),
                                              dataset.K, poses, spec)
                for s, sparse in zip(for_sample, sparse_frames):
                    yield SourceFrame(dataclasses.replace(
                        s, sparse_depth_m=sparse.depth.astype(np.float32), sparse_valid=sparse.valid.astype(bool),
                        sparse_requested=sparse.requested))
                start += n

        return len(dataset), iterate

    # void / nyuv2 ---------------------------------------------------------------------------------

    def _open_void(self):
        from training.datasets.void import VoidDataset

        dataset = VoidDataset(self.config.root, self.config.density, self.config.split)
        return len(dataset), lambda: (SourceFrame(s) for s in dataset)

    def _open_nyuv2(self):
        from training.datasets.nyuv2 import NyuV2Dataset
        from training.datasets.sparse_protocols import parse_sparse_protocol

        dataset = NyuV2Dataset(self.config.root, self.config.split, self.config.splits_file,
                               sparse=None if self.config.depth_only else parse_sparse_protocol(self.config.sparse),
                               seed=self.seed)
        return len(dataset), lambda: (SourceFrame(s) for s in dataset)


def _visynth_frame(seq, rel: str, i: int, sparse_name: str | None) -> SourceFrame:
    from sim.sequence import depth_path
    from sim.sparse.store import read_sparse

    frame = seq[i]
    depth_file = depth_path(seq.root, i)
    depth = np.asarray(frame.depth)
    if depth.dtype.kind != "f" or depth.shape != frame.rgb.shape[:2]:
        raise InputError(f"{depth_file}: expected float metres of shape {frame.rgb.shape[:2]}, got {depth.dtype} {depth.shape}")
    depth = check_depth_finite(depth.astype(np.float32, copy=False), str(depth_file))
    sparse, valid = read_sparse(seq.root, sparse_name, i) if sparse_name else (None, None)
    if sparse is not None and (sparse.shape != depth.shape or valid.shape != depth.shape):
        raise InputError(f"{seq.root / 'sparse' / sparse_name}: frame {i:06d} is {sparse.shape[1]}x{sparse.shape[0]} "
                         f"(validity {valid.shape[1]}x{valid.shape[0]}), the image is {depth.shape[1]}x{depth.shape[0]}")
    instances = frame.instance if frame.instance is not None and frame.instance.shape == depth.shape else None
    sample = DepthSample(name=f"{rel}/{i:06d}", rgb=frame.rgb, depth_gt_m=depth, K=np.asarray(seq.K, np.float64),
                         sparse_depth_m=sparse, sparse_valid=valid, pose=np.asarray(frame.T_world_cam, np.float64))
    return SourceFrame(sample, instances)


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
) -> AlignedInputs:
    """Relative inverse depth + sparse metric depth -> GA inverse depth and scale-map scaffolding."""
    mono_inv = np.asarray(mono_inv, np.float32)
    if mono_inv.shape != np.shape(sparse_depth_m):
        raise InputError(f"monocular depth is {mono_inv.shape}, sparse depth is {np.shape(sparse_depth_m)}; they must match")
    sparse_inv, valid = sparse_inverse_depth(sparse_depth_m, sparse_valid, valid_range)
    ga_inv, fit = global_align(mono_inv, sparse_inv, valid, prediction_range)
    scaffolded = scaffold_result(ga_inv, sparse_inv, valid)
    return AlignedInputs(ga_inv.astype(np.float32), scaffolded.scale_map, sparse_inv, valid, fit, scaffolded.status)


def target_inverse_depth(depth_m: np.ndarray, valid_range: DepthRange) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth metres -> (inverse depth, 0 outside the valid range; validity)."""
    depth = np.asarray(depth_m)
    valid = (depth > valid_range.min_depth) & (depth < valid_range.max_depth)
    inverse = np.zeros(depth.shape, np.float32)
    inverse[valid] = 1.0 / depth[valid]
    return inverse, valid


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
            raise InputError(f"{where}: expected normalisation statistics {[f.name for f in dataclasses.fields(cls)]}, "
                             f"got {d!r}") from None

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


class _RunningMoments:
    """Mean and variance over many arrays (Chan et al.'s pairwise update, float64)."""

    def __init__(self) -> None:
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    def add(self, values: np.ndarray) -> None:
        values = np.asarray(values, np.float64).ravel()
        n = values.size
        if n == 0:
            return
        mean = float(values.mean())
        m2 = float(((values - mean) ** 2).sum())
        total = self.count + n
        delta = mean - self.mean
        self.mean += delta * n / total
        self.m2 += m2 + delta * delta * self.count * n / total
        self.count = total

    @property
    def std(self) -> float:
        return float(np.sqrt(self.m2 / self.count)) if self.count else 0.0


def normalized_inputs(
    spec: InputSpec,
    stats: NormStats,
    ga_inv: np.ndarray,
    scaffold_unit: np.ndarray,
    *,
    rgb: np.ndarray | None = None,
    sparse_valid: np.ndarray | None = None,
) -> np.ndarray:
    """The SML's C x H x W input: GA depth and the [0, 1]-rescaled scaffolding standardised with ``stats``, then
    the other named channels (training and inference both build their inputs here)."""
    ga_n = (np.asarray(ga_inv, np.float32) - np.float32(stats.ga_mean)) / np.float32(stats.ga_std)
    sc_n = (np.asarray(scaffold_unit, np.float32) - np.float32(stats.scaffold_mean)) / np.float32(stats.scaffold_std)
    return stack_inputs(spec, ga_n, sc_n, rgb=rgb, sparse_valid=sparse_valid)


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


def resize_sparse(values: np.ndarray, valid: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Move each sparse point to the pixel of the resized grid its centre falls in (never interpolated)."""
    height, width = size
    if values.shape == (height, width):
        return values, valid
    rows, cols = np.nonzero(valid)
    new_rows = np.minimum(((rows + 0.5) * height / values.shape[0]).astype(np.int64), height - 1)
    new_cols = np.minimum(((cols + 0.5) * width / values.shape[1]).astype(np.int64), width - 1)
    out = np.zeros((height, width), values.dtype)
    out_valid = np.zeros((height, width), bool)
    out[new_rows, new_cols] = values[rows, cols]
    out_valid[new_rows, new_cols] = True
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


# ------------------------------------------------------------------------------------------- precompute


@dataclass(frozen=True)
class SplitReport:
    split: str
    frames: int
    too_few_points: int  # frames with < MIN_POINTS valid sparse points (GA and scaffold fell back to identity)
    ga_fallback: dict  # AlignStatus name -> frames
    scaffold_fallback: dict  # ScaffoldStatus name -> frames
    mean_points: float
    sparse_shortfall_frames: int  # frames where a sparse protocol could not place every point it was asked for
    notes: tuple[str, ...] = ()

    def lines(self) -> list[str]:
        ga = ", ".join(f"{k.lower()} {v}" for k, v in self.ga_fallback.items() if v) or "none"
        sc = ", ".join(f"{k.lower()} {v}" for k, v in self.scaffold_fallback.items() if v) or "none"
        out = [f"{self.split}: {self.frames} frames, {self.mean_points:.1f} sparse points per frame on average; "
               f"degenerate (< {MIN_POINTS} points, identity GA and scaffold): {self.too_few_points}; "
               f"GA fallbacks: {ga}; scaffold fallbacks: {sc}"]
        if self.sparse_shortfall_frames:
            out.append(f"{self.split}: {self.sparse_shortfall_frames} frames got fewer sparse points than requested")
        return out + [f"{self.split}: {note}" for note in self.notes]


@dataclass(frozen=True)
class CacheReport:
    path: Path
    stats: NormStats
    mono_label: str
    stand_in: bool
    splits: dict  # split -> SplitReport
    reused: bool = False

    def lines(self) -> list[str]:
        head = f"cache {self.path} ({'reused' if self.reused else 'written'}); monocular depth: {self.mono_label}"
        if self.stand_in and "stand-in" not in self.mono_label.lower():
            head += " [a stand-in made from ground truth, not a monocular network]"
        s = self.stats
        out = [head, f"normalisation (train split): GA depth {s.ga_mean:.6g} +- {s.ga_std:.6g} 1/m, "
                     f"scaffolding [0,1] {s.scaffold_mean:.6g} +- {s.scaffold_std:.6g}"]
        for report in self.splits.values():
            out += report.lines()
        return out

    def to_dict(self) -> dict:
        return {"path": str(self.path), "stats": self.stats.to_dict(), "mono_label": self.mono_label,
                "stand_in": self.stand_in, "splits": {k: dataclasses.asdict(v) for k, v in self.splits.items()}}


def cache_path(cache_dir: str | os.PathLike, spec: PrecomputeSpec) -> Path:
    return Path(cache_dir).expanduser().resolve() / f"sml-cache-{spec.digest()}.h5"


def _counts(enum_cls, codes: np.ndarray) -> dict:
    return {s.name: int(np.sum(codes == s)) for s in enum_cls if s != 0}


def _create_split(group, n: int, size: tuple[int, int], store_rgb: bool) -> None:
    import h5py

    height, width = size
    maps = {"ga_inv": np.float32, "scaffold": np.float32, "sparse_inv": np.float32, "sparse_valid": bool,
            "target_inv": np.float32, "target_valid": bool}
    for name, dtype in maps.items():
        group.create_dataset(name, (n, height, width), dtype=dtype, chunks=(1, height, width), compression="lzf")
    if store_rgb:
        group.create_dataset("rgb", (n, height, width, 3), dtype=np.uint8, chunks=(1, height, width, 3), compression="lzf")
    for name, dtype in (("ga_status", np.int8), ("scaffold_status", np.int8), ("n_points", np.int32),
                        ("ga_scale", np.float64), ("ga_shift", np.float64), ("sparse_requested", np.int32)):
        group.create_dataset(name, (n,), dtype=dtype)
    group.create_dataset("names", (n,), dtype=h5py.string_dtype())
    group.create_dataset("K", (n, 3, 3), dtype=np.float64)


def _write_split(f, split: str, frames: FrameSource, estimator, spec: PrecomputeSpec, progress: bool,
                 moments: tuple[_RunningMoments, _RunningMoments] | None) -> SplitReport:
    from tqdm import tqdm

    group = f.create_group(split)
    size = spec.cache_size
    n = len(frames)
    created = False
    bar = tqdm(total=n, desc=f"precompute {split}", unit="frame", disable=not progress)
    written = 0
    for k, source_frame in enumerate(frames):
        sample = source_frame.sample
        frame_size = (sample.height, sample.width)
        if not created:
            size = size or frame_size
            _create_split(group, n, size, spec.store_rgb)
            created = True
        elif spec.cache_size is None and frame_size != size:
            raise InputError(f"{sample.name}: frame is {frame_size[1]}x{frame_size[0]} but earlier {split} frames are "
                             f"{size[1]}x{size[0]}; set data.cache_size: [H, W] to cache frames of mixed sizes")
        mono_inv = estimator.predict(sample.rgb, name=sample.name.replace("/", "_"), depth=sample.depth_gt_m,
                                     instances=source_frame.instances)
        aligned = align_and_scaffold(mono_inv, sample.sparse_depth_m, sample.sparse_valid,
                                     spec.valid_range, spec.prediction_range)
        target, target_valid = target_inverse_depth(sample.depth_gt_m, spec.valid_range)
        ga_inv, scaffold = resize_linear(aligned.ga_inv, size), resize_linear(aligned.scaffold, size)
        sparse_inv, sparse_valid = resize_sparse(aligned.sparse_inv, aligned.sparse_valid, size)
        target_valid = resize_nearest(target_valid, size)
        target = np.where(target_valid, resize_nearest(target, size), 0).astype(np.float32)
        group["ga_inv"][k], group["scaffold"][k] = ga_inv, scaffold
        group["sparse_inv"][k], group["sparse_valid"][k] = sparse_inv, sparse_valid
        group["target_inv"][k], group["target_valid"][k] = target, target_valid
        if spec.store_rgb:
            group["rgb"][k] = resize_linear(sample.rgb, size)
        group["ga_status"][k], group["scaffold_status"][k] = int(aligned.ga.status), int(aligned.scaffold_status)
        group["n_points"][k] = aligned.n_points
        group["ga_scale"][k], group["ga_shift"][k] = float(aligned.ga.scale), float(aligned.ga.shift)
        group["sparse_requested"][k] = sample.sparse_requested if sample.sparse_requested is not None else -1
        group["names"][k] = sample.name
        group["K"][k] = scale_intrinsics(sample.K, frame_size, size)
        if moments is not None:
            moments[0].add(ga_inv)
            moments[1].add(unit_range(scaffold))
        written += 1
        bar.update()
    bar.close()
    if written != n:
        raise InputError(f"{frames.config.root}: the {frames.config.kind} source listed {n} {split} frames but gave {written}")
    n_points = group["n_points"][:]
    requested = group["sparse_requested"][:]
    report = SplitReport(
        split=split, frames=n,
        too_few_points=int(np.sum(n_points < MIN_POINTS)),
        ga_fallback=_counts(AlignStatus, group["ga_status"][:]),
        scaffold_fallback=_counts(ScaffoldStatus, group["scaffold_status"][:]),
        mean_points=float(n_points.mean()),
        sparse_shortfall_frames=int(np.sum((requested >= 0) & (n_points < requested))),
        notes=tuple(frames.notes),
    )
    group.attrs["report"] = json.dumps(dataclasses.asdict(report))
    return report


def read_cache_report(path: str | os.PathLike, reused: bool = True) -> CacheReport:
    """The report stored in a complete cache file."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: cache file not found (run the precompute: `visynth train --config FILE --precompute-only`)")
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != CACHE_FORMAT or not f.attrs.get("complete", False):
                raise InputError(f"{path}: not a complete visynth SML cache")
            stats = NormStats.from_dict(json.loads(f.attrs["stats"]), str(path))
            splits = {}
            for name in json.loads(f.attrs["split_names"]):
                fields = json.loads(f[name].attrs["report"])
                splits[name] = SplitReport(**{**fields, "notes": tuple(fields["notes"])})
            return CacheReport(path, stats, str(f.attrs["mono_label"]), bool(f.attrs["stand_in"]), splits, reused)
    except OSError as error:
        raise InputError(f"{path}: not a readable HDF5 cache ({error}); delete it and run the precompute again") from None


def precompute(spec: PrecomputeSpec, cache_dir: str | os.PathLike, progress: bool = True) -> CacheReport:
    """Build (or reuse) the HDF5 cache for ``spec``; returns its report (counts of degenerate frames, stats)."""
    import h5py

    path = cache_path(cache_dir, spec)
    if path.is_file():
        return read_cache_report(path)
    # Every split's frames are opened first, so a missing file is reported before any estimator runs.
    sources = [(split, FrameSource(source, spec.seed)) for split, source in spec.splits]
    estimator = spec.mono.build()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{socket.gethostname()}-{os.getpid()}.partial")
    train_moments = (_RunningMoments(), _RunningMoments())
    reports = {}
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"], f.attrs["version"] = CACHE_FORMAT, CACHE_VERSION
            f.attrs["spec"] = json.dumps(spec.to_dict(), sort_keys=True, default=str)
            f.attrs["mono_label"], f.attrs["stand_in"] = estimator.label, bool(estimator.is_stand_in)
            f.attrs["split_names"] = json.dumps([split for split, _ in sources])
            for split, frames in sources:
                moments = train_moments if split == "train" else None
                reports[split] = _write_split(f, split, frames, estimator, spec, progress, moments)
            ga, sc = train_moments
            # A constant channel (e.g. every frame degenerate) would divide by zero; std 1 leaves it centred.
            stats = NormStats(ga.mean, ga.std if ga.std > 0 else 1.0, sc.mean, sc.std if sc.std > 0 else 1.0)
            f.attrs["stats"] = json.dumps(stats.to_dict())
            f.attrs["complete"] = True
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return CacheReport(path, stats, estimator.label, bool(estimator.is_stand_in), reports, reused=False)


# ------------------------------------------------------------------------------------------- torch Dataset


class CachedFrames(torch.utils.data.Dataset):
    """torch Dataset over one split of a cache: dicts of x (C x h x w), ga_inv, target_inv, target_valid.

    augment: random crop + horizontal flip (training); otherwise a centre crop. Every frame is first resized,
    keeping its aspect, to the smallest size that covers ``size``.
    """

    def __init__(self, path: str | os.PathLike, split: str, inputs: InputSpec, size: tuple[int, int],
                 augment: bool = False, stats: NormStats | None = None) -> None:
        import h5py

        self.path = Path(path)
        report = read_cache_report(self.path)
        self.stats = stats or report.stats
        self.inputs = inputs
        self.size = tuple(size)
        self.augment = augment
        self.split = split
        with h5py.File(self.path, "r") as f:
            if split not in f:
                raise InputError(f"{self.path}: the cache has no {split!r} split (has {json.loads(f.attrs['split_names'])})")
            self._length = int(f[split]["ga_inv"].shape[0])
            has_rgb = "rgb" in f[split]
        needs_rgb = {"gradients", "grayscale", "rgb"} & set(inputs.channels)
        if needs_rgb and not has_rgb:
            raise InputError(f"{self.path}: inputs {sorted(needs_rgb)} need the RGB images; set data.store_rgb: true")
        self._file = None
        self._pid = None

    def __len__(self) -> int:
        return self._length

    def __getstate__(self):  # an h5py handle does not survive a DataLoader worker fork / spawn
        state = self.__dict__.copy()
        state["_file"], state["_pid"] = None, None
        return state

    def _group(self):
        import h5py

        if self._file is None or self._pid != os.getpid():
            self._file = h5py.File(self.path, "r")
            self._pid = os.getpid()
        return self._file[self.split]

    def _window(self, full: tuple[int, int]) -> tuple[int, int, bool]:
        height, width = self.size
        if self.augment:
            top = int(torch.randint(0, full[0] - height + 1, ()))
            left = int(torch.randint(0, full[1] - width + 1, ()))
            return top, left, bool(torch.rand(()) < 0.5)
        return (full[0] - height) // 2, (full[1] - width) // 2, False

    def __getitem__(self, index: int) -> dict:
        group = self._group()
        ga = group["ga_inv"][index]
        scaffold_unit = unit_range(group["scaffold"][index])  # rescaled over the whole frame, as the reference
        target, target_valid = group["target_inv"][index], group["target_valid"][index]
        sparse_inv, sparse_valid = group["sparse_inv"][index], group["sparse_valid"][index]
        rgb = group["rgb"][index] if "rgb" in group else None

        full = cover_size(ga.shape, self.size)
        ga, scaffold_unit = resize_linear(ga, full), resize_linear(scaffold_unit, full)
        target_valid = resize_nearest(target_valid, full)
        target = np.where(target_valid, resize_nearest(target, full), 0)
        _, sparse_valid = resize_sparse(sparse_inv, sparse_valid, full)  # the points only feed a confidence map
        rgb = resize_linear(rgb, full) if rgb is not None else None

        top, left, flip = self._window(full)

        def cut(a):
            a = a[top:top + self.size[0], left:left + self.size[1]]
            return np.ascontiguousarray(a[:, ::-1] if flip else a)

        ga, scaffold_unit, target, target_valid = cut(ga), cut(scaffold_unit), cut(target), cut(target_valid)
        sparse_valid = cut(sparse_valid)
        rgb = cut(rgb) if rgb is not None else None
        x = normalized_inputs(self.inputs, self.stats, ga, scaffold_unit, rgb=rgb, sparse_valid=sparse_valid)
        return {
            "x": torch.from_numpy(x),
            "ga_inv": torch.from_numpy(ga.astype(np.float32))[None],
            "target_inv": torch.from_numpy(target.astype(np.float32))[None],
            "target_valid": torch.from_numpy(target_valid.astype(bool))[None],
            "index": index,
        }
