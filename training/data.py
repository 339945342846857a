"""The `data:` section of a training config (``DataConfig``): where the frames come from (training.sources), the
monocular estimator (training.mono.spec.MonoChoice), the cache folder (training.cache), the training crop size and the
loader settings. Every key is checked (base.config).

Training for robustness to a change of sparse source (issue 28 §3):

    data.train.sparse   one source (a stored set or a recipe), or a list of them with weights; each training sample
                        draws one source by weight (``SparseMix``). Each source is cached as its own training split.
    data.robust         point dropout (keep a random fraction in ``keep``), multiplicative depth noise and
                        outliers, applied to the training split's sparse points per sample (``RobustConfig``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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
class SparseChoiceWeight:
    """One entry of a ``data.train.sparse`` list: a sparse source and its weight (relative, > 0)."""

    source: str
    weight: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.source, str) or not self.source:
            raise InputError(
                f"expected a sparse source (a stored set or a recipe PATTERN:POINTS[:SOURCE]), got {self.source!r}"
            )
        if isinstance(self.weight, bool) or not isinstance(self.weight, (int, float)) or not self.weight > 0:
            raise InputError(f"sparse source {self.source!r}: weight must be a number > 0, got {self.weight!r}")
        object.__setattr__(self, "weight", float(self.weight))


def parse_sparse_mix(value: Any, where: str) -> tuple[SparseChoiceWeight, ...]:
    """``data.train.sparse`` as a list: each entry a source text (weight 1) or {source, weight}."""
    if not isinstance(value, (list, tuple)) or not value:
        raise InputError(f"{where}: expected a non-empty list of sparse sources, got {value!r}")
    entries = []
    for k, item in enumerate(value):
        item = {"source": item} if isinstance(item, str) else item
        entries.append(dataclass_from_mapping(SparseChoiceWeight, item, f"{where}[{k}]"))
    names = [e.source for e in entries]
    if len(set(names)) != len(names):
        raise InputError(f"{where}: a source is listed twice in {names}; give it one weight")
    return tuple(entries)


def _fraction(value: Any, what: str, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{what}: expected a number, got {value!r}")
    if not (0 < value <= 1 if low_open else 0 <= value <= 1):
        raise InputError(f"{what}: expected a number in {'(0' if low_open else '[0'}, 1], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RobustConfig:
    """Per-sample perturbations of the training split's sparse points (the default changes nothing).

    keep            [min, max]: keep a random fraction, uniform in this range, of each frame's points (the issue's
                    30-100 %: [0.3, 1.0])
    noise           relative depth noise: each point's depth times exp(noise * N(0, 1))
    outliers        the fraction of kept points whose depth is replaced by depth times a factor drawn log-uniformly
                    from ``outlier_range`` (a wrong match or a bad triangulation)
    outlier_range   [low, high] factors, low < 1 < high; a draw is below or above 1 with equal odds
    """

    keep: tuple[float, float] = (1.0, 1.0)
    noise: float = 0.0
    outliers: float = 0.0
    outlier_range: tuple[float, float] = (0.5, 2.0)

    def __post_init__(self) -> None:
        low, high = _pair(self.keep, "data.robust.keep")
        _fraction(low, "data.robust.keep[0]", low_open=True), _fraction(high, "data.robust.keep[1]", low_open=True)
        if low > high:
            raise InputError(f"data.robust.keep: expected [min, max] with min <= max, got {list(self.keep)}")
        object.__setattr__(self, "keep", (low, high))
        if isinstance(self.noise, bool) or not isinstance(self.noise, (int, float)) or not 0 <= self.noise <= 1:
            raise InputError(f"data.robust.noise: expected a relative sd in [0, 1], got {self.noise!r}")
        object.__setattr__(self, "noise", float(self.noise))
        object.__setattr__(self, "outliers", _fraction(self.outliers, "data.robust.outliers"))
        low, high = _pair(self.outlier_range, "data.robust.outlier_range")
        if not 0 < low < 1 < high:
            raise InputError(
                "data.robust.outlier_range: expected [low, high] with 0 < low < 1 < high, "
                f"got {list(self.outlier_range)}"
            )
        object.__setattr__(self, "outlier_range", (low, high))

    @property
    def active(self) -> bool:
        return self.keep != (1.0, 1.0) or self.noise > 0 or self.outliers > 0

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    def describe(self) -> str:
        if not self.active:
            return "none"
        parts = []
        if self.keep != (1.0, 1.0):
            parts.append(f"keep {self.keep[0]:.0%}-{self.keep[1]:.0%} of the points")
        if self.noise > 0:
            parts.append(f"depth noise {self.noise:.1%}")
        if self.outliers > 0:
            parts.append(f"{self.outliers:.1%} outliers x{self.outlier_range[0]:g}..x{self.outlier_range[1]:g}")
        return ", ".join(parts)

    def perturb(
        self, depth_m: np.ndarray, valid: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sample's sparse depth (metres, 0 where invalid) after dropout, noise and outliers."""
        depth = np.where(valid, depth_m, 0).astype(np.float32)
        valid = valid.copy()
        rows, cols = np.nonzero(valid)
        n = rows.size
        if n == 0:
            return depth, valid
        keep = rng.uniform(*self.keep)
        kept = rng.permutation(n)[: max(1, int(round(keep * n)))] if keep < 1 else np.arange(n)
        dropped = np.setdiff1d(np.arange(n), kept)
        valid[rows[dropped], cols[dropped]] = False
        depth[rows[dropped], cols[dropped]] = 0
        r, c = rows[kept], cols[kept]
        values = depth[r, c].astype(np.float64)
        if self.noise > 0:
            values = values * np.exp(self.noise * rng.standard_normal(values.size))
        if self.outliers > 0:
            hit = rng.random(values.size) < self.outliers
            low, high = np.log(self.outlier_range)
            # Below or above 1 with equal odds, log-uniform on each side.
            factors = np.where(
                rng.random(values.size) < 0.5, rng.uniform(low, 0, values.size), rng.uniform(0, high, values.size)
            )
            values = np.where(hit, values * np.exp(factors), values)
        depth[r, c] = values.astype(np.float32)
        return depth, valid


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
    # data.train.sparse as a list (one source drawn per sample); empty: train.sparse alone.
    train_mix: tuple[SparseChoiceWeight, ...] = ()
    robust: RobustConfig = field(default_factory=RobustConfig)
    # The stand-in's errors drawn this many times per training frame (seeds seed .. seed + N - 1); each sample
    # reads one and fits GA and scaffolding on it again. 1: the one draw every epoch sees.
    mono_draws: int = 1
    # [low, high]: each training sample's scene scaled by a factor drawn log-uniformly in it (every depth, and the
    # frame pair's translation); [1, 1]: off. The monocular map's errors and the scaffolding are ratios, so only
    # the absolute depths the network sees change: it cannot lean on the training rooms' sizes.
    scene_scale: tuple[float, float] = (1.0, 1.0)

    @classmethod
    def from_mapping(cls, mapping: Any, where: str) -> "DataConfig":
        def load(section, kind):
            return lambda v: dataclass_from_mapping(kind, v, f"{where}: data.{section}")

        def load_train(value):
            if isinstance(value, Mapping) and isinstance(value.get("sparse"), (list, tuple)):
                mix = parse_sparse_mix(value["sparse"], f"{where}: data.train.sparse")
                return dataclass_from_mapping(
                    SourceConfig, {**value, "sparse": mix[0].source}, f"{where}: data.train"
                ), mix
            return load("train", SourceConfig)(value), ()

        values = load_sections(
            mapping,
            f"{where}: data",
            train=load_train,
            val=load("val", SourceConfig),
            mono=load("mono", MonoChoice),
            robust=load("robust", RobustConfig),
        )
        if "train_mix" in values:
            raise InputError(f"{where}: data.train_mix is not a key; give data.train.sparse as a list")
        if "train" in values and isinstance(values["train"], tuple):
            values["train"], mix = values["train"]
            if len(mix) > 1:
                values["train_mix"] = mix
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
        if not isinstance(self.robust, RobustConfig):
            raise InputError("data.robust: expected a mapping (keep, noise, outliers, outlier_range)")
        if not isinstance(self.mono_draws, int) or isinstance(self.mono_draws, bool) or self.mono_draws < 1:
            raise InputError(f"data.mono_draws: expected a positive integer, got {self.mono_draws!r}")
        if self.mono_draws > 1 and self.mono.name != "simulated":
            raise InputError(
                f"data.mono_draws: {self.mono_draws} draws need the stand-in (data.mono: simulated), whose seed draws "
                f"its errors; {self.mono.name!r} gives one map per frame"
            )
        low, high = _pair(self.scene_scale, "data.scene_scale")
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= 1 <= high):
            raise InputError(
                f"data.scene_scale: expected [low, high] with 0 < low <= 1 <= high, got {list(self.scene_scale)}"
            )
        object.__setattr__(self, "scene_scale", (low, high))
        object.__setattr__(self, "train_mix", tuple(self.train_mix))
        if self.train_mix and self.train_mix[0].source != self.train.sparse:
            raise InputError(
                f"data.train_mix starts with {self.train_mix[0].source!r} but data.train.sparse is "
                f"{self.train.sparse!r}"
            )

    def train_sources(self) -> tuple[tuple[str, SourceConfig, float], ...]:
        """(cache split, source, weight) per training source: ``train`` first, then ``train.1``, ``train.2``, ..."""
        if not self.train_mix:
            return (("train", self.train, 1.0),)
        return tuple(
            ("train" if k == 0 else f"train.{k}", dataclasses.replace(self.train, sparse=entry.source), entry.weight)
            for k, entry in enumerate(self.train_mix)
        )

    def sparse_record(self) -> list[dict]:
        """What the checkpoint records of the training sources: [{source, weight}] (weights summing to 1)."""
        sources = self.train_sources()
        total = sum(w for _, _, w in sources)
        return [{"source": source.sparse, "weight": w / total} for _, source, w in sources]

    def splits(self) -> tuple[tuple[str, SourceConfig], ...]:
        out = [(name, source) for name, source, _ in self.train_sources()]
        if self.val is not None:
            out.append(("val", self.val))
        return tuple(out)
