"""Metric depth for tracked points: the depth sources behind a sparse depth map.

A depth source turns the tracks of one frame into one depth per track (or drops the track, counting why).
Sources are registered in ``DEPTH_SOURCES``; this registry is the one place a new source plugs in. A source
may also have a ``finish()`` method, called once after the last frame (to write what it built on the way).

* ``gt`` — ground-truth depth at the tracked pixel (the paper's TartanAir proxy). Default ``nearest``:
  the depth of the pixel the point is written to, which is always a real surface sample. ``bilinear``
  interpolates the four neighbours only where they agree (relative spread <= ``edge_tolerance``) and
  falls back to the nearest pixel at a depth edge or next to an invalid pixel, so it never invents a
  "flying" depth between foreground and background.
* ``triangulated`` — each track is triangulated (``gtsam.triangulatePoint3``, DLT then Gauss-Newton
  refinement) from its last ``max_views`` observations, seen from poses that carry VIO-like error (white
  pose noise plus a seeded random-walk drift in position and in yaw about the world z axis, pivoting at
  the first camera centre) and with pixel noise on every observation. Its depth is the z of the point in
  the current *estimated* camera frame, as a VIO would report it. Tracks younger than ``min_age``
  observations or with less than ``min_parallax_deg`` between their first and current ray are dropped.
  Error therefore grows with depth and falls with parallax. An optional ``outlier_rate`` makes a track a
  persistent outlier (a mis-associated landmark): its depth is scaled by a factor whose log is uniform in
  ±[ln outlier_min_factor, ln outlier_max_factor].

* ``vio`` — registered by the ``vio`` package (``visynth.vio.source``): the landmarks of a real visual-inertial
  odometry run on the tracks and the sequence's own IMU, and every other track triangulated from the VIO's
  own estimated poses (VOID's recipe). It also writes ``vio/<name>/`` (trajectory, report).

Noise levels are in units per frame (the drift is a random walk with the given step per frame); the
defaults are a modest VIO, not a calibrated model of any one system — set them for your study.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.base.seeding import stream
from visynth.sim.frames import invert_pose, make_pose
from visynth.sim.sparse.params import params_from, require_float, require_int
from visynth.sim.sparse.trackers import TrackedFrame

if TYPE_CHECKING:
    import gtsam


@dataclass(frozen=True)
class PointDepths:
    """One depth per track of a frame: ``depth[i]`` metres where ``kept[i]``, else 0."""

    depth: np.ndarray  # (n,) float32
    kept: np.ndarray  # (n,) bool
    dropped: dict[str, int]  # why tracks were dropped, by reason

    def __post_init__(self) -> None:
        if self.depth.shape != self.kept.shape or self.depth.ndim != 1:
            raise ValueError(f"PointDepths arrays disagree: depth {self.depth.shape}, kept {self.kept.shape}")


class DepthSource(Protocol):
    """Depth for tracked points, frame by frame, in frame order."""

    def depths(self, frame_index: int, tracked: TrackedFrame, depth_gt: np.ndarray | None) -> PointDepths: ...


@dataclass(frozen=True)
class DepthContext:
    """What every depth source may use: intrinsics, ground-truth poses (T_world_cam, camera-to-world,
    OpenCV camera axes) and the job's root seed; for sources that read the sequence's other streams (the
    IMU) or write beside the sparse set, the sequence (``sim.sequence.Sequence``) and the set's name."""

    K: np.ndarray
    poses: np.ndarray | None
    seed: int
    sequence: Any = None
    name: str = ""


def check_intrinsics(K: Any) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise InputError(f"intrinsics K must be a finite 3x3 matrix, got shape {K.shape}")
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
        raise InputError("intrinsics K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    return K


def check_poses(poses: Any) -> np.ndarray:
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.all(np.isfinite(poses)):
        raise InputError(f"poses must be a finite (N, 4, 4) array of T_world_cam, got shape {poses.shape}")
    R = poses[:, :3, :3]
    if not np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-4) or not np.allclose(
        np.linalg.det(R), 1.0, atol=1e-4
    ):
        raise InputError("poses must be rigid transforms (orthonormal rotations with determinant +1)")
    if not np.allclose(poses[:, 3], [0, 0, 0, 1]):
        raise InputError("poses must have a last row of [0, 0, 0, 1]")
    return poses


# --- ground truth ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GtDepthParams:
    interpolation: str = "nearest"  # "nearest" | "bilinear" (see the module docstring)
    edge_tolerance: float = 0.05  # bilinear: max (max - min) / min of the four neighbours

    def __post_init__(self) -> None:
        if self.interpolation not in ("nearest", "bilinear"):
            raise InputError(f"gt depth interpolation must be 'nearest' or 'bilinear', got {self.interpolation!r}")
        require_float("gt depth edge_tolerance", self.edge_tolerance, 0.0)


def valid_depth(depth: np.ndarray) -> np.ndarray:
    """Where a depth map holds a value (finite and > 0)."""
    return np.isfinite(depth) & (depth > 0)


def sample_depth(depth_gt: np.ndarray, pixels: np.ndarray, params: GtDepthParams) -> tuple[np.ndarray, np.ndarray]:
    """Depth at float pixels (u, v): (depth float32 with 0 where invalid, valid flags)."""
    h, w = depth_gt.shape
    u, v = pixels[:, 0], pixels[:, 1]
    col = np.clip(np.rint(u).astype(np.int64), 0, w - 1)
    row = np.clip(np.rint(v).astype(np.int64), 0, h - 1)
    d = depth_gt[row, col].astype(np.float64)
    if params.interpolation == "bilinear" and len(pixels):
        x0 = np.clip(np.floor(u).astype(np.int64), 0, w - 2)
        y0 = np.clip(np.floor(v).astype(np.int64), 0, h - 2)
        fx, fy = np.clip(u - x0, 0, 1), np.clip(v - y0, 0, 1)
        q = np.stack(
            [depth_gt[y0, x0], depth_gt[y0, x0 + 1], depth_gt[y0 + 1, x0], depth_gt[y0 + 1, x0 + 1]], axis=1
        ).astype(np.float64)
        ok = np.all(valid_depth(q), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            smooth = ok & ((q.max(axis=1) - q.min(axis=1)) <= params.edge_tolerance * q.min(axis=1))
        blend = q[:, 0] * (1 - fx) * (1 - fy) + q[:, 1] * fx * (1 - fy) + q[:, 2] * (1 - fx) * fy + q[:, 3] * fx * fy
        d = np.where(smooth, blend, d)
    ok = valid_depth(d)
    return np.where(ok, d, 0.0).astype(np.float32), ok


class GroundTruthDepth:
    def __init__(self, context: DepthContext, params: GtDepthParams) -> None:
        self.params = params

    def depths(self, frame_index: int, tracked: TrackedFrame, depth_gt: np.ndarray | None) -> PointDepths:
        if depth_gt is None:
            raise InputError("the 'gt' depth source needs ground-truth depth maps")
        d, ok = sample_depth(depth_gt, tracked.pixels, self.params)
        return PointDepths(d, ok, {"invalid_gt": int(np.count_nonzero(~ok))})


# --- triangulated, with VIO-like error ----------------------------------------------------------------


@dataclass(frozen=True)
class TriangulationParams:
    pixel_noise_px: float = 0.5  # std of white noise on every observation
    position_noise_m: float = 0.002  # std of white pose noise per frame (world position)
    rotation_noise_rad: float = 0.0005  # std of white attitude noise per frame (each axis, camera frame)
    position_drift_m: float = 0.001  # random-walk step per frame (each world axis)
    yaw_drift_rad: float = 0.0002  # random-walk step per frame about world z
    min_age: int = 5  # observations a track needs before it is triangulated
    max_views: int = 10  # sliding window of observations used (VINS-Mono keeps 10 frames)
    min_parallax_deg: float = 1.0  # angle between the first and the current ray in the window
    max_reprojection_px: float | None = 4.0  # drop fits whose worst reprojection error exceeds this
    refine: bool = True  # Gauss-Newton after the DLT (gtsam's optimize=True)
    outlier_rate: float = 0.0  # fraction of tracks that are persistent outliers
    outlier_min_factor: float = 1.25
    outlier_max_factor: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "pixel_noise_px",
            "position_noise_m",
            "rotation_noise_rad",
            "position_drift_m",
            "yaw_drift_rad",
            "min_parallax_deg",
        ):
            require_float(f"triangulated {name}", getattr(self, name), 0.0)
        require_int("triangulated min_age", self.min_age, 2)
        require_int("triangulated max_views", self.max_views, 2)
        if self.min_age > self.max_views:
            raise InputError(f"triangulated min_age ({self.min_age}) must be <= max_views ({self.max_views})")
        if self.max_reprojection_px is not None:
            require_float("triangulated max_reprojection_px", self.max_reprojection_px, 0.0, strict=True)
        require_float("triangulated outlier_rate", self.outlier_rate, 0.0, maximum=1.0)
        require_float("triangulated outlier_min_factor", self.outlier_min_factor, 1.0)
        require_float("triangulated outlier_max_factor", self.outlier_max_factor, self.outlier_min_factor)


def vio_like_poses(poses: np.ndarray, params: TriangulationParams, rng: np.random.Generator) -> np.ndarray:
    """Ground-truth poses T_world_cam -> poses as a drifting, noisy VIO would estimate them.

    Drift: a random walk in world position and in yaw (about world z through the first camera centre),
    zero at frame 0. Noise: white position noise (world) and white attitude noise (camera frame).
    """
    n = len(poses)
    position_walk = np.cumsum(rng.normal(0.0, params.position_drift_m, (n, 3)), axis=0)
    yaw_walk = np.cumsum(rng.normal(0.0, params.yaw_drift_rad, n))
    position_walk -= position_walk[0]
    yaw_walk -= yaw_walk[0]
    position_noise = rng.normal(0.0, params.position_noise_m, (n, 3))
    attitude_noise = Rotation.from_rotvec(rng.normal(0.0, params.rotation_noise_rad, (n, 3))).as_matrix()

    yaw = Rotation.from_rotvec(np.outer(yaw_walk, [0.0, 0.0, 1.0])).as_matrix()
    pivot = poses[0, :3, 3]
    centres = np.einsum("nij,nj->ni", yaw, poses[:, :3, 3] - pivot) + pivot + position_walk + position_noise
    rotations = yaw @ poses[:, :3, :3] @ attitude_noise
    return make_pose(rotations, centres)


class Triangulator:
    """Each live track's observations and its multi-view triangulation (``gtsam.triangulatePoint3``, DLT then
    Gauss-Newton) from the camera poses its frames were seen from: the estimator's own poses (the ``vio``
    source, VOID's recipe) or VIO-like noisy ones (``triangulated``). Frames come in order; a lost track is
    forgotten (ids are unique).

    ``max_views`` observations are used: the last ones (``spread=False``, a sliding window as VINS-Mono keeps),
    or ones spread evenly over the whole track, first and newest included (``spread=True``, the most parallax).
    ``refit_growth`` > 0 keeps a track's point until its history has grown by that fraction (a landmark stays
    put between fits, so the cost per track grows with the log of its length); a track that could not be fitted
    (too little parallax yet) is tried again sooner, once its history has grown by a quarter of that. 0 fits
    every frame.
    """

    def __init__(
        self,
        K: np.ndarray,
        *,
        min_age: int,
        max_views: int,
        min_parallax_deg: float,
        max_reprojection_px: float | None,
        refine: bool = True,
        spread: bool = False,
        refit_growth: float = 0.0,
    ) -> None:
        # gtsam is imported here, on the first triangulation, not with the module: it costs every command that
        # imports sim.sparse about 0.6 s at start-up, and only the triangulated and vio sources need it.
        import gtsam

        self._gtsam = gtsam
        self.K = np.asarray(K, dtype=np.float64)
        self._cal = gtsam.Cal3_S2(self.K[0, 0], self.K[1, 1], self.K[0, 1], self.K[0, 2], self.K[1, 2])
        self._Kinv = np.linalg.inv(self.K)
        self.min_age, self.max_views, self.refine = min_age, max_views, refine
        self.max_reprojection_px, self.spread, self.refit_growth = max_reprojection_px, spread, refit_growth
        self._cos_min_parallax = float(np.cos(np.radians(min_parallax_deg)))
        self._pose: dict[int, tuple[gtsam.Pose3, np.ndarray]] = {}  # frame -> (world_from_cam, cam_from_world)
        self._history: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}  # id -> [(frame, pixel, ray)]
        self._fits: dict[int, tuple[int, np.ndarray | None, str]] = {}  # id -> (observations at fit, X, why)

    def observe(self, frame: int, ids: np.ndarray, pixels: np.ndarray, T_world_cam: np.ndarray) -> None:
        """The live tracks of ``frame`` (pixels as observed) and the pose they were seen from."""
        self._pose[frame] = (self._gtsam.Pose3(T_world_cam), invert_pose(T_world_cam))
        rays = np.column_stack([pixels, np.ones(len(pixels))]) @ (T_world_cam[:3, :3] @ self._Kinv).T
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        live = {}
        keep = self.max_views if not self.spread else None
        for track_id, uv, ray in zip(np.asarray(ids).tolist(), pixels, rays):
            obs = self._history.get(track_id, [])
            obs.append((frame, uv, ray))
            live[track_id] = obs[-keep:] if keep else obs
        self._history = live
        self._fits = {i: f for i, f in self._fits.items() if i in live}
        used = {f for obs in live.values() for f, _, _ in obs}
        self._pose = {f: v for f, v in self._pose.items() if f in used}

    def _views(self, obs: list) -> list:
        if not self.spread or len(obs) <= self.max_views:
            return obs[-self.max_views :]
        return [obs[i] for i in np.unique(np.rint(np.linspace(0, len(obs) - 1, self.max_views)).astype(np.int64))]

    def point(self, track_id: int) -> tuple[np.ndarray | None, str]:
        """The track's world point, or (None, why it has none: young, parallax, degenerate, cheirality,
        reprojection)."""
        obs = self._history[track_id]
        fit = self._fits.get(track_id)
        if fit is not None:
            growth = self.refit_growth if fit[1] is not None else 0.25 * self.refit_growth
            if len(obs) < fit[0] * (1.0 + growth):
                return fit[1], fit[2]
        X, why = self.triangulate(self._views(obs))
        if self.refit_growth > 0:
            self._fits[track_id] = (len(obs), X, why)
        return X, why

    def triangulate(self, observations: list[tuple[int, np.ndarray, np.ndarray]]) -> tuple[np.ndarray | None, str]:
        """World point from observations [(frame, pixel, its unit ray in the world)], or (None, why)."""
        if len(observations) < self.min_age:
            return None, "young"
        if observations[0][2] @ observations[-1][2] > self._cos_min_parallax:
            return None, "parallax"
        frames = [f for f, _, _ in observations]
        pixels = np.array([uv for _, uv, _ in observations])
        try:
            X = np.asarray(
                self._gtsam.triangulatePoint3(
                    [self._pose[f][0] for f in frames], self._cal, list(pixels), rank_tol=1e-9, optimize=self.refine
                )
            ).reshape(3)
        except RuntimeError:  # gtsam's under-constrained / cheirality exceptions
            return None, "degenerate"
        T_cw = np.array([self._pose[f][1] for f in frames])
        X_cam = T_cw[:, :3, :3] @ X + T_cw[:, :3, 3]
        if not np.all(np.isfinite(X_cam)) or np.any(X_cam[:, 2] <= 0):
            return None, "cheirality"
        if self.max_reprojection_px is not None:
            projected = X_cam @ self.K.T
            residual = np.linalg.norm(projected[:, :2] / projected[:, 2:3] - pixels, axis=1)
            if residual.max() > self.max_reprojection_px:
                return None, "reprojection"
        return X, ""


class TriangulatedDepth:
    """Multi-view triangulation of every track from VIO-like poses; keeps the noisy observation history
    of live tracks, so frames must come in order."""

    def __init__(self, context: DepthContext, params: TriangulationParams) -> None:
        if context.poses is None:
            raise InputError("the 'triangulated' depth source needs camera poses (T_world_cam per frame)")
        self.params = params
        self.K = context.K
        rng_pose = stream(context.seed, "sparse", "triangulated", "pose")
        self._pixel_rng = stream(context.seed, "sparse", "triangulated", "pixel")
        self._outlier_rng = stream(context.seed, "sparse", "triangulated", "outlier")
        self.estimated_poses = vio_like_poses(context.poses, params, rng_pose)
        self._cam_from_world = invert_pose(self.estimated_poses)
        self._triangulator = Triangulator(
            self.K,
            min_age=params.min_age,
            max_views=params.max_views,
            min_parallax_deg=params.min_parallax_deg,
            max_reprojection_px=params.max_reprojection_px,
            refine=params.refine,
        )
        self._outlier_factor: dict[int, float] = {}
        self._last_frame = -1

    def _outlier(self, track_id: int) -> float:
        if track_id not in self._outlier_factor:  # drawn once per track: outliers persist, like a bad landmark
            factor = 1.0
            if self._outlier_rng.random() < self.params.outlier_rate:
                log_factor = self._outlier_rng.uniform(
                    np.log(self.params.outlier_min_factor), np.log(self.params.outlier_max_factor)
                )
                factor = float(np.exp(log_factor * self._outlier_rng.choice([-1.0, 1.0])))
            self._outlier_factor[track_id] = factor
        return self._outlier_factor[track_id]

    def depths(self, frame_index: int, tracked: TrackedFrame, depth_gt: np.ndarray | None) -> PointDepths:
        if frame_index <= self._last_frame:
            raise InputError(
                f"triangulated depth needs frames in order; got frame {frame_index} after {self._last_frame}"
            )
        if not 0 <= frame_index < len(self.estimated_poses):
            raise InputError(f"frame {frame_index} has no pose (poses cover {len(self.estimated_poses)} frames)")
        self._last_frame = frame_index
        live = tracked.live()  # held-back young tracks too (xivo), as the estimator follows them before it reports
        pixels = live.pixels + self._pixel_rng.normal(0.0, self.params.pixel_noise_px, live.pixels.shape)
        self._triangulator.observe(frame_index, live.ids, pixels, self.estimated_poses[frame_index])
        n = len(tracked)
        depth = np.zeros(n, np.float32)
        kept = np.zeros(n, bool)
        dropped: dict[str, int] = {}
        T_cw = self._cam_from_world[frame_index]
        for i, track_id in enumerate(tracked.ids.tolist()):
            X, why = self._triangulator.point(track_id)
            if X is None:
                dropped[why] = dropped.get(why, 0) + 1
                continue
            z = float(T_cw[2, :3] @ X + T_cw[2, 3]) * self._outlier(track_id)
            depth[i], kept[i] = z, True
        return PointDepths(depth, kept, dropped)


# --- the registry: the one place a depth source is added ----------------------------------------------


@dataclass(frozen=True)
class DepthSourceSpec:
    params: type  # the settings dataclass
    build: Callable[[DepthContext, Any], DepthSource]
    needs_poses: bool


# Packages above sim add their own sources here, so sim never imports them: the VIO declares "vio" in the
# "visynth.depth_sources" entry-point group (pyproject.toml), found in every process, and registers it when
# visynth.vio is imported.
DEPTH_SOURCES: Registry[DepthSourceSpec] = Registry(
    "depth source",
    {
        "gt": DepthSourceSpec(GtDepthParams, GroundTruthDepth, needs_poses=False),
        "triangulated": DepthSourceSpec(TriangulationParams, TriangulatedDepth, needs_poses=True),
    },
    plugins="visynth.depth_sources",
)


def make_depth_source(name: str, context: DepthContext, params: Any = None) -> DepthSource:
    spec = DEPTH_SOURCES.get(name)
    return spec.build(context, params_from(spec.params, params, f"{name} depth source"))
