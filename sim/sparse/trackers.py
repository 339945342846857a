"""Feature trackers on rendered RGB sequences: where a VIO front end would have sparse points.

``vins`` is the VINS-Mono feature tracker front end (docs/design.md §5): CLAHE (3.0, 8x8), pyramidal LK
(21x21 window, OpenCV ``maxLevel`` 3 as VINS-Mono passes it), fundamental-matrix RANSAC (1 px, 0.99, on
points mapped to VINS-Mono's virtual 460 px camera), a min-distance mask (30 px) drawn around existing
tracks in order of track length, and new Shi–Tomasi corners (quality 0.01) up to 150 features; the
VINS-Fusion forward-backward check (<= 0.5 px) is optional. Its points spread over the whole image.

``xivo`` mimics the points VOID shipped (XIVO): FAST corners (XIVO's threshold 20, then 10 where those run
out), a small mask, and only tracks that have survived several frames are reported (the younger ones are listed
apart, ``TrackedFrame.unreported``), so points cluster on texture and blank walls stay mostly empty.

``truth`` gives perfect associations: each track is a true 3-D surface point (a pixel of the ground-truth
depth map back-projected with the true pose) and its pixel in later frames is its exact projection, kept
while the depth map shows it unoccluded. It is the reference that separates estimator error from tracker
error (the VIO's exactness check); it needs depth maps and poses, not images.

A tracker is fed frames in order (``track(image)``) and returns, per frame, the live tracks: an id, the
pixel (u = column, v = row, float, pixel centres at integers) and the age (frames observed, 1 = new).
Unlike VINS-Mono, the min-distance mask is an exact disc around each float position, so every pair of
reported points is at least the min distance apart (OpenCV's rasterised circle around a rounded centre can
leave a corner up to a pixel closer).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.sim.sparse.params import params_from, require_float, require_int
from visynth.sim.sparse.spec import DEFAULT_POINTS


@dataclass(frozen=True)
class TrackedFrame:
    """The live tracks of one frame (after outlier rejection and new detections)."""

    ids: np.ndarray  # (n,) int64, unique per tracker
    pixels: np.ndarray  # (n, 2) float64 (u, v)
    ages: np.ndarray  # (n,) int64, frames this track has been observed, including this one
    # Live tracks the tracker holds back (xivo: younger than min_track_age). A depth source may follow them
    # from their first frame, as XIVO's filter does before it reports a feature; they get no depth here.
    unreported: "TrackedFrame | None" = None

    def __post_init__(self) -> None:
        n = len(self.ids)
        if self.ids.shape != (n,) or self.pixels.shape != (n, 2) or self.ages.shape != (n,):
            raise ValueError(
                f"TrackedFrame arrays disagree: ids {self.ids.shape}, pixels {self.pixels.shape}, "
                f"ages {self.ages.shape}"
            )

    def __len__(self) -> int:
        return len(self.ids)

    def live(self) -> "TrackedFrame":
        """Every live track, the reported ones first and then the held-back ones."""
        if self.unreported is None or len(self.unreported) == 0:
            return self
        u = self.unreported
        return TrackedFrame(
            np.concatenate([self.ids, u.ids]),
            np.concatenate([self.pixels, u.pixels]),
            np.concatenate([self.ages, u.ages]),
        )

    @classmethod
    def empty(cls) -> "TrackedFrame":
        return cls(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0, np.int64))


@dataclass(frozen=True)
class FlowParams:
    """Tracking and outlier rejection shared by both trackers (VINS-Mono values)."""

    window_px: int = 21
    pyramid_levels: int = 3  # OpenCV maxLevel (levels above the full image), as VINS-Mono passes it
    lk_iterations: int = 30
    lk_epsilon: float = 0.01
    ransac_threshold_px: float = 1.0
    ransac_confidence: float = 0.99
    # VINS-Mono runs RANSAC on points mapped to a virtual camera of this focal length, so the threshold
    # means the same at every resolution; None runs it on raw pixels.
    ransac_focal_px: float | None = 460.0
    forward_backward: bool = False  # VINS-Fusion's reverse-flow check
    fb_max_error_px: float = 0.5
    border_px: int = 1

    def __post_init__(self) -> None:
        require_int("tracker window_px", self.window_px, 3)
        if self.window_px % 2 == 0:
            raise InputError(f"tracker window_px must be odd, got {self.window_px}")
        require_int("tracker pyramid_levels", self.pyramid_levels, 0)
        require_int("tracker lk_iterations", self.lk_iterations, 1)
        require_float("tracker lk_epsilon", self.lk_epsilon, 0.0, strict=True)
        require_float("tracker ransac_threshold_px", self.ransac_threshold_px, 0.0, strict=True)
        require_float("tracker ransac_confidence", self.ransac_confidence, 0.0, strict=True, maximum=1.0)
        if self.ransac_focal_px is not None:
            require_float("tracker ransac_focal_px", self.ransac_focal_px, 0.0, strict=True)
        require_float("tracker fb_max_error_px", self.fb_max_error_px, 0.0, strict=True)
        require_int("tracker border_px", self.border_px, 0)


@dataclass(frozen=True)
class VinsParams(FlowParams):
    max_features: int = DEFAULT_POINTS
    min_distance_px: float = 30.0
    quality_level: float = 0.01  # Shi–Tomasi, relative to the strongest corner
    block_size: int = 3
    clahe: bool = True
    clahe_clip_limit: float = 3.0
    clahe_tile_grid: int = 8

    def __post_init__(self) -> None:
        super().__post_init__()
        require_int("vins max_features", self.max_features, 1)
        require_float("vins min_distance_px", self.min_distance_px, 0.0)
        require_float("vins quality_level", self.quality_level, 0.0, strict=True, maximum=1.0)
        require_int("vins block_size", self.block_size, 1)
        require_float("vins clahe_clip_limit", self.clahe_clip_limit, 0.0, strict=True)
        require_int("vins clahe_tile_grid", self.clahe_tile_grid, 1)


@dataclass(frozen=True)
class XivoParams(FlowParams):
    max_features: int = DEFAULT_POINTS  # reported points per frame (the longest tracks first)
    max_tracks: int | None = None  # tracks kept alive (None: 3 x max_features), so enough of them mature
    min_track_age: int = 5  # frames a track must survive before it is reported ("converged")
    min_distance_px: float = 5.0  # the small mask
    fast_threshold: int = 20  # XIVO's released VOID config (cfg/void_params.json: FAST 20, non-max suppression)
    # When FAST at fast_threshold leaves fewer free corners than the tracks want, detect again at half the
    # threshold, down to this floor (None: never), each pass filling only the space still free. VOID's 500 and
    # 1500 sets tracked more features than XIVO's config asks for (150-200); FAST-20 finds ~500 a frame in our
    # rooms (4 s indoors, seeds 0-2: xivo:1500:vio 580 points a frame without the floor).
    fast_min_threshold: int | None = 10
    fast_nonmax: bool = True
    clahe: bool = False
    clahe_clip_limit: float = 3.0
    clahe_tile_grid: int = 8

    def __post_init__(self) -> None:
        super().__post_init__()
        require_int("xivo max_features", self.max_features, 1)
        if self.max_tracks is not None:
            require_int("xivo max_tracks", self.max_tracks, 1)
            if self.max_tracks < self.max_features:
                raise InputError(f"xivo max_tracks ({self.max_tracks}) must be >= max_features ({self.max_features})")
        require_int("xivo min_track_age", self.min_track_age, 1)
        require_float("xivo min_distance_px", self.min_distance_px, 0.0)
        require_int("xivo fast_threshold", self.fast_threshold, 1)
        if self.fast_min_threshold is not None:
            require_int("xivo fast_min_threshold", self.fast_min_threshold, 1)
            if self.fast_min_threshold > self.fast_threshold:
                raise InputError(
                    f"xivo fast_min_threshold ({self.fast_min_threshold}) must be <= fast_threshold "
                    f"({self.fast_threshold})"
                )
        require_float("xivo clahe_clip_limit", self.clahe_clip_limit, 0.0, strict=True)
        require_int("xivo clahe_tile_grid", self.clahe_tile_grid, 1)

    @property
    def tracks_alive(self) -> int:
        return 3 * self.max_features if self.max_tracks is None else self.max_tracks


@dataclass(frozen=True)
class TruthParams:
    max_features: int = DEFAULT_POINTS
    min_distance_px: float = 10.0  # new points keep this far from live ones (a grid of this spacing)
    border_px: int = 1
    occlusion_tolerance: float = 0.01  # relative depth difference above which the point is hidden

    def __post_init__(self) -> None:
        require_int("truth max_features", self.max_features, 1)
        require_float("truth min_distance_px", self.min_distance_px, 1.0)
        require_int("truth border_px", self.border_px, 0)
        require_float("truth occlusion_tolerance", self.occlusion_tolerance, 0.0, strict=True)


# --- building blocks (pure functions) --------------------------------------------------------------


def to_gray(image: np.ndarray) -> np.ndarray:
    """RGB uint8 H x W x 3 (or grey H x W) -> grey uint8 H x W."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise InputError(f"tracker frames must be uint8 images, got {image.dtype}")
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    raise InputError(f"tracker frames must be H x W x 3 RGB or H x W grey, got shape {image.shape}")


def _lk_criteria(p: FlowParams) -> tuple[int, int, float]:
    return (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, p.lk_iterations, p.lk_epsilon)


def track_lk(prev_gray: np.ndarray, gray: np.ndarray, pts: np.ndarray, p: FlowParams) -> tuple[np.ndarray, np.ndarray]:
    """Pyramidal LK from ``prev_gray`` to ``gray``: new positions (n, 2) float32 and success flags."""
    if len(pts) == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, bool)
    new, status, _ = cv2.calcOpticalFlowPyrLK(
        prev_gray,
        gray,
        pts.reshape(-1, 1, 2).astype(np.float32),
        None,
        winSize=(p.window_px, p.window_px),
        maxLevel=p.pyramid_levels,
        criteria=_lk_criteria(p),
    )
    return new.reshape(-1, 2), status.reshape(-1).astype(bool)


def forward_backward_ok(
    prev_gray: np.ndarray, gray: np.ndarray, prev_pts: np.ndarray, pts: np.ndarray, p: FlowParams
) -> np.ndarray:
    """VINS-Fusion's reverse check: track ``pts`` back into ``prev_gray`` (starting from ``prev_pts``, one
    pyramid level, as VINS-Fusion does) and keep points that land within ``fb_max_error_px`` of where they
    started."""
    if len(pts) == 0:
        return np.zeros(0, bool)
    back, status, _ = cv2.calcOpticalFlowPyrLK(
        gray,
        prev_gray,
        pts.reshape(-1, 1, 2).astype(np.float32),
        prev_pts.reshape(-1, 1, 2).astype(np.float32).copy(),
        winSize=(p.window_px, p.window_px),
        maxLevel=1,
        criteria=_lk_criteria(p),
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    error = np.linalg.norm(back.reshape(-1, 2) - prev_pts.reshape(-1, 2), axis=1)
    return status.reshape(-1).astype(bool) & (error <= p.fb_max_error_px)


def has_texture(gray: np.ndarray, pts: np.ndarray, block_px: int = 5, min_eig: float = 1e-6) -> np.ndarray:
    """True where the structure tensor's smaller eigenvalue at the (rounded) point is above ``min_eig``."""
    if len(pts) == 0:
        return np.zeros(0, bool)
    eig = cv2.cornerMinEigenVal(gray, block_px)
    h, w = gray.shape
    r = np.clip(np.rint(pts[:, 1]).astype(int), 0, h - 1)
    c = np.clip(np.rint(pts[:, 0]).astype(int), 0, w - 1)
    return eig[r, c] > min_eig


def in_border(pts: np.ndarray, shape: tuple[int, int], border_px: int) -> np.ndarray:
    """VINS-Mono's inBorder: the rounded pixel lies at least ``border_px`` inside the image."""
    h, w = shape
    x = np.rint(pts[:, 0])
    y = np.rint(pts[:, 1])
    return (x >= border_px) & (x < w - border_px) & (y >= border_px) & (y < h - border_px)


def fundamental_inliers(
    prev_pts: np.ndarray, pts: np.ndarray, K: np.ndarray | None, shape: tuple[int, int], p: FlowParams
) -> np.ndarray:
    """Fundamental-matrix RANSAC between consecutive frames (VINS-Mono's rejectWithF); fewer than 8 points
    or a degenerate fit keep everything, as VINS-Mono does."""
    n = len(pts)
    if n < 8:
        return np.ones(n, bool)
    a, b = prev_pts.astype(np.float64), pts.astype(np.float64)
    if K is not None and p.ransac_focal_px is not None:
        # VINS-Mono maps to a virtual camera (focal ransac_focal_px, centre at the image centre).
        h, w = shape
        fx, skew, cx, fy, cy = K[0, 0], K[0, 1], K[0, 2], K[1, 1], K[1, 2]
        centre = np.array([w / 2.0, h / 2.0])

        def virtual(q: np.ndarray) -> np.ndarray:
            y = (q[:, 1] - cy) / fy  # K is upper triangular: normalised coordinates without an inverse
            x = (q[:, 0] - cx - skew * y) / fx
            return p.ransac_focal_px * np.column_stack([x, y]) + centre

        a, b = virtual(a), virtual(b)
    _, inliers = cv2.findFundamentalMat(b, a, cv2.FM_RANSAC, p.ransac_threshold_px, p.ransac_confidence)
    if inliers is None:
        return np.ones(n, bool)
    return inliers.reshape(-1).astype(bool)


def greedy_min_distance(
    pts: np.ndarray, order: np.ndarray, min_distance_px: float, limit: int | None = None
) -> np.ndarray:
    """Visit ``pts`` in ``order`` and keep each one that is at least ``min_distance_px`` from every point
    kept before it (stopping after ``limit`` kept); returns the kept indices in visiting order."""
    order = np.asarray(order, dtype=np.int64)
    limit = len(order) if limit is None else limit
    if min_distance_px <= 0 or len(pts) < 2:
        return order[:limit]
    pts = np.asarray(pts, dtype=np.float64)
    pairs = cKDTree(pts).query_pairs(min_distance_px, output_type="ndarray")
    pairs = pairs[np.sum((pts[pairs[:, 0]] - pts[pairs[:, 1]]) ** 2, axis=1) < min_distance_px**2]  # strictly closer
    neighbours: list[list[int]] = [[] for _ in range(len(pts))]
    for i, j in pairs.tolist():
        neighbours[i].append(j)
        neighbours[j].append(i)
    kept: list[int] = []
    taken = [False] * len(pts)
    for i in order.tolist():
        if not any(taken[j] for j in neighbours[i]):
            kept.append(i)
            taken[i] = True
            if len(kept) == limit:
                break
    return np.asarray(kept, dtype=np.int64)


def exclusion_mask(shape: tuple[int, int], pts: np.ndarray, radius: float) -> np.ndarray:
    """uint8 mask, 255 where a new corner may go: 0 at every pixel centre strictly closer than ``radius``
    to a point (an exact disc around each float position, unlike cv2.circle around a rounded centre).

    Each disc is a run of pixels per image row; the runs are summed as +1/-1 steps and integrated along
    the rows, so the cost is one pass over the image plus O(points x radius)."""
    h, w = shape
    mask = np.full(shape, 255, np.uint8)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    if radius <= 0 or len(pts) == 0:
        return mask
    reach = int(np.ceil(radius))
    rows = np.floor(pts[:, 1])[:, None] + np.arange(-reach, reach + 1)[None, :]  # (n, 2 reach + 1)
    half2 = radius**2 - (rows - pts[:, 1, None]) ** 2
    cx = np.broadcast_to(pts[:, 0, None], rows.shape)
    run = (half2 > 0) & (rows >= 0) & (rows < h)
    rows, cx, half = rows[run].astype(np.int64), cx[run], np.sqrt(half2[run])
    first = np.maximum(np.floor(cx - half).astype(np.int64) + 1, 0)  # smallest x with x > cx - half
    last = np.minimum(np.ceil(cx + half).astype(np.int64) - 1, w - 1)  # largest x with x < cx + half
    run = first <= last
    steps = np.zeros((h, w + 1), np.int32)
    np.add.at(steps, (rows[run], first[run]), 1)
    np.add.at(steps, (rows[run], last[run] + 1), -1)
    mask[np.cumsum(steps[:, :w], axis=1) > 0] = 0
    return mask


def keep_spread(pts: np.ndarray, ages: np.ndarray, min_distance_px: float) -> np.ndarray:
    """VINS-Mono's setMask: visit tracks longest first and keep one only if it is at least
    ``min_distance_px`` from every track kept before it (kept indices, longest first)."""
    return greedy_min_distance(pts, np.argsort(-ages, kind="stable"), min_distance_px)


def _clahe(params: VinsParams | XivoParams):
    if not params.clahe:
        return None
    return cv2.createCLAHE(
        clipLimit=params.clahe_clip_limit, tileGridSize=(params.clahe_tile_grid, params.clahe_tile_grid)
    )


# --- trackers ----------------------------------------------------------------------------------------


class _FlowTracker:
    """Tracking state shared by both trackers: LK from the previous frame, checks, then new detections."""

    def __init__(self, params: VinsParams | XivoParams, K: np.ndarray | None) -> None:
        self.params = params
        self.K = None if K is None else np.asarray(K, dtype=np.float64)
        self._clahe = _clahe(params)
        self._prev: np.ndarray | None = None
        self._pts = np.zeros((0, 2), np.float32)
        self._ids = np.zeros(0, np.int64)
        self._ages = np.zeros(0, np.int64)
        self._next_id = 0
        # What the last frame dropped, by reason (for diagnostics and tests).
        self.last_drops: dict[str, int] = {}

    def _add(self, new_pts: np.ndarray) -> None:
        n = len(new_pts)
        self._pts = np.concatenate([self._pts, new_pts.astype(np.float32).reshape(-1, 2)])
        self._ids = np.concatenate([self._ids, np.arange(self._next_id, self._next_id + n, dtype=np.int64)])
        self._ages = np.concatenate([self._ages, np.ones(n, np.int64)])
        self._next_id += n

    def track(self, image: np.ndarray) -> TrackedFrame:
        p = self.params
        gray = to_gray(image)
        if self._clahe is not None:
            gray = self._clahe.apply(gray)
        if self._prev is not None and self._prev.shape != gray.shape:
            raise InputError(f"tracker frames changed size from {self._prev.shape[::-1]} to {gray.shape[::-1]} (W x H)")
        drops: dict[str, int] = {}
        if self._prev is not None and len(self._pts):
            prev_pts = self._pts
            new, found = track_lk(self._prev, gray, prev_pts, p)
            drops["lost"] = int(np.count_nonzero(~found))
            ok = found.copy()
            if p.forward_backward:
                consistent = forward_backward_ok(self._prev, gray, prev_pts, new, p)
                drops["forward_backward"] = int(np.count_nonzero(ok & ~consistent))
                ok &= consistent
            inside = in_border(new, gray.shape, p.border_px)
            drops["border"] = int(np.count_nonzero(ok & ~inside))
            ok &= inside
            # LK reports success from the previous patch's gradients alone, so a point can "track" into a
            # blank frame; a point whose new patch has no texture at all is lost, as a real sensor's would be.
            textured = has_texture(gray, new)
            drops["no_texture"] = int(np.count_nonzero(ok & ~textured))
            ok &= textured
            prev_pts, self._pts, self._ids, self._ages = prev_pts[ok], new[ok], self._ids[ok], self._ages[ok] + 1
            inliers = fundamental_inliers(prev_pts, self._pts, self.K, gray.shape, p)
            drops["fundamental"] = int(np.count_nonzero(~inliers))
            self._pts, self._ids, self._ages = self._pts[inliers], self._ids[inliers], self._ages[inliers]
        kept = keep_spread(self._pts, self._ages, p.min_distance_px)
        drops["min_distance"] = len(self._pts) - len(kept)
        self.last_drops = drops
        self._pts, self._ids, self._ages = self._pts[kept], self._ids[kept], self._ages[kept]
        wanted = self._wanted()
        # The mask only matters when there is room for new corners (and maxCorners = 0 would mean "no
        # limit" to OpenCV).
        if wanted > 0:
            self._detect(gray, exclusion_mask(gray.shape, self._pts, p.min_distance_px), wanted)
        self._prev = gray
        return self._report()

    @property
    def live_tracks(self) -> int:
        """Tracks alive now, reported or not (xivo holds young tracks back until they mature)."""
        return len(self._pts)

    def _wanted(self) -> int:
        raise NotImplementedError

    def _detect(self, gray: np.ndarray, mask: np.ndarray, wanted: int) -> None:
        raise NotImplementedError

    def _report(self) -> TrackedFrame:
        return TrackedFrame(self._ids.copy(), self._pts.astype(np.float64), self._ages.copy())


class VinsTracker(_FlowTracker):
    """The VINS-Mono feature tracker front end; ``K`` (3x3) maps points to its virtual RANSAC camera."""

    Params = VinsParams
    params: VinsParams

    def __init__(self, params: VinsParams | dict | None = None, K: np.ndarray | None = None) -> None:
        super().__init__(params_from(VinsParams, params, "vins tracker"), K)

    def _wanted(self) -> int:
        return self.params.max_features - len(self._pts)

    def _detect(self, gray: np.ndarray, mask: np.ndarray, wanted: int) -> None:
        corners = cv2.goodFeaturesToTrack(
            gray,
            maxCorners=wanted,
            qualityLevel=self.params.quality_level,
            minDistance=self.params.min_distance_px,
            mask=mask,
            blockSize=self.params.block_size,
        )
        if corners is not None:
            self._add(corners.reshape(-1, 2))


class XivoTracker(_FlowTracker):
    """FAST corners with a small mask; reports only tracks at least ``min_track_age`` frames old."""

    Params = XivoParams
    params: XivoParams

    def __init__(self, params: XivoParams | dict | None = None, K: np.ndarray | None = None) -> None:
        super().__init__(params_from(XivoParams, params, "xivo tracker"), K)
        self._fast = cv2.FastFeatureDetector_create(
            threshold=self.params.fast_threshold, nonmaxSuppression=self.params.fast_nonmax
        )

    def _wanted(self) -> int:
        return self.params.tracks_alive - len(self._pts)

    def _detect(self, gray: np.ndarray, mask: np.ndarray, wanted: int) -> None:
        threshold, floor = self.params.fast_threshold, self.params.fast_min_threshold
        while True:
            added = self._detect_at(gray, mask, wanted, threshold)
            if added >= wanted or floor is None or threshold <= floor:
                return
            # The new corners mask their neighbourhood too, so a weaker pass only fills the space still free.
            mask = exclusion_mask(gray.shape, self._pts, self.params.min_distance_px)
            wanted -= added
            threshold = max(threshold // 2, floor)

    def _detect_at(self, gray: np.ndarray, mask: np.ndarray, wanted: int, threshold: int) -> int:
        """FAST corners at ``threshold`` in ``mask``, strongest first and min_distance_px apart, as new tracks;
        returns how many (at most ``wanted``)."""
        self._fast.setThreshold(threshold)
        keypoints = self._fast.detect(gray, mask)  # FAST corners sit on integer pixels: the mask test is exact
        if not keypoints:
            return 0
        corners = np.array([k.pt for k in keypoints], dtype=np.float64)
        strongest_first = np.argsort(-np.array([k.response for k in keypoints]), kind="stable")
        # Greedy on a prefix of the order decides that prefix exactly as greedy on all of it would, so try
        # the strongest few first and widen only when they do not yield enough corners.
        prefix = 4 * wanted
        while True:
            candidates = strongest_first[:prefix]
            order = np.arange(len(candidates))
            accepted = candidates[
                greedy_min_distance(corners[candidates], order, self.params.min_distance_px, limit=wanted)
            ]
            if len(accepted) == wanted or prefix >= len(corners):
                break
            prefix *= 2
        self._add(corners[accepted])
        return len(accepted)

    def _report(self) -> TrackedFrame:
        mature = np.flatnonzero(self._ages >= self.params.min_track_age)
        mature = mature[np.argsort(-self._ages[mature], kind="stable")][: self.params.max_features]
        rest = np.setdiff1d(np.arange(len(self._ids)), mature)
        held = TrackedFrame(self._ids[rest].copy(), self._pts[rest].astype(np.float64), self._ages[rest].copy())
        return TrackedFrame(
            self._ids[mature].copy(), self._pts[mature].astype(np.float64), self._ages[mature].copy(), held
        )


class TruthTracker:
    """Perfect tracks from ground truth: ``track_truth(depth, T_world_cam)`` per frame, in order."""

    Params = TruthParams
    needs_truth = True

    def __init__(self, params: TruthParams | dict | None = None, K: np.ndarray | None = None) -> None:
        if K is None:
            raise InputError("the truth tracker needs the intrinsics K")
        self.params = params_from(TruthParams, params, "truth tracker")
        self.K = np.asarray(K, dtype=np.float64)
        self.points = np.zeros((0, 3))  # world points of the live tracks
        self._ids = np.zeros(0, np.int64)
        self._ages = np.zeros(0, np.int64)
        self._next_id = 0
        self.world_points: dict[int, np.ndarray] = {}  # every track's true point, by id (for checks)

    @property
    def live_tracks(self) -> int:
        return len(self._ids)

    def track(self, image: np.ndarray) -> TrackedFrame:
        raise InputError("the truth tracker follows true 3-D points: it needs depth maps and poses, not images")

    def _project(self, T_world_cam: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
        q = (points - c) @ R  # camera-frame coordinates (R^T (X - c))
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (q @ self.K.T)[:, :2] / q[:, 2:3]
        return uv, q[:, 2]

    def track_truth(self, depth: np.ndarray, T_world_cam: np.ndarray) -> TrackedFrame:
        p = self.params
        depth = np.asarray(depth, dtype=np.float64)
        h, w = depth.shape
        uv, z = self._project(T_world_cam, self.points)
        visible = (z > 0) & in_border(np.nan_to_num(uv, nan=-1e9), (h, w), p.border_px)
        r = np.clip(np.rint(uv[:, 1]).astype(np.int64) if len(uv) else np.zeros(0, np.int64), 0, h - 1)
        cl = np.clip(np.rint(uv[:, 0]).astype(np.int64) if len(uv) else np.zeros(0, np.int64), 0, w - 1)
        seen = depth[r, cl] if len(uv) else np.zeros(0)
        visible &= (seen > 0) & (np.abs(seen - z) <= p.occlusion_tolerance * np.maximum(z, 1e-9))
        self.points, self._ids, self._ages, uv = (
            self.points[visible],
            self._ids[visible],
            self._ages[visible] + 1,
            uv[visible],
        )
        wanted = p.max_features - len(self._ids)
        if wanted > 0:
            step = p.min_distance_px
            grid_u, grid_v = np.meshgrid(
                np.arange(p.border_px, w - p.border_px, step), np.arange(p.border_px, h - p.border_px, step)
            )
            cand = np.column_stack([grid_u.ravel(), grid_v.ravel()]).round().astype(np.int64)
            free = exclusion_mask((h, w), uv, p.min_distance_px)[cand[:, 1], cand[:, 0]] > 0
            d = depth[cand[:, 1], cand[:, 0]]
            cand, d = cand[free & (d > 0) & np.isfinite(d)], d[free & (d > 0) & np.isfinite(d)]
            if len(cand) > wanted:  # spread evenly over the free grid cells
                pick = np.linspace(0, len(cand) - 1, wanted).round().astype(np.int64)
                cand, d = cand[pick], d[pick]
            rays = np.column_stack([cand, np.ones(len(cand))]) @ np.linalg.inv(self.K).T
            new = (rays * d[:, None]) @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
            ids = np.arange(self._next_id, self._next_id + len(new), dtype=np.int64)
            self._next_id += len(new)
            self.world_points.update(zip(ids.tolist(), new))
            self.points = np.concatenate([self.points, new])
            self._ids = np.concatenate([self._ids, ids])
            self._ages = np.concatenate([self._ages, np.ones(len(new), np.int64)])
            uv = np.concatenate([uv, self._project(T_world_cam, new)[0]])
        order = np.argsort(-self._ages, kind="stable")  # longest tracks first, as the other trackers
        return TrackedFrame(self._ids[order].copy(), uv[order].astype(np.float64), self._ages[order].copy())


# Each tracker class names its settings dataclass (``Params``), so one table holds both.
TRACKERS: Registry[type] = Registry("tracker", {"vins": VinsTracker, "xivo": XivoTracker, "truth": TruthTracker})


def make_tracker(name: str, params: FlowParams | TruthParams | dict | None = None, K: np.ndarray | None = None):
    return TRACKERS.get(name)(params, K)


def track_frames(
    name: str, frames, params: FlowParams | dict | None = None, K: np.ndarray | None = None
) -> list[TrackedFrame]:
    """Run tracker ``name`` over ``frames`` (an iterable of images) in order."""
    tracker = make_tracker(name, params, K)
    return [tracker.track(frame) for frame in frames]
