"""The `data:` section of a training config (``DataConfig``): where the frames come from (training.sources), the
monocular estimator (training.mono.spec.MonoChoice), the cache folder (training.cache), the training crop size and the
loader settings. Every key is checked (base.config)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.training.align import DepthRange
from visynth.training.mono.spec import MonoChoice
from visynth.training.sml import STRIDE
from visynth.training.sources import SourceConfig


def load_sections(mapping: Any, where: str, **loaders) -> dict:
    """A config mapping with its nested sections (``key=loader``) already turned into their dataclasses."""
    if mapping is None:
        mapping = {}
    if not isinstance(mapping, Mapping):
        raise InputError(f"{where}: expected a mapping of settings, got {type(mapping).__name__}")
    return {k: loaders[k](v) if k in loaders and v is not None else v for k, v in mapping.items()}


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


def image_size(value: Any, what: str) -> tuple[int, int]:
    height, width = _pair(value, what, kind=lambda v: v)
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (height, width)):
        raise InputError(f"{what}: expected [height, width] as positive integers, got {value!r}")
    return height, width


@dataclass(frozen=True)
class DataConfig:
    """The `data:` section of a training config."""

    train: SourceConfig
    val: SourceConfig | None = None
    mono: MonoChoice = field(default_factory=MonoChoice)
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
        def load(section, kind):
            return lambda v: dataclass_from_mapping(kind, v, f"{where}: data.{section}")

        values = load_sections(
            mapping,
            f"{where}: data",
            train=load("train", SourceConfig),
            val=load("val", SourceConfig),
            mono=load("mono", MonoChoice),
        )
        return dataclass_from_mapping(cls, values, f"{where}: data")

    def __post_init__(self) -> None:
        if not isinstance(self.train, SourceConfig):
            raise InputError("data.train: a source is required (kind, root, ...)")
        depth_range(self.valid_range, "data.valid_range")
        object.__setattr__(self, "valid_range", _pair(self.valid_range, "data.valid_range"))
        object.__setattr__(self, "train_size", image_size(self.train_size, "data.train_size"))
        if any(v % STRIDE for v in self.train_size):
            raise InputError(
                f"data.train_size: height and width must be multiples of {STRIDE}, got {list(self.train_size)}"
            )
        if not isinstance(self.batch_size, int) or isinstance(self.batch_size, bool) or self.batch_size < 1:
            raise InputError(f"data.batch_size: expected a positive integer, got {self.batch_size!r}")
        cells = (self.train_size[0] // STRIDE) * (self.train_size[1] // STRIDE)
        if self.batch_size * cells < 2:
            raise InputError(
                f"data: batch_size {self.batch_size} of {list(self.train_size)} crops leaves BatchNorm "
                f"one value per channel at the encoder's 1/{STRIDE} level; use batch_size >= 2 or a "
                "larger crop"
            )
        if self.cache_size is not None:
            object.__setattr__(self, "cache_size", image_size(self.cache_size, "data.cache_size"))
        if not isinstance(self.num_workers, int) or self.num_workers < 0:
            raise InputError(f"data.num_workers: expected an integer >= 0, got {self.num_workers!r}")

    def splits(self) -> tuple[tuple[str, SourceConfig], ...]:
        out = [("train", self.train)]
        if self.val is not None:
            out.append(("val", self.val))
        return tuple(out)
