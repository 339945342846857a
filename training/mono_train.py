"""Monocular relative-depth training: MidasNet_small on visynth (and real) data with the MiDaS recipe.

    network     MidasNet_small (training.mono.MidasSmall): by default exactly MiDaS v2.1 small (timm
                tf_efficientnet_lite3, 64 features), so a checkpoint loads with `--mono midas_small:CKPT`; any
                timm encoder and a narrower decoder for CPU runs (`--mono visynth:CKPT` loads those)
    loss        scale-and-shift-invariant loss in inverse depth (least squares, or the trimmed median / MAD
                variant) + 0.5 x multiscale gradient matching over 4 scales (training.losses.ssi_loss)
    data        training.data.FrameSource for every source kind (visynth, tartanair, void, nyuv2), read
                depth-only, cached once per source in an HDF5 file named by a hash of its settings; the
                sources are mixed by per-source weights (a weighted sampler)
    augment     random scale-crops, horizontal flips, exposure and saturation jitter, sensor noise (shot +
                read noise, sim.realism) and Gaussian blur, all on the fly
    trainer     the machinery of `visynth train` (training.trainer): Lightning, AMP on GPUs, DDP, checkpoints
                (the network under `model.`), resume

Ground truth: inverse depth of pixels inside ``data.valid_range``. Pixels with no surface (depth 0) are left
out by default; a visynth source with ``no_surface: zero`` keeps them as inverse depth 0 (infinitely far),
which is how MiDaS treats sky. Only rendered data may do that: in real data (VOID, NYUv2) a 0 is a sensor
hole, not the sky.

The trivial baseline (eval-mono's comparison row) is the training set's mean inverse-depth image: every
training target, normalised by its median inverse depth, centre-cropped to ``data.train_size`` and averaged
per pixel over the frames where the pixel is valid. Checkpoints carry it (``mono_baseline``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import lightning as L
import numpy as np
import torch
from torch import nn

from visynth.base.config import dataclass_from_mapping as _from_mapping
from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.training import sml
from visynth.training.data import _pair, depth_range, load_sections
from visynth.training.data import image_size as _size
from visynth.training.inputs import cover_size, resize_linear, resize_nearest
from visynth.training.losses import ALIGNMENTS, GRADIENT_WEIGHT, MONO_GRADIENT_SCALES, TRIM_FRACTION, ssi_loss
from visynth.training.mono import IMAGENET_MEAN, IMAGENET_STD, MidasNetConfig, MidasSmall, save_midas_small
from visynth.training.trainer import (
    CheckpointConfig,
    LossModule,
    OptimConfig,
    TrainerConfig,
    _positive_float,
    build_trainer,
    read_config_file,
    read_training_checkpoint,
)


def dataclass_from_mapping(cls, mapping: Any, where: str, **loaders):
    """base.config's strict loader, with nested sections (``key=loader``) turned into their dataclasses first."""
    return _from_mapping(cls, load_sections(mapping, where, **loaders), where)


CACHE_FORMAT = "visynth-mono-cache"
CACHE_VERSION = 1
NO_SURFACE = ("exclude", "zero")
CHECKPOINT_NAME = "mono-{epoch:03d}-{step:07d}"
BASELINE_KEY = "mono_baseline"  # checkpoint entry: the training set's mean inverse-depth image (H x W)


# ------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class MonoSource:
    """One source of training frames: a training.data source kind read depth-only, with a mixing weight."""

    kind: str
    root: str
    split: str | None = None
    weight: float = 1.0  # share of the samples drawn from this source (weights are normalised)
    no_surface: str = "exclude"  # exclude | zero (visynth only: depth 0 = no surface = inverse depth 0)
    density: int = 150  # void
    splits_file: str | None = None  # nyuv2
    sequences: tuple[str, ...] | None = None  # tartanair
    max_frames: int | None = None

    def __post_init__(self) -> None:
        _positive_float(self.weight, f"data source {self.kind} ({self.root}): weight")
        if self.no_surface not in NO_SURFACE:
            raise InputError(
                f"data source {self.kind} ({self.root}): no_surface must be one of {list(NO_SURFACE)}, "
                f"got {self.no_surface!r}"
            )
        if self.no_surface == "zero" and self.kind != "visynth":
            raise InputError(
                f"data source {self.kind} ({self.root}): no_surface: zero is for rendered visynth data "
                "only (a 0 in real depth is a sensor hole, not the sky)"
            )
        from visynth.training.sources import DATASET_KINDS

        if self.kind not in DATASET_KINDS:
            raise InputError(f"data source kind {self.kind!r} is unknown; expected one of {list(DATASET_KINDS)}")
        if not isinstance(self.root, str) or not self.root:
            raise InputError(f"data source {self.kind}: 'root' must name a folder or file, got {self.root!r}")
        if self.kind in ("void", "nyuv2") and self.split is None:
            raise InputError(f"data source {self.kind} ({self.root}): 'split' is required (train or test)")
        if self.sequences is not None:
            object.__setattr__(self, "sequences", tuple(str(s) for s in self.sequences))
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"data source {self.kind}: max_frames must be a positive integer, got {self.max_frames!r}")

    def resolved(self) -> "MonoSource":
        splits_file = str(Path(self.splits_file).expanduser().resolve()) if self.splits_file else None
        return dataclasses.replace(self, root=str(Path(self.root).expanduser().resolve()), splits_file=splits_file)

    def frames(self) -> tuple[int, Any]:
        """(count, iterator) of the source's frames with ground truth (training.sources.frame_groups: no sparse
        depth is read or made)."""
        import itertools

        from visynth.training.sources import frame_groups

        options = {"density": self.density, "splits_file": self.splits_file, "sequences": self.sequences}
        groups = frame_groups(self.kind, self.root, self.split, **options)
        count = sum(g.length for g in groups)
        if self.max_frames is not None:
            count = min(count, self.max_frames)
        return count, itertools.islice(itertools.chain.from_iterable(g.frames() for g in groups), count)


@dataclass(frozen=True)
class AugmentConfig:
    """On-the-fly augmentation of training crops (each draw from the sample's own seeded stream)."""

    enabled: bool = True
    flip: bool = True
    scale: tuple[float, float] = (1.0, 1.3)  # resize by this factor range over the covering size, then crop
    exposure_ev: float = 0.5  # exposure jitter, +- EV (linear light x 2^ev)
    saturation: float = 0.2  # saturation jitter, +- fraction
    photons_at_white: tuple[float, float] | None = (300.0, 5000.0)  # shot noise range (sim.realism); None: off
    read_noise: float = 0.004  # Gaussian read noise up to this (full-scale units)
    blur_sigma: float = 1.0  # Gaussian blur up to this sigma (pixels), applied to half the samples

    def __post_init__(self) -> None:
        low, high = _pair(self.scale, "augment.scale")
        if not 0 < low <= high:
            raise InputError(f"augment.scale: expected 0 < low <= high, got {self.scale!r}")
        object.__setattr__(self, "scale", (low, high))
        for name in ("exposure_ev", "saturation", "read_noise", "blur_sigma"):
            _positive_float(getattr(self, name), f"augment.{name}", allow_zero=True)
        if self.photons_at_white is not None:
            low, high = _pair(self.photons_at_white, "augment.photons_at_white")
            if not 0 < low <= high:
                raise InputError(f"augment.photons_at_white: expected 0 < low <= high, got {self.photons_at_white!r}")
            object.__setattr__(self, "photons_at_white", (low, high))


@dataclass(frozen=True)
class MonoDataConfig:
    sources: tuple[MonoSource, ...]
    val: MonoSource | None = None
    cache_dir: str = "runs/cache"
    cache_size: tuple[int, int] | None = None  # resize frames to [H, W] before caching (None: native size)
    valid_range: tuple[float, float] = (0.1, 80.0)  # metres: ground truth used for training
    train_size: tuple[int, int] = (256, 256)  # [H, W] crops, multiples of 32
    samples_per_epoch: int | None = None  # None: the total number of training frames
    batch_size: int = 8
    num_workers: int = 2
    in_memory: bool = False  # read each cache into memory once (decoded), not frame by frame from the HDF5 file
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        if not self.sources:
            raise InputError("data.sources: at least one training source is needed")
        depth_range(self.valid_range, "data.valid_range")
        object.__setattr__(self, "valid_range", _pair(self.valid_range, "data.valid_range"))
        object.__setattr__(self, "train_size", _size(self.train_size, "data.train_size"))
        if any(v % sml.STRIDE for v in self.train_size):
            raise InputError(
                f"data.train_size: height and width must be multiples of {sml.STRIDE}, got {list(self.train_size)}"
            )
        if self.cache_size is not None:
            object.__setattr__(self, "cache_size", _size(self.cache_size, "data.cache_size"))
        for name, minimum in (("batch_size", 2), ("num_workers", 0)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
                raise InputError(f"data.{name}: expected an integer >= {minimum}, got {value!r}")
        if not isinstance(self.in_memory, bool):
            raise InputError(f"data.in_memory: expected true or false, got {self.in_memory!r}")
        count = self.samples_per_epoch
        if count is not None and (not isinstance(count, int) or isinstance(count, bool) or count < 1):
            raise InputError(f"data.samples_per_epoch: expected a positive integer, got {count!r}")

    @classmethod
    def from_mapping(cls, mapping: Any, where: str) -> "MonoDataConfig":
        def source(what):
            return lambda v: dataclass_from_mapping(MonoSource, v, f"{where}: {what}")

        def sources(value):
            if not isinstance(value, list):
                raise InputError(f"{where}: data.sources: expected a list of sources, got {type(value).__name__}")
            return tuple(source(f"data.sources[{i}]")(v) for i, v in enumerate(value))

        return dataclass_from_mapping(
            cls,
            mapping,
            f"{where}: data",
            sources=sources,
            val=source("data.val"),
            augment=lambda v: dataclass_from_mapping(AugmentConfig, v, f"{where}: data.augment"),
        )


@dataclass(frozen=True)
class MonoModelConfig:
    encoder: str = sml.ENCODER_NAME  # any timm model name; the default is MiDaS-small's
    features: int = sml.FEATURES  # decoder width (64 = MiDaS-small)
    encoder_weights: str | None = None  # a local timm ImageNet state dict for the encoder
    init_weights: str | None = None  # start from a MiDaS-small file / train-mono checkpoint (fine-tuning)

    def __post_init__(self) -> None:
        self.network()
        for name in ("encoder_weights", "init_weights"):
            value = getattr(self, name)
            if value is not None:
                path = Path(value).expanduser().resolve()
                if not path.is_file():
                    raise InputError(f"model.{name}: {path}: file not found")
                object.__setattr__(self, name, str(path))

    def network(self) -> MidasNetConfig:
        return MidasNetConfig(self.encoder, self.features)


@dataclass(frozen=True)
class LossConfig:
    # trimmed (median / MAD, trimmed 20 %): every image weighs the same, as in AbsRel | ls (least-squares scale and
    # shift on raw inverse depth: close-ups outweigh far views, and from random weights it stays at the mean layout)
    alignment: str = "trimmed"
    gradient_weight: float = GRADIENT_WEIGHT
    gradient_scales: int = MONO_GRADIENT_SCALES
    trim: float = TRIM_FRACTION

    def __post_init__(self) -> None:
        if self.alignment not in ALIGNMENTS:
            raise InputError(f"loss.alignment: expected one of {list(ALIGNMENTS)}, got {self.alignment!r}")
        _positive_float(self.gradient_weight, "loss.gradient_weight", allow_zero=True)
        if not isinstance(self.gradient_scales, int) or self.gradient_scales < 1:
            raise InputError(f"loss.gradient_scales: expected a positive integer, got {self.gradient_scales!r}")
        if not 0 <= self.trim < 1:
            raise InputError(f"loss.trim: expected 0 <= trim < 1, got {self.trim!r}")


@dataclass(frozen=True)
class MonoTrainConfig:
    data: MonoDataConfig
    model: MonoModelConfig = field(default_factory=MonoModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=lambda: OptimConfig(lr=1e-4, step_epochs=10))
    trainer: TrainerConfig = field(default_factory=lambda: TrainerConfig(out_dir="runs/mono"))
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    seed: int = 0
    source: str = "config"

    @classmethod
    def from_mapping(cls, mapping: Any, source: str) -> "MonoTrainConfig":
        if not isinstance(mapping, dict) or "data" not in mapping:
            raise InputError(f"{source}: expected a mapping with at least a 'data:' section")
        trainer = {"out_dir": "runs/mono", **(mapping.get("trainer") or {})}
        optim = {"lr": 1e-4, "step_epochs": 10, **(mapping.get("optim") or {})}
        return dataclass_from_mapping(
            cls,
            {**mapping, "trainer": trainer, "optim": optim, "source": source},
            source,
            data=lambda v: MonoDataConfig.from_mapping(v, source),
            model=lambda v: dataclass_from_mapping(MonoModelConfig, v, f"{source}: model"),
            loss=lambda v: dataclass_from_mapping(LossConfig, v, f"{source}: loss"),
            optim=lambda v: dataclass_from_mapping(OptimConfig, v, f"{source}: optim"),
            trainer=lambda v: dataclass_from_mapping(TrainerConfig, v, f"{source}: trainer"),
            checkpoint=lambda v: dataclass_from_mapping(CheckpointConfig, v, f"{source}: checkpoint"),
        )


def load_mono_config(path: str | os.PathLike) -> MonoTrainConfig:
    return read_config_file(path, "train-mono config file", MonoTrainConfig.from_mapping)


# ------------------------------------------------------------------------------------------- cache


def target_inverse(
    depth_m: np.ndarray, valid_range: tuple[float, float], no_surface: str
) -> tuple[np.ndarray, np.ndarray]:
    """Ground truth metres -> (inverse depth, validity): valid inside the range; depth 0 with no_surface 'zero'
    is valid with inverse depth 0."""
    depth = np.asarray(depth_m, np.float32)
    valid = (depth > valid_range[0]) & (depth < valid_range[1])
    inverse = np.zeros(depth.shape, np.float32)
    inverse[valid] = 1.0 / depth[valid]
    if no_surface == "zero":
        valid |= depth == 0
    return inverse, valid


def mono_cache_path(
    cache_dir: str | os.PathLike,
    source: MonoSource,
    size: tuple[int, int] | None,
    valid_range: tuple[float, float],
    seed: int,
) -> Path:
    spec = {
        "format": CACHE_FORMAT,
        "version": CACHE_VERSION,
        "source": dataclasses.asdict(source.resolved()),
        "no_surface": source.no_surface,
        "size": list(size) if size else None,
        "valid_range": list(valid_range),
        "seed": seed,
    }
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return Path(cache_dir).expanduser().resolve() / f"mono-cache-{digest}.h5"


def build_mono_cache(source: MonoSource, cache_dir, size, valid_range, seed: int = 0, progress: bool = True) -> Path:
    """RGB + ground-truth inverse depth + validity of every frame of ``source`` in one HDF5 file (reused while
    the settings are unchanged). A source whose frames hold no valid ground truth at all is refused."""
    import h5py
    from tqdm import tqdm

    from visynth.base.io import atomic_path

    path = mono_cache_path(cache_dir, source, size, valid_range, seed)
    if path.is_file():
        return path
    n, frames = source.frames()
    if n == 0:
        raise InputError(f"{source.root}: the {source.kind} source has no frames")
    path.parent.mkdir(parents=True, exist_ok=True)
    empty = 0
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"], f.attrs["version"] = CACHE_FORMAT, CACHE_VERSION
        f.attrs["source"] = json.dumps(dataclasses.asdict(source), default=str)
        bar = tqdm(total=n, desc=f"cache {source.kind}:{Path(source.root).name}", unit="frame", disable=not progress)
        for k, frame in enumerate(frames):
            sample = frame.sample
            shape = size or (sample.height, sample.width)
            if k == 0:
                f.create_dataset("rgb", (n, *shape, 3), np.uint8, chunks=(1, *shape, 3), compression="lzf")
                f.create_dataset("inv", (n, *shape), np.float32, chunks=(1, *shape), compression="lzf")
                f.create_dataset("valid", (n, *shape), bool, chunks=(1, *shape), compression="lzf")
                f.create_dataset("names", (n,), h5py.string_dtype())
            elif shape != f["inv"].shape[1:]:
                raise InputError(
                    f"{sample.name}: frame is {sample.width}x{sample.height} but earlier frames of "
                    f"{source.root} are {f['inv'].shape[2]}x{f['inv'].shape[1]}; set data.cache_size"
                )
            inverse, valid = target_inverse(sample.depth_gt_m, valid_range, source.no_surface)
            valid = resize_nearest(valid, shape)
            f["inv"][k] = np.where(valid, resize_nearest(inverse, shape), 0)
            f["valid"][k] = valid
            f["rgb"][k] = resize_linear(sample.rgb, shape)
            f["names"][k] = sample.name
            empty += int(not valid.any())
            bar.update()
        bar.close()
        if empty == n:
            raise InputError(
                f"{source.root}: none of the {n} {source.kind} frames has ground-truth depth inside "
                f"{list(valid_range)} m; monocular training needs ground truth"
            )
        f.attrs["empty_frames"] = empty
        f.attrs["complete"] = True
    return path


# ------------------------------------------------------------------------------------------- dataset


def _augment_rgb(rgb: np.ndarray, aug: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Exposure, saturation, sensor noise (sim.realism, in linear light) and blur."""
    from visynth.sim.realism import RealismSettings, expose, srgb_to_linear

    photons = float(rng.uniform(*aug.photons_at_white)) if aug.photons_at_white else None
    settings = RealismSettings(
        exposure_ev=float(rng.uniform(-aug.exposure_ev, aug.exposure_ev)),
        photons_at_white=photons,
        read_noise=float(rng.uniform(0, aug.read_noise)),
    )
    linear = srgb_to_linear(rgb)
    if aug.saturation > 0:
        gray = linear.mean(axis=2, keepdims=True)
        linear = gray + (linear - gray) * (1.0 + rng.uniform(-aug.saturation, aug.saturation))
    out = expose(np.clip(linear, 0, None), settings, rng)
    if aug.blur_sigma > 0 and rng.random() < 0.5:
        sigma = rng.uniform(0.3, aug.blur_sigma) if aug.blur_sigma > 0.3 else aug.blur_sigma
        out = cv2.GaussianBlur(out, (0, 0), float(sigma))
    return out


def to_network_input(rgb: np.ndarray) -> torch.Tensor:
    """H x W x 3 uint8 -> 3 x H x W ImageNet-normalised float32 (MiDaS's input)."""
    x = (rgb.astype(np.float32) / 255.0 - np.float32(IMAGENET_MEAN)) / np.float32(IMAGENET_STD)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(2, 0, 1)))


class MonoFrames(torch.utils.data.Dataset):
    """Frames of one or more mono caches -> dicts of x (3 x h x w), target_inv, target_valid (1 x h x w).

    augment: a random scale-crop, flip and the photometric augmentation, drawn from stream(seed, epoch, index);
    otherwise a centre crop of the covering size.
    """

    def __init__(
        self,
        paths: list[Path],
        size: tuple[int, int],
        augment: AugmentConfig | None = None,
        seed: int = 0,
        in_memory: bool = False,
    ) -> None:
        import h5py

        self.paths = [Path(p) for p in paths]
        self.size = tuple(size)
        self.augment = augment if augment is not None and augment.enabled else None
        self.seed = seed
        self.in_memory = in_memory
        self._arrays: dict = {}  # with in_memory: cache index -> (rgb, inv, valid), decoded once per process
        self.epoch = 0
        self.lengths = []
        for path in self.paths:
            with h5py.File(path, "r") as f:
                if f.attrs.get("format") != CACHE_FORMAT or not f.attrs.get("complete", False):
                    raise InputError(f"{path}: not a complete visynth mono cache")
                self.lengths.append(int(f["inv"].shape[0]))
        self.offsets = np.cumsum([0] + self.lengths)
        self._files: dict = {}
        self._pid = None

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_files"], state["_pid"], state["_arrays"] = {}, None, {}
        return state

    def _file(self, k: int):
        import h5py

        if self._pid != os.getpid():
            self._files, self._pid = {}, os.getpid()
        if k not in self._files:
            self._files[k] = h5py.File(self.paths[k], "r")
        return self._files[k]

    def source_of(self, index: int) -> tuple[int, int]:
        k = int(np.searchsorted(self.offsets, index, side="right") - 1)
        return k, int(index - self.offsets[k])

    def raw(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k, i = self.source_of(index)
        if not self.in_memory:
            f = self._file(k)
            return f["rgb"][i], f["inv"][i], f["valid"][i]
        if k not in self._arrays:
            f = self._file(k)
            self._arrays[k] = (f["rgb"][:], f["inv"][:], f["valid"][:])
        rgb, inv, valid = self._arrays[k]
        return rgb[i], inv[i], valid[i]

    def __getitem__(self, index: int) -> dict:
        rgb, inv, valid = self.raw(index)
        full = cover_size(inv.shape, self.size)
        height, width = self.size
        if self.augment is not None:
            rng = stream(self.seed, "mono-augment", str(self.epoch), str(index))
            factor = rng.uniform(*self.augment.scale)
            full = (max(height, int(round(full[0] * factor))), max(width, int(round(full[1] * factor))))
            top, left = int(rng.integers(0, full[0] - height + 1)), int(rng.integers(0, full[1] - width + 1))
            flip = self.augment.flip and bool(rng.random() < 0.5)
        else:
            rng, top, left, flip = None, (full[0] - height) // 2, (full[1] - width) // 2, False
        rgb = resize_linear(rgb, full)
        valid = resize_nearest(valid, full)
        inv = np.where(valid, resize_nearest(inv, full), 0)

        def cut(a):
            a = a[top : top + height, left : left + width]
            return np.ascontiguousarray(a[:, ::-1] if flip else a)

        rgb, inv, valid = cut(rgb), cut(inv), cut(valid)
        if rng is not None:
            rgb = _augment_rgb(rgb, self.augment, rng)
        return {
            "x": to_network_input(rgb),
            "target_inv": torch.from_numpy(inv.astype(np.float32))[None],
            "target_valid": torch.from_numpy(valid.astype(bool))[None],
            "index": index,
        }


def mean_inverse_depth_image(frames: MonoFrames, progress: bool = False) -> np.ndarray:
    """The trivial baseline: per-pixel mean of median-normalised target inverse depth over centre crops."""
    from tqdm import tqdm

    total = np.zeros(frames.size, np.float64)
    count = np.zeros(frames.size, np.float64)
    plain = MonoFrames(frames.paths, frames.size, augment=None, in_memory=frames.in_memory)
    for index in tqdm(range(len(plain)), desc="mean inverse depth", disable=not progress):
        item = plain[index]
        inv, valid = item["target_inv"][0].numpy(), item["target_valid"][0].numpy()
        positive = valid & (inv > 0)
        if not positive.any():
            continue
        total += np.where(valid, inv / np.median(inv[positive]), 0)
        count += valid
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    fill = float(np.mean(mean[count > 0])) if np.any(count > 0) else 1.0
    return np.where(count > 0, mean, fill).astype(np.float32)


# ------------------------------------------------------------------------------------------- Lightning


class MonoDataModule(L.LightningDataModule):
    def __init__(self, config: MonoTrainConfig, progress: bool = True) -> None:
        super().__init__()
        self.config = config
        self.progress = progress
        self.train_paths: list[Path] = []
        self.val_path: Path | None = None
        self.baseline: np.ndarray | None = None
        self.train_set = self.val_set = None

    def prepare_data(self) -> None:
        d = self.config.data
        build = lambda s: build_mono_cache(s, d.cache_dir, d.cache_size, d.valid_range, self.config.seed, self.progress)  # noqa: E731
        self.train_paths = [build(s) for s in d.sources]
        self.val_path = build(d.val) if d.val is not None else None

    def setup(self, stage: str | None = None) -> None:
        if not self.train_paths:
            d = self.config.data
            self.train_paths = [
                mono_cache_path(d.cache_dir, s, d.cache_size, d.valid_range, self.config.seed) for s in d.sources
            ]
            if d.val is not None:
                self.val_path = mono_cache_path(d.cache_dir, d.val, d.cache_size, d.valid_range, self.config.seed)
        d = self.config.data
        self.train_set = MonoFrames(self.train_paths, d.train_size, d.augment, self.config.seed, d.in_memory)
        if self.val_path is not None:
            self.val_set = MonoFrames([self.val_path], d.train_size, augment=None, in_memory=d.in_memory)
        if self.baseline is None:
            self.baseline = mean_inverse_depth_image(self.train_set, self.progress)

    def sampler(self):
        weights = []
        for source, length in zip(self.config.data.sources, self.train_set.lengths):
            weights += [source.weight / length] * length
        count = self.config.data.samples_per_epoch or len(self.train_set)
        generator = torch.Generator().manual_seed(self.config.seed)
        return torch.utils.data.WeightedRandomSampler(weights, count, replacement=True, generator=generator)

    def _loader(self, dataset, sampler=None):
        workers = self.config.data.num_workers
        return torch.utils.data.DataLoader(
            dataset,
            batch_size=self.config.data.batch_size,
            sampler=sampler,
            num_workers=workers,
            # Workers copy the dataset when an epoch's iteration starts; persistent ones would keep the first
            # epoch's copy, so the epoch on_train_epoch_start sets (new crops and noise) would never reach them.
            persistent_workers=False,
            drop_last=sampler is not None,
            pin_memory=torch.cuda.is_available(),
        )

    def train_dataloader(self):
        self.train_set.epoch = self.trainer.current_epoch if self.trainer is not None else 0
        return self._loader(self.train_set, self.sampler())

    def val_dataloader(self):
        return self._loader(self.val_set) if self.val_set is not None else []


def aligned_absrel(pred: torch.Tensor, target_inv: torch.Tensor, valid: torch.Tensor, max_depth: float) -> torch.Tensor:
    """Per image: LS scale / shift in inverse depth, then mean |d - g| / g over pixels with a surface (batch mean)."""
    from visynth.training.losses import fit_scale_shift_batch

    pred, target_inv, valid = pred.float(), target_inv.float(), valid & (target_inv > 0)
    scale, shift = fit_scale_shift_batch(pred, target_inv, valid)
    aligned = (scale[:, None, None] * pred + shift[:, None, None]).clamp_min(1.0 / max_depth)
    rel = torch.where(valid, (target_inv / aligned - 1).abs(), 0)  # |d - g| / g with d = 1/aligned, g = 1/target
    return (rel.sum((1, 2)) / valid.sum((1, 2)).clamp_min(1)).mean()


class MonoModule(LossModule):
    """MidasNet_small (``self.model``, the only parameters: the official layout under ``model.``) + SSI loss."""

    depth_term = "ssi"

    def __init__(self, config: MonoTrainConfig) -> None:
        super().__init__()
        m = config.model
        self.model = MidasSmall(m.network(), encoder_weights=m.encoder_weights)
        if m.init_weights is not None:
            init_from(self.model, Path(m.init_weights))
        else:
            # From scratch, the head's final ReLU sees a near-constant negative input and every pixel starts dead
            # (zero output, zero gradient); a positive bias starts it in the live range.
            nn.init.constant_(self.model.scratch.output_conv[4].bias, 1.0)
        self.loss = config.loss
        self.optim = config.optim
        self.max_depth = config.data.valid_range[1]
        self.save_hyperparameters(
            {
                "mono": {
                    "network": m.network().to_dict(),
                    "input_bound": max(config.data.train_size),
                    "train_size": list(config.data.train_size),
                    "valid_range": list(config.data.valid_range),
                },
                "loss": dataclasses.asdict(config.loss),
                "optim": dataclasses.asdict(config.optim),
            }
        )

    def forward(self, x):
        return self.model(x)

    def _losses(self, batch):
        pred = self.model(batch["x"])
        terms = ssi_loss(
            pred,
            batch["target_inv"][:, 0],
            batch["target_valid"][:, 0],
            self.loss.alignment,
            self.loss.gradient_weight,
            self.loss.gradient_scales,
            self.loss.trim,
        )
        return pred, terms

    def validation_step(self, batch, batch_idx):
        pred, terms = self._losses(batch)
        absrel = aligned_absrel(pred, batch["target_inv"][:, 0], batch["target_valid"][:, 0], self.max_depth)
        self.log_validation(terms, batch["x"].shape[0], {"val/absrel": absrel}, prog_bar=("val/absrel",))

    def on_train_epoch_start(self) -> None:
        # The augmentation draws from stream(seed, epoch, index): a new epoch must reach the dataset before this
        # epoch's loader iterator (and its workers, which are not persistent) is made, or every epoch would
        # repeat the first one's crops and noise.
        train_set = getattr(getattr(self.trainer, "datamodule", None), "train_set", None)
        if train_set is not None:
            train_set.epoch = self.current_epoch

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        baseline = getattr(getattr(self.trainer, "datamodule", None), "baseline", None)
        if baseline is not None:
            checkpoint[BASELINE_KEY] = torch.from_numpy(np.asarray(baseline, np.float32))


def init_from(network: MidasSmall, path: Path) -> None:
    """Start from a MiDaS-small file or a train-mono checkpoint of the same architecture (strict)."""
    from visynth.training.mono import _train_mono_checkpoint

    raw = sml.read_checkpoint(path) if path.suffix == ".ckpt" else sml.read_weights_file(path, "MiDaS-small weights")
    state = _train_mono_checkpoint(raw) or raw
    sml.load_state_strict(network, state, path, f"MidasNet_small ({network.config.encoder})")


def read_baseline(path: str | os.PathLike) -> np.ndarray | None:
    """The trivial baseline image a train-mono checkpoint carries (None if it has none)."""
    checkpoint = sml.read_checkpoint(path)
    value = checkpoint.get(BASELINE_KEY)
    return value.numpy().astype(np.float32) if torch.is_tensor(value) else None


@dataclass(frozen=True)
class MonoTrainResult:
    checkpoints: tuple[Path, ...]
    exported: Path | None  # midas_small.pt (official layout) when the architecture is MiDaS-small's
    epoch: int
    global_step: int
    log_dir: Path | None
    is_global_zero: bool = True


def check_mono_resume(path: str | os.PathLike, config: MonoModelConfig) -> Path:
    from visynth.training.mono import load_visynth_mono

    path = Path(path)
    read_training_checkpoint(path, "model.init_weights")
    network, _ = load_visynth_mono(path)
    if network.config != config.network():
        raise InputError(
            f"{path}: the checkpoint's network is {network.config}; the config asks for {config.network()}"
        )
    return path


def run_mono_training(
    config: MonoTrainConfig, resume: str | os.PathLike | None = None, progress: bool | None = None
) -> MonoTrainResult:
    progress = config.trainer.progress_bar if progress is None else progress
    L.seed_everything(config.seed, workers=True, verbose=False)
    if resume is not None:
        check_mono_resume(resume, config.model)
    datamodule = MonoDataModule(config, progress=progress)
    if not any(key in os.environ for key in ("LOCAL_RANK", "RANK", "SLURM_PROCID")):
        datamodule.prepare_data()  # before any process group: errors end cleanly, no DDP barrier times out
    module = MonoModule(config)
    trainer = build_trainer(config, filename=CHECKPOINT_NAME)
    trainer.fit(module, datamodule=datamodule, ckpt_path=str(resume) if resume is not None else None, weights_only=True)
    out = Path(config.trainer.out_dir)
    kept = tuple(sorted((out / "checkpoints").glob("*.ckpt")))
    exported = None
    if trainer.is_global_zero and config.model.network().is_official:
        trained_by = {"command": "visynth train-mono", "seed": config.seed, "global_step": trainer.global_step}
        exported = save_midas_small(module.model, out / "midas_small.pt", trained_by=trained_by)
    return MonoTrainResult(
        kept,
        exported,
        trainer.current_epoch,
        trainer.global_step,
        Path(trainer.log_dir) if trainer.log_dir else None,
        trainer.is_global_zero,
    )
