"""Readers for real depth datasets (VOID, NYUv2, TartanAir) and sparse protocols for those without sparse depth.

Every reader returns ``DepthSample`` objects, so downstream code (precompute, evaluation) never needs to know
which dataset a frame came from. The readers live in their own modules (``training.datasets.void`` etc.) and
are imported from there; this module holds only the sample type they share.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from visynth.base.errors import InputError
from visynth.sim.sequence.codec import read_image_file


@dataclass(frozen=True)
class DepthSample:
    """One frame: RGB, metric ground truth, optional sparse metric depth, intrinsics.

    rgb: H x W x 3 uint8. depth_gt_m: H x W float32 metres, 0 = no value (planar depth, docs/design.md §3).
    sparse_depth_m / sparse_valid: H x W float32 metres and bool, both present or both None.
    K: 3x3 float64 pinhole intrinsics in pixels. pose: 4x4 float64 camera-to-world in the dataset's own world
    frame, or None (see each reader for the frame it uses). name: a stable, human-readable id.
    sparse_requested: how many points a sparse protocol asked for when the reader drew the sparse depth itself
    (None when the dataset ships its own); ``sparse_shortfall`` says how many it could not place.
    """

    name: str
    rgb: np.ndarray
    depth_gt_m: np.ndarray
    K: np.ndarray
    sparse_depth_m: np.ndarray | None = None
    sparse_valid: np.ndarray | None = None
    pose: np.ndarray | None = None
    sparse_requested: int | None = None

    def __post_init__(self) -> None:
        rgb, depth = self.rgb, self.depth_gt_m
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InputError(f"{self.name}: rgb must be H x W x 3 uint8, got {rgb.dtype} {rgb.shape}")
        if depth.shape != rgb.shape[:2] or depth.dtype != np.float32:
            raise InputError(
                f"{self.name}: ground-truth depth must be float32 of shape {rgb.shape[:2]}, "
                f"got {depth.dtype} {depth.shape}"
            )
        if self.K.shape != (3, 3):
            raise InputError(f"{self.name}: intrinsics K must be 3x3, got shape {self.K.shape}")
        if (self.sparse_depth_m is None) != (self.sparse_valid is None):
            raise InputError(f"{self.name}: sparse depth and its validity map come together or not at all")
        if self.sparse_depth_m is not None:
            if self.sparse_depth_m.shape != depth.shape or self.sparse_valid.shape != depth.shape:
                raise InputError(
                    f"{self.name}: sparse depth {self.sparse_depth_m.shape} and validity "
                    f"{self.sparse_valid.shape} must match the image size {depth.shape}"
                )
            if self.sparse_depth_m.dtype != np.float32 or self.sparse_valid.dtype != np.bool_:
                raise InputError(f"{self.name}: sparse depth is float32 and its validity map bool")
        if self.pose is not None and self.pose.shape != (4, 4):
            raise InputError(f"{self.name}: a pose is a 4x4 matrix, got shape {self.pose.shape}")

    @property
    def sparse_shortfall(self) -> int:
        if self.sparse_requested is None or self.sparse_valid is None:
            return 0
        return max(0, self.sparse_requested - int(np.count_nonzero(self.sparse_valid)))

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


def intrinsics_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Pinhole K (pixel centres at integer coordinates, docs/design.md §3)."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=np.float64)


def read_rgb_image(path) -> np.ndarray:
    """An 8-bit colour image file -> H x W x 3 uint8 RGB (OpenCV reads BGR; flipped here, once)."""
    image = read_image_file(path, "an 8-bit RGB image")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise InputError(f"{path}: expected an 8-bit 3-channel colour image, got {image.dtype} {image.shape}")
    code = cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB
    return np.ascontiguousarray(cv2.cvtColor(image, code))
