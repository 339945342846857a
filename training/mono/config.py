"""train-mono's settings: the config file's sections as validated dataclasses (``load_mono_config``)."""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from visynth.base.checks import positive_number
from visynth.base.config import dataclass_from_mapping as _from_mapping
from visynth.base.errors import InputError
from visynth.training import sml
from visynth.training.data import _pair, depth_range, load_sections
from visynth.training.data import image_size as _size
from visynth.training.losses import ALIGNMENTS, GRADIENT_WEIGHT, MONO_GRADIENT_SCALES, TRIM_FRACTION
from visynth.training.mono.network import MidasNetConfig
from visynth.training.sources import SourceConfig
from visynth.training.trainer import CheckpointConfig, OptimConfig, TrainerConfig, read_config_file


def dataclass_from_mapping(cls, mapping: Any, where: str, **loaders):
    """base.config's strict loader, with nested sections (``key=loader``) turned into their dataclasses first."""
    return _from_mapping(cls, load_sections(mapping, where, **loaders), where)


NO_SURFACE = ("exclude", "zero")


@dataclass(frozen=True)
class MonoSource(SourceConfig):
    """One source of training frames: a training.sources ``SourceConfig`` read for RGB and ground truth only (no
    ``sparse``), with a mixing weight."""

    reads_sparse: ClassVar[bool] = False

    weight: float = 1.0  # share of the samples drawn from this source (weights are normalised)
    no_surface: str = "exclude"  # exclude | zero (visynth only: depth 0 = no surface = inverse depth 0)

    def __post_init__(self) -> None:
        super().__post_init__()
        positive_number(self.weight, f"data source {self.kind} ({self.root}): weight")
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

    def frames(self) -> tuple[int, Any]:
        """(count, iterator) of the source's frames with ground truth (``SourceConfig.groups``: no sparse depth is
        read or made)."""
        groups = self.groups()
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
            positive_number(getattr(self, name), f"augment.{name}", allow_zero=True)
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
        positive_number(self.gradient_weight, "loss.gradient_weight", allow_zero=True)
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

    def __post_init__(self) -> None:
        if self.optim.temporal_weight:
            raise InputError(f"{self.source}: optim.temporal_weight is the SML's (visynth train); train-mono has none")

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
