"""Per-frame statistics of a sparse depth pattern.

* coverage — area of the points' convex hull over the image area (0 with fewer than 3 non-collinear points);
  the region where the SML's scaffolding is interpolated rather than 1.
* mean nearest-neighbour distance, pixels.
* Clark–Evans ratio R = mean NN distance / (0.5 / sqrt(n / A)), A = image area, no edge correction:
  about 1 for uniform random points, < 1 clustered (VOID / XIVO), > 1 regular (a grid, VINS's mask).
* depth error against ground truth at the points (where ground truth is valid): mean absolute (m) and
  mean relative (|d - gt| / gt).
* depth histogram over fixed bin edges (log-spaced 0.1–100 m by default).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

DEFAULT_DEPTH_BINS = np.geomspace(0.1, 100.0, 31)


@dataclass(frozen=True)
class FrameStats:
    points: int
    coverage: float
    mean_nn_px: float  # nan with fewer than 2 points
    clark_evans: float  # nan with fewer than 2 points
    abs_error_m: float  # nan without ground truth at any point
    rel_error: float
    depth_histogram: tuple[int, ...]
    depth_bins_m: tuple[float, ...]

    def to_dict(self) -> dict:
        """JSON-ready (nan -> None)."""
        return {
            k: (None if isinstance(v, float) and math.isnan(v) else (list(v) if isinstance(v, tuple) else v))
            for k, v in asdict(self).items()
        }


def hull_coverage(pixels: np.ndarray, shape: tuple[int, int]) -> float:
    if len(pixels) < 3:
        return 0.0
    try:
        return float(ConvexHull(pixels).volume / (shape[0] * shape[1]))  # a 2-D hull's "volume" is its area
    except QhullError:  # all points on a line
        return 0.0


def mean_nearest_neighbour(pixels: np.ndarray) -> float:
    if len(pixels) < 2:
        return float("nan")
    distances, _ = cKDTree(pixels).query(pixels, k=2)
    return float(distances[:, 1].mean())


def clark_evans(pixels: np.ndarray, shape: tuple[int, int]) -> float:
    n = len(pixels)
    if n < 2:
        return float("nan")
    expected = 0.5 / math.sqrt(n / (shape[0] * shape[1]))
    return mean_nearest_neighbour(pixels) / expected


def frame_stats(
    pixels: np.ndarray,
    depth: np.ndarray,
    shape: tuple[int, int],
    depth_gt_at_points: np.ndarray | None = None,
    depth_bins_m: np.ndarray = DEFAULT_DEPTH_BINS,
) -> FrameStats:
    """Statistics of one frame's points: ``pixels`` (n, 2) as (u, v), their depths (n,), the image shape
    (H, W), and the ground-truth depth at the same points (0 / non-finite = unknown)."""
    pixels = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    depth = np.asarray(depth, dtype=np.float64).reshape(-1)
    abs_error = rel_error = float("nan")
    if depth_gt_at_points is not None:
        gt = np.asarray(depth_gt_at_points, dtype=np.float64).reshape(-1)
        known = np.isfinite(gt) & (gt > 0)
        if np.any(known):
            err = np.abs(depth[known] - gt[known])
            abs_error, rel_error = float(err.mean()), float((err / gt[known]).mean())
    histogram, _ = np.histogram(depth, bins=depth_bins_m)
    return FrameStats(
        points=len(pixels),
        coverage=hull_coverage(pixels, shape),
        mean_nn_px=mean_nearest_neighbour(pixels),
        clark_evans=clark_evans(pixels, shape),
        abs_error_m=abs_error,
        rel_error=rel_error,
        depth_histogram=tuple(int(c) for c in histogram),
        depth_bins_m=tuple(float(b) for b in depth_bins_m),
    )
