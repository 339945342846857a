"""The VIO's settings: one validated dataclass, read strictly from a YAML file or a mapping.

Every value has a unit in its name or comment. The defaults are a modest VINS-Mono-like set-up: keyframes
by parallax (20 px at VINS-Mono's 460 px virtual focal length; VINS-Mono uses 10) or time, a 2 s fixed lag, 1 px pixel
noise behind a Huber kernel, and a chi-square gate at 99 % for two degrees of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import read_yaml_mapping

INITS = ("gt", "visual-inertial")


def _positive(where: str, value: Any, minimum: float = 0.0, strict: bool = True) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or value != value
        or value in (float("inf"), -float("inf"))
    ):
        raise InputError(f"vio {where} must be a finite number, got {value!r}")
    if value < minimum or (strict and value == minimum):
        raise InputError(f"vio {where} must be {'>' if strict else '>='} {minimum}, got {value!r}")


def _count(where: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise InputError(f"vio {where} must be an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class VioParams:
    init: str = "gt"  # "gt": the true state at the first frame (biases zero); "visual-inertial": SfM + IMU alignment
    lag_s: float = 2.0  # the fixed lag: states older than this (behind the newest keyframe) are marginalised
    # keyframes
    keyframe_parallax_px: float = 20.0  # mean track displacement since the last keyframe, at parallax_focal_px
    parallax_focal_px: float = 460.0  # VINS-Mono's virtual focal length: the threshold means the same at any size
    keyframe_max_interval_s: float = 0.3  # a keyframe at least this often (the IMU factor stays short)
    keyframe_min_interval_s: float = 0.05
    keyframe_min_common: float = 0.6  # or when fewer than this share of the last keyframe's tracks survive
    # vision
    pixel_sigma_px: float = 1.0
    huber_k: float = 1.345  # Huber threshold, in sigmas
    chi2_threshold: float = 9.21  # squared whitened reprojection error (2 dof, 99 %) that makes an outlier
    gate_sigma_px: float = 3.0  # pixel sigma of the gate before a new observation enters (prediction is rougher)
    min_parallax_deg: float = 1.0  # a landmark is created once its rays span at least this angle
    min_observations: int = 2  # keyframe observations a landmark is triangulated from
    max_landmark_outliers: int = 2  # a track whose observations fail the test this often is dropped
    min_depth_m: float = 0.05
    max_depth_m: float = 60.0
    # IMU: the noise of imu0.yaml times inflation, with a floor (an ideal IMU's zeros would make the factor singular)
    imu_noise_inflation: float = 1.0
    accel_noise_floor: float = 1e-3  # m/s^2/sqrt(Hz)
    gyro_noise_floor: float = 1e-4  # rad/s/sqrt(Hz)
    accel_walk_floor: float = 1e-4  # m/s^3/sqrt(Hz)
    gyro_walk_floor: float = 1e-5  # rad/s^2/sqrt(Hz)
    # priors at (re-)initialisation
    prior_position_m: float = 1e-3
    prior_rotation_rad: float = 1e-3
    prior_velocity_m_s: float = 1e-2
    prior_accel_bias: float = 0.1  # m/s^2
    prior_gyro_bias: float = 0.01  # rad/s
    # smoother
    relinearize_threshold: float = 0.1  # iSAM2 relinearises a variable whose update exceeds this
    iterations: int = 1  # iSAM2 updates per keyframe (1 = one Gauss-Newton step; the next keyframes refine)
    # a leaving keyframe's observations of a landmark are dropped, not marginalised, when the landmark keeps at
    # least this many on the keyframes that stay (keeps the window sparse; see vio.estimator._factors_leaving);
    # 0 marginalises everything: the most accurate, but the window fills in and slows down
    keep_observations: int = 0
    factorization: str = "CHOLESKY"  # iSAM2's "CHOLESKY" (3x faster) or "QR" (copes with poorly conditioned windows)
    # failure detection
    max_velocity_m_s: float = 10.0
    max_accel_bias: float = 1.0  # m/s^2
    max_gyro_bias: float = 0.3  # rad/s
    min_landmarks: int = 8  # a keyframe with fewer landmark observations counts as tracking lost
    # sparse depth (the ``vio`` source): a track without a landmark is triangulated from the VIO's own estimated
    # camera poses at every frame it was seen in (VOID's recipe: XIVO's poses, its tracks, post-processed)
    triangulate_tracks: bool = True
    # the VIO itself takes its landmarks from the first (longest) tracks only, as XIVO's filter holds a few
    # (VOID's tracker config asks for 150-200 features); the rest are triangulated from its poses (above)
    max_landmarks: int = 200
    # 2 views and 0.3 deg: VINS-Mono triangulates a feature once it has two observations (used_num >= 2) and
    # gates no angle. The VINS tracker replaces ~25 of its 150 tracks a frame, and a track seen once has no depth,
    # so 3 views and 0.5 deg left 115 points a frame (4 s indoors, seeds 0-2; 2 views at 0.5 deg: 116, at 0.3 deg:
    # 123), for a p90 error of 9.8 % (11.3 %): docs/results/2026-12-24-sparse-sources.md
    track_min_views: int = 2  # frames a track needs before it is triangulated
    track_max_views: int = 10  # views used, spread over the whole track (first and newest included)
    track_min_parallax_deg: float = 0.3  # between the first and newest ray
    track_max_reprojection_px: float = 3.0  # worst reprojection error of the fit
    # visual-inertial initialisation
    init_window_s: float = 1.5  # frames buffered for the SfM
    init_min_parallax_deg: float = 3.0  # median ray angle between the first and last init keyframes
    init_min_points: int = 30

    def __post_init__(self) -> None:
        if self.init not in INITS:
            raise InputError(f"vio init must be one of {list(INITS)}, got {self.init!r}")
        for name in (
            "lag_s",
            "keyframe_parallax_px",
            "parallax_focal_px",
            "keyframe_max_interval_s",
            "pixel_sigma_px",
            "huber_k",
            "chi2_threshold",
            "gate_sigma_px",
            "min_depth_m",
            "imu_noise_inflation",
            "accel_noise_floor",
            "gyro_noise_floor",
            "accel_walk_floor",
            "gyro_walk_floor",
            "prior_position_m",
            "prior_rotation_rad",
            "prior_velocity_m_s",
            "prior_accel_bias",
            "prior_gyro_bias",
            "relinearize_threshold",
            "max_velocity_m_s",
            "max_accel_bias",
            "max_gyro_bias",
            "init_window_s",
            "init_min_parallax_deg",
        ):
            _positive(name, getattr(self, name))
        _positive("keyframe_min_interval_s", self.keyframe_min_interval_s, 0.0, strict=False)
        _positive("min_parallax_deg", self.min_parallax_deg, 0.0, strict=False)
        _positive("keyframe_min_common", self.keyframe_min_common, 0.0, strict=False)
        if self.keyframe_min_common > 1:
            raise InputError(f"vio keyframe_min_common must be <= 1, got {self.keyframe_min_common!r}")
        _positive("max_depth_m", self.max_depth_m, self.min_depth_m)
        if self.keyframe_min_interval_s > self.keyframe_max_interval_s:
            raise InputError("vio keyframe_min_interval_s must be <= keyframe_max_interval_s")
        if self.lag_s <= self.keyframe_max_interval_s:
            raise InputError(
                f"vio lag_s ({self.lag_s}) must exceed keyframe_max_interval_s ({self.keyframe_max_interval_s}), "
                "or the window would hold a single keyframe"
            )
        if self.factorization not in ("QR", "CHOLESKY"):
            raise InputError(f"vio factorization must be 'QR' or 'CHOLESKY', got {self.factorization!r}")
        _count("min_observations", self.min_observations, 2)
        if self.keep_observations != 0:
            _count("keep_observations", self.keep_observations, 2)
        _count("max_landmark_outliers", self.max_landmark_outliers, 1)
        _count("iterations", self.iterations, 1)
        _count("min_landmarks", self.min_landmarks, 0)
        _count("init_min_points", self.init_min_points, 8)
        if not isinstance(self.triangulate_tracks, bool):
            raise InputError(f"vio triangulate_tracks must be true or false, got {self.triangulate_tracks!r}")
        _count("max_landmarks", self.max_landmarks, 1)
        _count("track_min_views", self.track_min_views, 2)
        _count("track_max_views", self.track_max_views, 2)
        if self.track_min_views > self.track_max_views:
            raise InputError(
                f"vio track_min_views ({self.track_min_views}) must be <= track_max_views ({self.track_max_views})"
            )
        _positive("track_min_parallax_deg", self.track_min_parallax_deg, 0.0, strict=False)
        _positive("track_max_reprojection_px", self.track_max_reprojection_px)

    @classmethod
    def from_mapping(
        cls, mapping: Mapping[str, Any] | None, where: str = "vio params", **overrides: Any
    ) -> "VioParams":
        return dataclass_from_mapping(cls, mapping, where, **overrides)

    @classmethod
    def from_file(cls, path: str | Path | None, **overrides: Any) -> "VioParams":
        mapping = read_yaml_mapping(path, "vio params file") if path is not None else {}
        return cls.from_mapping(mapping, str(path) if path is not None else "vio params", **overrides)
