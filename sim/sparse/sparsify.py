"""Sparse depth for a sequence of frames: a pattern (a tracker or a sampler) plus a depth source.

Inputs are plain arrays, so any reader can feed it: RGB uint8 H x W x 3 frames, ground-truth depth
float32 H x W planar metres (0 = invalid), intrinsics K (3x3) and poses T_world_cam (N, 4, 4,
camera-to-world, OpenCV camera axes). Each frame gives a ``SparseFrame``: the sparse depth map (0 = no
point), its validity, the points with their track ids and ages, the statistics, and the frame's issues.
Degenerate frames (no texture to track, no valid depth) give an empty map and a counted ``FrameIssue``.

Randomness: samplers draw from ``stream(seed, "sparse", "pattern", <pattern>, "frame<i>")``, one stream
per frame, so any frame can be recomputed alone (a resumed job gives the same points); the triangulated
source draws its own named streams (see ``sim.sparse.depth``).
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from itertools import repeat
from typing import Any

import numpy as np

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.sim.sparse.depth import (
    DEPTH_SOURCES,
    DepthContext,
    check_intrinsics,
    check_poses,
    make_depth_source,
    valid_depth,
)
from visynth.sim.sparse.params import params_dict, params_from, require_int
from visynth.sim.sparse.patterns import SAMPLERS, sample_pattern
from visynth.sim.sparse.spec import DEFAULT_POINTS, parse_spec
from visynth.sim.sparse.stats import FrameStats, frame_stats
from visynth.sim.sparse.trackers import TRACKERS, make_tracker

log = logging.getLogger(__name__)

TRACKED_PATTERNS = TRACKERS.names()  # vins, xivo, truth
SAMPLED_PATTERNS = SAMPLERS.names()  # uniform, grid, clustered, lidar, edges
PATTERNS = TRACKED_PATTERNS + SAMPLED_PATTERNS


def is_recipe(text: str | None) -> bool:
    """Whether ``text`` is a recipe (a known pattern, then ``:``), not a stored set's name or a protocol."""
    return text is not None and ":" in text and (text.partition(":")[0] in PATTERNS or text.startswith("vio:"))


# Frame issue kinds.
NO_FEATURES = "no_features"  # the pattern found no point (flat texture, no valid depth)
NO_DEPTH = "no_depth"  # points were found but the depth source kept none (e.g. tracks still too young)
SHORTFALL = "shortfall"  # a sampler found fewer eligible pixels than requested (never padded)
YOUNG_TRACKS = "young_tracks"  # a tracker holds tracks, but none has survived long enough to report (xivo warm-up)


@dataclass(frozen=True)
class FrameIssue:
    frame: int
    kind: str
    message: str


@dataclass(frozen=True)
class SparsifySpec:
    """One sparse-depth recipe: pattern, density, depth source, seed and their settings."""

    pattern: str = "vins"
    points: int = DEFAULT_POINTS  # samplers: exactly this many; trackers: their max features
    source: str = "gt"
    seed: int = 0
    pattern_params: Any = None  # a mapping of the pattern's settings (or its params dataclass)
    source_params: Any = None

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise InputError(f"unknown sparse pattern {self.pattern!r}; expected one of {', '.join(PATTERNS)}")
        DEPTH_SOURCES.check(self.source)
        require_int("sparse points", self.points, 1)
        require_int("sparse seed", self.seed, 0)
        if self.pattern in SAMPLED_PATTERNS and self.source != "gt":
            raise InputError(
                f"pattern {self.pattern!r} samples pixels without tracks, "
                f"so its depth source must be 'gt', got {self.source!r}"
            )
        object.__setattr__(self, "pattern_params", self._resolve_pattern_params())
        spec = DEPTH_SOURCES.get(self.source)
        object.__setattr__(
            self, "source_params", params_from(spec.params, self.source_params, f"{self.source} depth source")
        )

    def _resolve_pattern_params(self) -> Any:
        where = f"{self.pattern} pattern"
        if self.pattern in SAMPLED_PATTERNS:
            return params_from(SAMPLERS.get(self.pattern).params, self.pattern_params, where)
        cls = TRACKERS.get(self.pattern).Params
        given = self.pattern_params
        if isinstance(given, cls):
            given = params_dict(given)
        given = dict(given or {})
        if given.get("max_features", self.points) != self.points:
            raise InputError(
                f"{where}: max_features ({given['max_features']}) is set by points ({self.points}); set points instead"
            )
        given["max_features"] = self.points
        return params_from(cls, given, where)

    def to_dict(self) -> dict:
        """Every setting, defaults included (for a sparse pattern's settings file)."""
        return {
            "pattern": self.pattern,
            "points": self.points,
            "source": self.source,
            "seed": self.seed,
            "pattern_params": params_dict(self.pattern_params),
            "source_params": params_dict(self.source_params),
        }

    @classmethod
    def parse(cls, text: str, seed: int = 0, where: str = "--sparse") -> "SparsifySpec":
        """A recipe ``PATTERN:POINTS[:SOURCE[:NAME]]`` (sim.sparse.spec), checked; the name is not kept."""
        _, pattern, points, source = parse_spec(text, where)
        return cls(pattern, points, source, seed)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SparsifySpec":
        return dataclass_from_mapping(cls, d, "sparse settings")


@dataclass(frozen=True)
class SparseFrame:
    index: int
    depth: np.ndarray  # H x W float32 metres, 0 = no point
    valid: np.ndarray  # H x W bool
    pixels: np.ndarray  # (m, 2) float64 (u, v): where the point was tracked / sampled
    rows: np.ndarray  # (m,) int64: the pixel it is written to
    cols: np.ndarray  # (m,) int64
    ids: np.ndarray  # (m,) int64 track ids (-1 for sampled patterns)
    ages: np.ndarray  # (m,) int64 track ages in frames (0 for sampled patterns)
    point_depth: np.ndarray  # (m,) float32 metres
    point_gt: np.ndarray | None  # (m,) float32 ground-truth depth at the written pixel (0 = none); None without
    requested: int
    stats: FrameStats
    issues: tuple[FrameIssue, ...] = field(default=())

    @property
    def shortfall(self) -> int:
        return max(self.requested - len(self.ids), 0)


def count_issues(frames: Iterable[SparseFrame]) -> dict[str, int]:
    """How many frames had each kind of issue."""
    return dict(Counter(issue.kind for f in frames for issue in f.issues))


def _pairs(frames: Iterable[Any], depths: Iterable[Any] | None) -> Iterator[tuple[Any, Any]]:
    """(frame, depth) pairs; a depth list of another length than the frames is an input error."""
    if depths is None:
        yield from zip(frames, repeat(None))
        return
    try:
        yield from zip(frames, depths, strict=True)
    except ValueError as e:
        if "zip()" not in str(e):
            raise
        raise InputError("sparsify: the depth maps and the RGB frames differ in number") from None


def _check_frame(index: int, rgb: Any, depth_gt: Any) -> tuple[np.ndarray, np.ndarray | None]:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"frame {index}: expected an RGB uint8 H x W x 3 image, got {rgb.dtype} {rgb.shape}")
    if depth_gt is None:
        return rgb, None
    depth_gt = np.asarray(depth_gt, dtype=np.float32)
    if depth_gt.shape != rgb.shape[:2]:
        raise InputError(f"frame {index}: depth {depth_gt.shape} and RGB {rgb.shape[:2]} differ in size")
    return rgb, depth_gt


def _assemble(
    index: int,
    shape: tuple[int, int],
    pixels: np.ndarray,
    ids: np.ndarray,
    ages: np.ndarray,
    depth: np.ndarray,
    depth_gt: np.ndarray | None,
    requested: int,
    issues: list[FrameIssue],
) -> SparseFrame:
    h, w = shape
    rows = np.rint(pixels[:, 1]).astype(np.int64)
    cols = np.rint(pixels[:, 0]).astype(np.int64)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w) & np.isfinite(depth) & (depth > 0)
    # Two points on one pixel: keep the first (trackers list their longest tracks first).
    _, first = np.unique(rows[inside] * w + cols[inside], return_index=True)
    keep = np.flatnonzero(inside)[np.sort(first)]
    pixels, rows, cols, ids, ages, depth = (
        pixels[keep],
        rows[keep],
        cols[keep],
        ids[keep],
        ages[keep],
        depth[keep].astype(np.float32),
    )
    sparse = np.zeros(shape, np.float32)
    sparse[rows, cols] = depth
    gt_at_points = None if depth_gt is None else depth_gt[rows, cols]
    for issue in issues:
        log.info("sparse frame %d: %s", issue.frame, issue.message)  # counted; the caller reports the totals
    return SparseFrame(
        index=index,
        depth=sparse,
        valid=sparse > 0,
        pixels=pixels,
        rows=rows,
        cols=cols,
        ids=ids,
        ages=ages,
        point_depth=depth,
        point_gt=gt_at_points,
        requested=requested,
        stats=frame_stats(pixels, depth, shape, gt_at_points),
        issues=tuple(issues),
    )


def iter_sparsify(
    frames: Iterable[np.ndarray],
    depths: Iterable[np.ndarray | None] | None,
    K: Any,
    poses: Any = None,
    spec: SparsifySpec | None = None,
    sequence: Any = None,
    name: str = "",
) -> Iterator[SparseFrame]:
    """Sparse frames one by one (memory stays flat on long sequences); see ``sparsify_frames``.
    ``sequence`` and ``name`` (the loaded sequence and the set's name) are for sources that need more than
    the frames (the ``vio`` source reads the IMU)."""
    spec = spec or SparsifySpec()
    K = check_intrinsics(K)
    poses = None if poses is None else check_poses(poses)
    if spec.pattern in SAMPLED_PATTERNS:
        for index, (rgb, depth_gt) in enumerate(_pairs(frames, depths)):
            yield _sampled_frame(index, rgb, depth_gt, spec)
        return
    tracker = make_tracker(spec.pattern, spec.pattern_params, K)
    source = make_depth_source(spec.source, DepthContext(K, poses, spec.seed, sequence, name), spec.source_params)
    for index, (rgb, depth_gt) in enumerate(_pairs(frames, depths)):
        rgb, depth_gt = _check_frame(index, rgb, depth_gt)
        if getattr(tracker, "needs_truth", False):  # perfect associations from depth and poses
            if depth_gt is None or poses is None:
                raise InputError(f"pattern {spec.pattern!r} projects true 3-D points, so it needs depth maps and poses")
            tracked = tracker.track_truth(depth_gt, poses[index])
        else:
            tracked = tracker.track(rgb)
        point_depths = source.depths(index, tracked, depth_gt)
        issues = []
        if len(tracked) == 0 and tracker.live_tracks:
            issues.append(
                FrameIssue(
                    index, YOUNG_TRACKS, f"{tracker.live_tracks} {spec.pattern} tracks, none old enough to report yet"
                )
            )
        elif len(tracked) == 0:
            issues.append(FrameIssue(index, NO_FEATURES, f"the {spec.pattern} tracker found no trackable texture"))
        elif not np.any(point_depths.kept):
            why = ", ".join(f"{k} {v}" for k, v in sorted(point_depths.dropped.items()) if v) or "none kept"
            issues.append(
                FrameIssue(index, NO_DEPTH, f"{len(tracked)} tracks but no depth from '{spec.source}' ({why})")
            )
        kept = point_depths.kept
        yield _assemble(
            index,
            rgb.shape[:2],
            tracked.pixels[kept],
            tracked.ids[kept],
            tracked.ages[kept],
            point_depths.depth[kept],
            depth_gt,
            spec.points,
            issues,
        )
    finish = getattr(source, "finish", None)
    if finish is not None:
        finish()


def _sampled_frame(index: int, rgb: Any, depth_gt: Any, spec: SparsifySpec) -> SparseFrame:
    rgb, depth_gt = _check_frame(index, rgb, depth_gt)
    if depth_gt is None:
        raise InputError(f"pattern {spec.pattern!r} samples ground-truth depth, so it needs depth maps")
    rng = stream(spec.seed, "sparse", "pattern", spec.pattern, f"frame{index}")
    sampled = sample_pattern(spec.pattern, spec.points, valid_depth(depth_gt), rng, rgb, spec.pattern_params)
    issues = []
    if len(sampled) == 0:
        issues.append(FrameIssue(index, NO_FEATURES, f"the {spec.pattern} pattern found no eligible pixel"))
    elif sampled.shortfall:
        issues.append(FrameIssue(index, SHORTFALL, f"{spec.pattern}: {len(sampled)} of {spec.points} points possible"))
    pixels = np.column_stack([sampled.cols, sampled.rows]).astype(np.float64)
    m = len(sampled)
    return _assemble(
        index,
        rgb.shape[:2],
        pixels,
        np.full(m, -1, np.int64),
        np.zeros(m, np.int64),
        depth_gt[sampled.rows, sampled.cols],
        depth_gt,
        spec.points,
        issues,
    )


def sparsify_frames(
    frames: Iterable[np.ndarray],
    depths: Iterable[np.ndarray | None] | None,
    K: Any,
    poses: Any = None,
    pattern: str = "vins",
    points: int = DEFAULT_POINTS,
    source: str = "gt",
    seed: int = 0,
    pattern_params: Any = None,
    source_params: Any = None,
    spec: SparsifySpec | None = None,
) -> list[SparseFrame]:
    """Sparse depth for every frame (frames in order).

    ``pattern``: a tracker (``vins``, ``xivo``) or a sampler (``uniform``, ``grid``, ``clustered``,
    ``lidar``, ``edges``); ``points``: a sampler's exact count or a tracker's max features; ``source``:
    ``gt`` or ``triangulated`` (trackers only; needs ``poses``). ``spec`` overrides the separate settings.
    """
    spec = spec or SparsifySpec(pattern, points, source, seed, pattern_params, source_params)
    return list(iter_sparsify(frames, depths, K, poses, spec))
