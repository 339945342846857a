"""The SML training cache: the precompute writes every frame's model inputs and targets once to one HDF5 file
(h5py); ``CachedFrames`` (a torch Dataset) reads them back for training and validation.

``precompute`` runs, once per frame of each split (frames from training.sources): the monocular estimator
(training.mono), then GA and scaffolding (training.inputs.align_and_scaffold). The file's name hashes every
setting (``PrecomputeSpec.digest``), so a changed setting never reuses a stale cache. Per split:

    ga_inv, scaffold              H x W float32: GA inverse depth (1/m, clamped), scale map (1 outside the hull)
    sparse_inv, sparse_valid      sparse inverse depth (1/m, 0 = none) and its validity
    target_inv, target_valid      ground-truth inverse depth inside the valid range and its validity
    rgb                           H x W x 3 uint8 (only with store_rgb)
    ga_status, ga_scale, ga_shift, n_points, scaffold_status    per frame (non-OK status = identity fallback)
    names, K, pose                K at the cache's size; pose T_world_cam (NaN where the source has none)

The normalisation statistics the reference uses (mean / std of GA depth and of the per-frame [0, 1]-rescaled
scaffolding) are computed over the training split only and stored in the file's attributes. Degenerate frames
(fewer than 3 valid sparse points, or a singular / collinear fit) fall back to the identity (GA scale 1, shift 0;
scaffold all ones), are flagged and counted, and never stop the run. The file is written under a temporary name
and renamed when complete (base.io.atomic_path).

The cache file itself (its hashed name, the atomic write, the per-frame datasets, per-process read handles) is
the section "cache files" below, which train-mono's cache (training.mono.cache) uses too.

``CachedFrames`` resizes each whole frame to cover the training size (training.inputs.cover_size) and crops it
(random crop and horizontal flip when augmenting, a centre crop otherwise), then normalises it.

Training for robustness (training.data): a list of training sparse sources is cached as the splits ``train``,
``train.1``, ... (the same frames, each with its own points; the statistics pool them), and ``CachedFrames`` draws
one per sample by weight (``mix``). ``CachedPairs`` reads consecutive frames of one sequence (the temporal loss,
``optim.temporal_weight``): both frames cut by one window, with their ground-truth warp (training.warp). With
``data.robust`` active the cache also holds the monocular map
(``mono_inv``), so each training sample's points can be dropped, noised and given outliers and GA and scaffolding
fitted again on them (at the cache's size). With ``data.mono_draws`` N > 1 it holds N draws of the stand-in
(``mono_inv``, ``mono_inv.1``, ...: seeds s .. s + N - 1), and each sample fits GA and scaffolding on one of them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.training.align import MIN_POINTS, AlignStatus, DepthRange
from visynth.training.data import DataConfig, depth_range
from visynth.training.inputs import (
    NormStats,
    align_and_scaffold,
    cover_size,
    normalized_inputs,
    resize_linear,
    resize_nearest,
    resize_sparse,
    scale_intrinsics,
    sml_scaffold,
    target_inverse_depth,
    unit_range,
)
from visynth.training.mono.spec import MonoChoice
from visynth.training.scaffold import ScaffoldOptions, ScaffoldStatus
from visynth.training.sml import InputSpec
from visynth.training.sources import FrameSource, KeptFrames, SourceConfig, kept_frames, open_source

# ------------------------------------------------------------------------------------------- cache files
# The one implementation of a cache file, for the SML cache below and train-mono's (training.mono.cache): a name
# that hashes every setting, a write under a temporary name that marks the file complete last, per-frame chunked
# datasets of one frame size, and read handles that each DataLoader worker process opens for itself.


def spec_digest(spec: dict) -> str:
    return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:16]


def cache_file(cache_dir: str | os.PathLike, prefix: str, spec: dict) -> Path:
    """``cache_dir/<prefix>-<digest of spec>.h5``: a changed setting never reuses a stale cache."""
    return Path(cache_dir).expanduser().resolve() / f"{prefix}-{spec_digest(spec)}.h5"


@contextmanager
def write_cache(path: Path, format_name: str, version: int) -> Iterator[Any]:
    """An HDF5 file (h5py) written under a temporary name with its format and version; marked complete and renamed
    into place only when the block ends without an error (base.io.atomic_path)."""
    import h5py

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"], f.attrs["version"] = format_name, version
        yield f
        f.attrs["complete"] = True


def is_complete(f, format_name: str) -> bool:
    """An open cache file of this format that its writer finished."""
    return f.attrs.get("format") == format_name and bool(f.attrs.get("complete", False))


def create_frame_datasets(group, n: int, size: tuple[int, int], maps: dict[str, Any], rgb: bool) -> None:
    """``n`` frames of ``size`` [H, W]: one chunk per frame for each H x W map (name -> dtype), H x W x 3 uint8
    ``rgb`` when asked, and the frame ``names``."""
    import h5py

    height, width = size
    for name, dtype in maps.items():
        group.create_dataset(name, (n, height, width), dtype=dtype, chunks=(1, height, width), compression="lzf")
    if rgb:
        group.create_dataset(
            "rgb", (n, height, width, 3), dtype=np.uint8, chunks=(1, height, width, 3), compression="lzf"
        )
    group.create_dataset("names", (n,), dtype=h5py.string_dtype())


def check_frame_size(name: str, frame_size: tuple[int, int], size: tuple[int, int], earlier: str) -> None:
    """A cache holds frames of one size: refuse a frame of another (``earlier``: which frames came first)."""
    if frame_size != tuple(size):
        raise InputError(
            f"{name}: frame is {frame_size[1]}x{frame_size[0]} but earlier {earlier} are {size[1]}x{size[0]}; "
            "set data.cache_size: [H, W] to cache frames of mixed sizes"
        )


class CacheReader:
    """Read handles on cache files, one set per process: an h5py handle does not survive a DataLoader worker's
    fork or spawn, so pickling drops them and each process opens its own on first use."""

    _handles: dict
    _pid: int | None = None

    def handle(self, path: Path):
        import h5py

        if self._pid != os.getpid():
            self._handles, self._pid = {}, os.getpid()
        if path not in self._handles:
            self._handles[path] = h5py.File(path, "r")
        return self._handles[path]

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_handles"], state["_pid"] = {}, None
        return state


# ------------------------------------------------------------------------------------------- the SML cache

CACHE_FORMAT = "visynth-sml-cache"
# 2: sparse points drawn by training.sources (the seeds eval uses); 3: the coherent stand-in; 4: poses (frame pairs);
# 5: the coherent stand-in's calibrated defaults (drift, frame_noise)
CACHE_VERSION = 5
# The monocular maps held for a later split over the same frames (the mix's sources); past it they are recomputed.
MAX_HELD_BYTES = 1 << 30


@dataclass
class _HeldMaps:
    """Monocular maps (a frame's mono name -> one map per draw) kept for a later split over the same frames."""

    maps: dict = field(default_factory=dict)
    nbytes: int = 0

    def take(self, name: str):
        maps = self.maps.pop(name, None)
        if maps is not None:
            self.nbytes -= sum(m.nbytes for m in maps)
        return maps

    def keep(self, name: str, maps: list[np.ndarray]) -> None:
        size = sum(m.nbytes for m in maps)
        if self.nbytes + size <= MAX_HELD_BYTES:
            self.maps[name], self.nbytes = maps, self.nbytes + size


@dataclass(frozen=True)
class PrecomputeSpec:
    """Everything the cache's contents depend on; its hash names the cache file."""

    splits: tuple[tuple[str, SourceConfig], ...]
    mono: MonoChoice
    valid_range: DepthRange
    prediction_range: DepthRange
    cache_size: tuple[int, int] | None = None
    store_rgb: bool = False
    seed: int = 0
    store_mono: bool = False  # the monocular map too (data.robust refits GA on perturbed points per sample)
    mono_draws: int = 1  # the stand-in's draws stored per frame (data.mono_draws; more than 1 implies store_mono)

    def __post_init__(self) -> None:
        names = [name for name, _ in self.splits]
        if not names or names[0] != "train" or len(set(names)) != len(names):
            raise InputError(f"precompute: the splits must start with 'train' and be distinct, got {names}")
        if self.mono_draws > 1 and not self.store_mono:
            raise InputError("precompute: mono_draws > 1 stores the monocular maps; set store_mono")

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
            store_mono=data.robust.active or data.mono_draws > 1,
            mono_draws=data.mono_draws,
        )

    def to_dict(self) -> dict:
        extra = {"store_mono": True} if self.store_mono else {}  # (absent when off: older caches keep their names)
        if self.mono_draws > 1:
            extra["mono_draws"] = self.mono_draws
        # A built dataset's keep_every / skip_frames decide which frames are cached but no file of the dataset,
        # so they are hashed here (absent at their defaults, as above).
        listed = {name: kept_frames(Path(source.root)) for name, source in self.splits if source.kind == "visynth"}
        kept = {name: dataclasses.asdict(k) for name, k in listed.items() if k != KeptFrames()}
        if kept:
            extra["kept_frames"] = kept
        return {
            **extra,
            "format": CACHE_FORMAT,
            "version": CACHE_VERSION,
            "splits": [[name, source.to_dict()] for name, source in self.splits],
            "mono": {"name": self.mono.name, "options": self.mono.options},
            "valid_range": [self.valid_range.min_depth, self.valid_range.max_depth],
            "prediction_range": [self.prediction_range.min_depth, self.prediction_range.max_depth],
            "cache_size": list(self.cache_size) if self.cache_size else None,
            "store_rgb": self.store_rgb,
            "seed": self.seed,
        }

    def digest(self) -> str:
        return spec_digest(self.to_dict())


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
        out = [
            f"{self.split}: {self.frames} frames, {self.mean_points:.1f} sparse points per frame on average; "
            f"degenerate (< {MIN_POINTS} points, identity GA and scaffold): {self.too_few_points}; "
            f"GA fallbacks: {ga}; scaffold fallbacks: {sc}"
        ]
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
        out = [
            head,
            f"normalisation (train split): GA depth {s.ga_mean:.6g} +- {s.ga_std:.6g} 1/m, "
            f"scaffolding [0,1] {s.scaffold_mean:.6g} +- {s.scaffold_std:.6g}",
        ]
        for report in self.splits.values():
            out += report.lines()
        return out

    def to_dict(self) -> dict:
        return {
            "path": str(self.path),
            "stats": self.stats.to_dict(),
            "mono_label": self.mono_label,
            "stand_in": self.stand_in,
            "splits": {k: dataclasses.asdict(v) for k, v in self.splits.items()},
        }


def is_train_split(split: str) -> bool:
    """``train`` and the further training sources' ``train.1``, ``train.2``, ... (training.data.train_sources)."""
    return split == "train" or split.startswith("train.")


def cache_path(cache_dir: str | os.PathLike, spec: PrecomputeSpec) -> Path:
    return cache_file(cache_dir, "sml-cache", spec.to_dict())


def _counts(enum_cls, codes: np.ndarray) -> dict:
    return {s.name: int(np.sum(codes == s)) for s in enum_cls if s != 0}


def mono_map(draw: int) -> str:
    """The cache dataset of the stand-in's draw ``draw`` (``mono_inv``, ``mono_inv.1``, ...)."""
    return "mono_inv" if draw == 0 else f"mono_inv.{draw}"


def _create_split(group, n: int, size: tuple[int, int], store_rgb: bool, mono_draws: int = 0) -> None:
    maps = {
        "ga_inv": np.float32,
        "scaffold": np.float32,
        "sparse_inv": np.float32,
        "sparse_valid": bool,
        "target_inv": np.float32,
        "target_valid": bool,
    }
    for draw in range(mono_draws):
        maps[mono_map(draw)] = np.float32
    create_frame_datasets(group, n, size, maps, rgb=store_rgb)
    for name, dtype in (
        ("ga_status", np.int8),
        ("scaffold_status", np.int8),
        ("n_points", np.int32),
        ("ga_scale", np.float64),
        ("ga_shift", np.float64),
        ("sparse_requested", np.int32),
    ):
        group.create_dataset(name, (n,), dtype=dtype)
    group.create_dataset("K", (n, 3, 3), dtype=np.float64)
    group.create_dataset("pose", (n, 4, 4), dtype=np.float64)


def _write_split(
    f,
    split: str,
    frames: FrameSource,
    estimators: list,
    spec: PrecomputeSpec,
    progress: bool,
    moments: tuple[_RunningMoments, _RunningMoments] | None,
    held: _HeldMaps,
    hold: bool,
) -> SplitReport:
    """One split into ``f``. ``held`` carries the monocular maps from one split to a later one over the same frames
    (the mix's sources: the same frames, other sparse points), so the estimator runs once per frame; ``hold`` says a
    later split will read them."""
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
            _create_split(group, n, size, spec.store_rgb, len(estimators) if spec.store_mono else 0)
            created = True
        elif spec.cache_size is None:
            check_frame_size(sample.name, frame_size, size, f"{split} frames")
        maps = held.take(source_frame.mono_name)
        if maps is None:
            needed = estimators if spec.store_mono else estimators[:1]
            maps = [np.asarray(source_frame.mono_inverse_depth(e)) for e in needed]
        if hold:
            held.keep(source_frame.mono_name, maps)
        mono_inv = maps[0]
        aligned = align_and_scaffold(
            mono_inv, sample.sparse_depth_m, sample.sparse_valid, spec.valid_range, spec.prediction_range
        )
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
        if spec.store_mono:
            for draw, drawn in enumerate(maps):
                group[mono_map(draw)][k] = resize_linear(np.asarray(drawn, np.float32), size)
        group["ga_status"][k], group["scaffold_status"][k] = int(aligned.ga.status), int(aligned.scaffold_status)
        group["n_points"][k] = aligned.n_points
        group["ga_scale"][k], group["ga_shift"][k] = float(aligned.ga.scale), float(aligned.ga.shift)
        group["sparse_requested"][k] = sample.sparse_requested if sample.sparse_requested is not None else -1
        group["names"][k] = sample.name
        group["K"][k] = scale_intrinsics(sample.K, frame_size, size)
        group["pose"][k] = np.full((4, 4), np.nan) if sample.pose is None else np.asarray(sample.pose, np.float64)
        if moments is not None:
            moments[0].add(ga_inv)
            moments[1].add(unit_range(scaffold))
        written += 1
        bar.update()
    bar.close()
    if written != n:
        raise InputError(f"{split}: the source listed {n} frames but gave {written} (a file changed while reading?)")
    n_points = group["n_points"][:]
    requested = group["sparse_requested"][:]
    report = SplitReport(
        split=split,
        frames=n,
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
        raise InputError(
            f"{path}: cache file not found (run the precompute: `visynth train --config FILE --precompute-only`)"
        )
    try:
        with h5py.File(path, "r") as f:
            if not is_complete(f, CACHE_FORMAT):
                raise InputError(f"{path}: not a complete visynth SML cache")
            stats = NormStats.from_dict(json.loads(f.attrs["stats"]), str(path))
            splits = {}
            for name in json.loads(f.attrs["split_names"]):
                fields = json.loads(f[name].attrs["report"])
                splits[name] = SplitReport(**{**fields, "notes": tuple(fields["notes"])})
            return CacheReport(path, stats, str(f.attrs["mono_label"]), bool(f.attrs["stand_in"]), splits, reused)
    except OSError as error:
        raise InputError(
            f"{path}: not a readable HDF5 cache ({error}); delete it and run the precompute again"
        ) from None


def precompute(spec: PrecomputeSpec, cache_dir: str | os.PathLike, progress: bool = True) -> CacheReport:
    """Build (or reuse) the HDF5 cache for ``spec``; returns its report (counts of degenerate frames, stats)."""
    path = cache_path(cache_dir, spec)
    if path.is_file():
        return read_cache_report(path)
    # Every split's frames are opened first, so a missing file is reported before any estimator runs.
    sources = [(split, open_source(source, spec.seed)) for split, source in spec.splits]
    estimators = [spec.mono.draw(k).build() if k else spec.mono.build() for k in range(spec.mono_draws)]
    estimator = estimators[0]
    train_moments = (_RunningMoments(), _RunningMoments())
    reports = {}
    with write_cache(path, CACHE_FORMAT, CACHE_VERSION) as f:
        f.attrs["spec"] = json.dumps(spec.to_dict(), sort_keys=True, default=str)
        f.attrs["mono_label"], f.attrs["stand_in"] = estimator.label, bool(estimator.is_stand_in)
        f.attrs["split_names"] = json.dumps([split for split, _ in sources])
        # The mix's sources are the same frames with other points: a source's settings but its sparse name them.
        frame_sets = [
            (type(source), *(getattr(source, f.name) for f in dataclasses.fields(source) if f.name != "sparse"))
            for _, source in spec.splits
        ]
        held_per_set: dict = {}
        for i, (split, frames) in enumerate(sources):
            moments = train_moments if is_train_split(split) else None
            held = held_per_set.setdefault(frame_sets[i], _HeldMaps())
            hold = frame_sets[i] in frame_sets[i + 1 :]
            reports[split] = _write_split(f, split, frames, estimators, spec, progress, moments, held, hold)
        ga, sc = train_moments
        # A constant channel (e.g. every frame degenerate) would divide by zero; std 1 leaves it centred.
        stats = NormStats(ga.mean, ga.std if ga.std > 0 else 1.0, sc.mean, sc.std if sc.std > 0 else 1.0)
        f.attrs["stats"] = json.dumps(stats.to_dict())
    return CacheReport(path, stats, estimator.label, bool(estimator.is_stand_in), reports, reused=False)


# ------------------------------------------------------------------------------------------- torch Dataset


class CachedFrames(CacheReader, torch.utils.data.Dataset):
    """torch Dataset over one split of a cache: dicts of x (C x h x w), ga_inv, target_inv, target_valid.

    augment: random crop + horizontal flip (training); otherwise a centre crop. Every frame is first resized,
    keeping its aspect, to the smallest size that covers ``size``.
    mix: (split, weight) pairs (``train``, ``train.1``, ...: the same frames with other sparse sources); each sample
    draws one by weight. robust: a training.data.RobustConfig; when active, each sample's sparse points are
    perturbed and GA and scaffolding fitted again on them (the cache must hold ``mono_inv``). mono_draws: read one
    of the cache's draws of the stand-in per sample (data.mono_draws; all of them when the cache holds that many)
    and fit GA and scaffolding on it again. scaffold: the SML's training.scaffold.ScaffoldOptions
    (training.inputs.sml_scaffold), applied at the cache's size. scene_scale: [low, high] (data.scene_scale): each
    sample's depths multiplied by a factor drawn log-uniformly in it (GA's and the target's inverse depths divided
    by it; the scaffolding, a ratio, unchanged); [1, 1] draws nothing.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        split: str,
        inputs: InputSpec,
        size: tuple[int, int],
        augment: bool = False,
        stats: NormStats | None = None,
        mix: tuple[tuple[str, float], ...] | None = None,
        robust=None,
        scaffold: ScaffoldOptions = ScaffoldOptions(),
        mono_draws: int = 1,
        scene_scale: tuple[float, float] = (1.0, 1.0),
    ) -> None:
        import h5py

        self.scaffold = scaffold
        self.mono_draws = mono_draws
        self.scene_scale = tuple(scene_scale)
        self.path = Path(path)
        report = read_cache_report(self.path)
        self.stats = stats or report.stats
        self.inputs = inputs
        self.size = tuple(size)
        self.augment = augment
        self.split = split
        self.mix = tuple(mix) if mix else ((split, 1.0),)
        weights = np.array([w for _, w in self.mix], np.float64)
        self._cumulative = np.cumsum(weights / weights.sum())
        self.robust = robust if robust is not None and robust.active else None
        with h5py.File(self.path, "r") as f:
            present = json.loads(f.attrs["split_names"])
            for name, _ in self.mix:
                if name not in f:
                    raise InputError(f"{self.path}: the cache has no {name!r} split (has {present})")
            self._length = int(f[split]["ga_inv"].shape[0])
            lengths = {name: int(f[name]["ga_inv"].shape[0]) for name, _ in self.mix}
            if len(set(lengths.values())) != 1:
                raise InputError(f"{self.path}: the mixed training splits differ in length: {lengths}")
            if self.refits:
                needed = [mono_map(draw) for draw in range(mono_draws)]
                if not all(m in f[name] for name, _ in self.mix for m in needed):
                    what = "data.robust" if mono_draws == 1 else f"data.mono_draws {mono_draws}"
                    raise InputError(f"{self.path}: {what} needs the monocular maps in the cache ({needed})")
                spec = json.loads(f.attrs["spec"])
                self._ranges = (DepthRange(*spec["valid_range"]), DepthRange(*spec["prediction_range"]))
            has_rgb = "rgb" in f[split]
        needs_rgb = {"gradients", "grayscale", "rgb"} & set(inputs.channels)
        if needs_rgb and not has_rgb:
            raise InputError(f"{self.path}: inputs {sorted(needs_rgb)} need the RGB images; set data.store_rgb: true")

    def __len__(self) -> int:
        return self._length

    @property
    def refits(self) -> bool:
        """Each sample's GA and scaffolding are fitted again (perturbed points, or one of several draws)."""
        return self.robust is not None or self.mono_draws > 1

    def _group(self):
        return self.handle(self.path)

    def _draw_mono(self) -> int:
        """Which of the stand-in's draws this sample reads (torch's RNG, as ``_draw_source``)."""
        return int(torch.randint(0, self.mono_draws, ())) if self.mono_draws > 1 else 0

    def _draw_scale(self) -> float:
        """The factor on this sample's depths (torch's RNG, as ``_draw_source``); 1 without drawing when off."""
        low, high = self.scene_scale
        if low == high == 1.0:
            return 1.0
        return float(np.exp(np.log(low) + (np.log(high) - np.log(low)) * float(torch.rand(()))))

    def _draw_source(self) -> int:
        """Which of ``mix`` this sample reads: the only one, or one drawn by weight (torch's RNG, so Lightning's
        seeding makes it repeatable)."""
        if len(self.mix) == 1:
            return 0
        k = int(np.searchsorted(self._cumulative, float(torch.rand(())), side="right"))
        return min(k, len(self.mix) - 1)

    def _refitted(self, group, index: int, draw: int):
        """GA, scale map and the sparse maps of one frame fitted again on the stand-in's draw ``draw``, on
        dropped / noised / outlier points when data.robust is active."""
        sparse_inv, valid = group["sparse_inv"][index], group["sparse_valid"][index]
        depth = np.where(valid, 1.0 / np.where(valid, sparse_inv, 1.0), 0).astype(np.float32)
        if self.robust is not None:
            rng = np.random.default_rng(int(torch.randint(0, 2**62, ())))
            depth, valid = self.robust.perturb(depth, valid, rng)
        aligned = align_and_scaffold(group[mono_map(draw)][index], depth, valid, *self._ranges)
        return aligned.ga_inv, aligned.scaffold, aligned.sparse_inv, aligned.sparse_valid

    def _window(self, full: tuple[int, int]) -> tuple[int, int, bool]:
        height, width = self.size
        if self.augment:
            top = int(torch.randint(0, full[0] - height + 1, ()))
            left = int(torch.randint(0, full[1] - width + 1, ()))
            return top, left, bool(torch.rand(()) < 0.5)
        return (full[0] - height) // 2, (full[1] - width) // 2, False

    def _read(self, group, index: int, draw: int = 0) -> dict:
        """One frame's maps resized to cover the training size, and K at that size."""
        if self.refits:
            ga, scaffold, sparse_inv, sparse_valid = self._refitted(group, index, draw)
        else:
            ga, scaffold = group["ga_inv"][index], group["scaffold"][index]
            sparse_inv, sparse_valid = group["sparse_inv"][index], group["sparse_valid"][index]
        points = int(sparse_valid.sum())
        scaffold = sml_scaffold(scaffold, ga, sparse_inv, sparse_valid, self.scaffold)
        scaffold_unit = unit_range(scaffold)  # rescaled over the whole frame, as the reference
        target, target_valid = group["target_inv"][index], group["target_valid"][index]
        rgb = group["rgb"][index] if "rgb" in group else None

        cached = ga.shape
        full = cover_size(cached, self.size)
        ga, scaffold_unit, scaffold = (resize_linear(a, full) for a in (ga, scaffold_unit, scaffold))
        target_valid = resize_nearest(target_valid, full)
        target = np.where(target_valid, resize_nearest(target, full), 0)
        _, sparse_valid = resize_sparse(sparse_inv, sparse_valid, full)  # the points only feed a confidence map
        rgb = resize_linear(rgb, full) if rgb is not None else None
        maps = {"ga": ga, "scaffold_unit": scaffold_unit, "scaffold": scaffold}
        maps |= {"target": target, "target_valid": target_valid}
        maps |= {"sparse_valid": sparse_valid, "rgb": rgb}
        return {"maps": maps, "full": full, "points": points, "K": scale_intrinsics(group["K"][index], cached, full)}

    def _cut(self, frame: dict, window: tuple[int, int, bool], index: int, source: int, scale: float = 1.0) -> dict:
        top, left, flip = window

        def cut(a):
            if a is None:
                return None
            a = a[top : top + self.size[0], left : left + self.size[1]]
            return np.ascontiguousarray(a[:, ::-1] if flip else a)

        m = {name: cut(a) for name, a in frame["maps"].items()}
        if scale != 1.0:  # the scene ``scale`` times as large: every inverse depth divided by it
            m["ga"], m["target"] = m["ga"] / scale, m["target"] / scale
        x = normalized_inputs(
            self.inputs, self.stats, m["ga"], m["scaffold_unit"], rgb=m["rgb"], sparse_valid=m["sparse_valid"]
        )
        return {
            "x": torch.from_numpy(x),
            "ga_inv": torch.from_numpy(m["ga"].astype(np.float32))[None],
            "scaffold": torch.from_numpy(m["scaffold"].astype(np.float32))[None],  # raw: the scale base (training.sml)
            "target_inv": torch.from_numpy(m["target"].astype(np.float32))[None],
            "target_valid": torch.from_numpy(m["target_valid"].astype(bool))[None],
            "index": index,
            "source": source,  # the index in ``mix`` of the sparse source this sample drew
            "points": frame["points"],  # its sparse points after any perturbation (whole frame, cache size)
        }

    def __getitem__(self, index: int) -> dict:
        source = self._draw_source()
        group = self._group()[self.mix[source][0]]
        frame = self._read(group, index, self._draw_mono())
        window = self._window(frame["full"])
        return self._cut(frame, window, index, source, self._draw_scale())


def sequence_pairs(names, poses) -> list[int]:
    """The indices k whose frames k and k + 1 are consecutive frames of one sequence (names ``SEQUENCE/INDEX``,
    the index increasing) and both have a pose."""
    pairs = []
    for k in range(len(names) - 1):
        seq_a, _, index_a = str(names[k]).rpartition("/")
        seq_b, _, index_b = str(names[k + 1]).rpartition("/")
        if not (seq_a and seq_a == seq_b and index_a.isdigit() and index_b.isdigit()):
            continue
        if int(index_b) > int(index_a) and np.all(np.isfinite(poses[k])) and np.all(np.isfinite(poses[k + 1])):
            pairs.append(k)
    return pairs


class CachedPairs(CachedFrames):
    """Pairs of consecutive frames of one sequence (``sequence_pairs``) for the temporal loss: each item is frame
    a's sample (CachedFrames) with ``next``, frame b's, both cut by one window (one crop, one flip, one sparse
    source), and the ground-truth warp of a into b on that window (training.warp.dense_warp, the correspondences
    `visynth eval --temporal` scores TAE on): ``warp_u``, ``warp_v``, ``warp_ray_z``, ``warp_valid`` (1 x h x w)
    and ``warp_t_z``. With the ``previous_scale`` input, also the ground-truth warp of b into a (where each pixel
    of b lands in a, training.previous_scale): ``back_u``, ``back_v``, ``back_valid``."""

    def __init__(self, path, split, inputs, size, **options) -> None:
        """As CachedFrames (its keyword options: augment, stats, mix, robust, scaffold, mono_draws, scene_scale)."""
        import h5py

        super().__init__(path, split, inputs, size, **options)
        with h5py.File(self.path, "r") as f:
            group = f[split]
            if "pose" not in group:
                raise InputError(f"{self.path}: the cache has no poses (made before version 4); precompute again")
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in group["names"][:]]
            self.pairs = sequence_pairs(names, group["pose"][:])
        if not self.pairs:
            raise InputError(
                f"{self.path}: split {split!r} has no consecutive frames of one sequence with poses; "
                "optim.temporal_weight > 0 and the previous_scale input need sequences (visynth, TartanAir, VOID "
                "with poses)"
            )

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict:
        from visynth.training.warp import dense_warp

        k = self.pairs[index]
        source = self._draw_source()
        group = self._group()[self.mix[source][0]]
        draw = self._draw_mono()  # one draw for both frames: the stand-in's errors are anchored to the world
        frame_a, frame_b = self._read(group, k, draw), self._read(group, k + 1, draw)
        top, left, flip = window = self._window(frame_a["full"])
        h, w = self.size

        def depth(frame):
            m = frame["maps"]
            inv = m["target"][top : top + h, left : left + w]
            valid = m["target_valid"][top : top + h, left : left + w]
            return np.where(valid, 1.0 / np.where(valid, inv, 1.0), 0.0)

        K = frame_a["K"].copy()
        K[0, 2] -= left
        K[1, 2] -= top
        warp = dense_warp(depth(frame_a), depth(frame_b), group["pose"][k], group["pose"][k + 1], K)
        warp = warp.flipped() if flip else warp
        scale = self._draw_scale()  # one scene, one scale: its translation scales with its depths
        out = self._cut(frame_a, window, k, source, scale)
        out["next"] = self._cut(frame_b, window, k + 1, source, scale)
        for name in ("u", "v", "ray_z"):
            out[f"warp_{name}"] = torch.from_numpy(getattr(warp, name).astype(np.float32))[None]
        out["warp_valid"] = torch.from_numpy(warp.valid)[None]
        out["warp_t_z"] = torch.tensor(warp.t_z * scale, dtype=torch.float32)
        if self.inputs.previous_scale:  # b's pixels in a: where a's scale map is read for b's previous_scale
            back = dense_warp(depth(frame_b), depth(frame_a), group["pose"][k + 1], group["pose"][k], K)
            back = back.flipped() if flip else back
            out["back_u"] = torch.from_numpy(back.u)[None]
            out["back_v"] = torch.from_numpy(back.v)[None]
            out["back_valid"] = torch.from_numpy(back.valid)[None]
        return out
