"""Per-frame statistics of a sparse depth pattern.

* coverage — area of the points' convex hull over the image area (0 with fewer than 3 non-collinear points);
  the region where the SML's scaffolding is interpolated rather than 1.
* mean nearest-neighbour distance, pixels.
* Clark–Evans ratio R = mean NN distance / (0.5 / sqrt(n / A)), A = image area, no edge correction:
  about 1 for uniform random points, < 1 clustered (VOID / XIVO), > 1 regular (a grid, VINS's mask).
* depth error against ground truth at the points (where ground truth is valid): mean absolute (m) and
  mean relative (|d - gt| / gt).
* depth histogram over fixed bin edges (log-spaced 0.1–100 m by default).
* valid points: those in VI-Depth's valid range (``sim.sparse.spec.VALID_RANGE_M``, 0.2–5 m); a frame with fewer
  than ``MIN_VALID_POINTS`` (3) would fire VI-Depth's assert.

``summarise`` gives a whole set's figures: medians of the above over frames, the frames under the minimum,
and the relative depth error at every point (median, p90) overall and by true depth (``ERROR_BINS_M``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from visynth.sim.sparse.spec import MIN_VALID_POINTS, VALID_RANGE_M

DEFAULT_DEPTH_BINS = np.geomspace(0.1, 100.0, 31)
ERROR_BINS_M = (0.0, 1.0, 2.0, 4.0, 8.0, float("inf"))  # true depth, metres: error by depth


@dataclass(frozen=True)
class FrameStats:
    points: int
    valid_points: int  # in VALID_RANGE_M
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
    lo, hi = VALID_RANGE_M
    return FrameStats(
        points=len(pixels),
        valid_points=int(np.count_nonzero((depth > lo) & (depth < hi))),
        coverage=hull_coverage(pixels, shape),
        mean_nn_px=mean_nearest_neighbour(pixels),
        clark_evans=clark_evans(pixels, shape),
        abs_error_m=abs_error,
        rel_error=rel_error,
        depth_histogram=tuple(int(c) for c in histogram),
        depth_bins_m=tuple(float(b) for b in depth_bins_m),
    )


def finite_median(values: list) -> float | None:
    """The median of the finite values (None and NaN left out), None when there are none."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(finite)) if finite else None


def error_by_depth(estimate: np.ndarray, truth: np.ndarray, edges=ERROR_BINS_M) -> dict:
    """Relative depth error |d - gt| / gt at points with known truth (gt > 0): overall and per true-depth bin
    (median, p90, points)."""
    estimate, truth = np.asarray(estimate, np.float64), np.asarray(truth, np.float64)
    known = np.isfinite(truth) & (truth > 0)
    rel, truth = np.abs(estimate[known] - truth[known]) / truth[known], truth[known]

    def figures(r: np.ndarray) -> dict:
        if len(r) == 0:
            return {"points": 0, "rel_median": None, "rel_p90": None}
        return {"points": int(len(r)), "rel_median": float(np.median(r)), "rel_p90": float(np.percentile(r, 90))}

    bins = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (truth >= lo) & (truth < hi)
        if np.any(m):
            bins.append({"from_m": float(lo), "to_m": None if math.isinf(hi) else float(hi), **figures(rel[m])})
    return {**figures(rel), "by_depth": bins}


def summarise(frames: list[FrameStats], estimate: np.ndarray, truth: np.ndarray) -> dict:
    """A set's figures: points per frame, the medians over frames of coverage and Clark-Evans, the frames under
    VI-Depth's minimum of valid points, and the depth error at every point (``error_by_depth``)."""
    counts = np.array([f.points for f in frames], np.int64)
    short = [f.valid_points < MIN_VALID_POINTS for f in frames]
    # The tracker's and the estimator's warm-up: the frames before the first with enough points. A VIO has no
    # depth to give there, so they are counted apart from the frames it loses later.
    warmup = short.index(False) if False in short else len(short)
    under = sum(short)
    return {
        "frames": len(frames),
        "points_per_frame": {
            "mean": float(counts.mean()) if len(counts) else 0.0,
            "median": float(np.median(counts)) if len(counts) else 0.0,
            "min": int(counts.min()) if len(counts) else 0,
            "max": int(counts.max()) if len(counts) else 0,
        },
        "coverage_median": finite_median([f.coverage for f in frames]),
        "clark_evans_median": finite_median([f.clark_evans for f in frames]),
        "valid_range_m": list(VALID_RANGE_M),
        "frames_under_min_valid_points": {
            "min_valid_points": MIN_VALID_POINTS,
            "frames": int(under),
            "fraction": float(under / len(frames)) if frames else 0.0,
            "warmup_frames": int(warmup),
            "after_warmup": int(under - warmup),
        },
        "depth_error": error_by_depth(estimate, truth),
    }


def describe(summary: dict) -> str:
    """One line of a set's summary (``summarise`` plus the counted frame issues), for the commands."""
    ppf, err = summary.get("points_per_frame", {}), summary.get("depth_error", {})
    under = summary.get("frames_under_min_valid_points", {})
    issues = ", ".join(f"{k}: {v}" for k, v in summary.get("frame_issues", {}).items()) or "none"

    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f} %"

    def num(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    return (
        f"{ppf.get('median', 0):.0f} points per frame (median; mean {ppf.get('mean', 0):.1f}, min {ppf.get('min')}, "
        f"max {ppf.get('max')}); depth error {pct(err.get('rel_median'))} median, {pct(err.get('rel_p90'))} p90; "
        f"hull coverage {num(summary.get('coverage_median'))}, Clark-Evans {num(summary.get('clark_evans_median'))}; "
        f"{under.get('frames', 0)} of {summary.get('frames', 0)} frames under {under.get('min_valid_points')} "
        f"points in {summary.get('valid_range_m')} m ({under.get('warmup_frames', 0)} of them the warm-up); "
        f"frame issues: {issues}"
    )
