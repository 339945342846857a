"""Reader for TartanAir (Wang et al. 2020; docs/design.md §5).

    <root>/<env>/<Easy|Hard>/P000/image_left/000000_left.png        uint8 RGB, 640 x 480
    <root>/<env>/<Easy|Hard>/P000/depth_left/000000_left_depth.npy  float32 metres
    <root>/<env>/<Easy|Hard>/P000/pose_left.txt                     tx ty tz qx qy qz qw per frame (NED)

Intrinsics fx = fy = 320, cx = 320, cy = 240. Downloads often nest one more folder (``<env>/<env>/Easy``), so
sequences are found as any folder under the root holding ``image_left/``. The poses stay as the file gives
them (NED body pose, one row per frame, no timestamps): converting NED to the camera frame is the job of the
one conversion function docs/design.md §3 names, so ``DepthSample.pose`` is None here and the raw rows are
``TartanAirSequence.poses_ned`` / ``TartanAirDataset.pose_ned(i)``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.sim.formats.depth import check_depth_finite
from visynth.training.datasets import DepthSample, intrinsics_matrix, read_rgb_image

TARTANAIR_K = intrinsics_matrix(320.0, 320.0, 320.0, 240.0)
IMAGE_DIR, DEPTH_DIR, POSE_FILE = "image_left", "depth_left", "pose_left.txt"
IMAGE_SUFFIX, DEPTH_SUFFIX = "_left.png", "_left_depth.npy"


def read_pose_file(path: str | os.PathLike) -> np.ndarray:
    """pose_left.txt -> (N, 7) float64 rows tx ty tz qx qy qz qw, as written (NED)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: TartanAir pose file not found (expected rows 'tx ty tz qx qy qz qw')")
    try:
        poses = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as error:
        raise InputError(f"{path}: not numeric text ({error}); expected rows 'tx ty tz qx qy qz qw'") from None
    if poses.shape[1:] != (7,):
        raise InputError(f"{path}: expected 7 columns 'tx ty tz qx qy qz qw', got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise InputError(f"{path}: pose rows hold NaN or inf")
    return poses


@dataclass(frozen=True)
class TartanAirSequence:
    path: Path
    name: str
    frame_ids: tuple[str, ...]
    poses_ned: np.ndarray

    def image_path(self, i: int) -> Path:
        return self.path / IMAGE_DIR / f"{self.frame_ids[i]}{IMAGE_SUFFIX}"

    def depth_path(self, i: int) -> Path:
        return self.path / DEPTH_DIR / f"{self.frame_ids[i]}{DEPTH_SUFFIX}"

    def __len__(self) -> int:
        return len(self.frame_ids)


def load_sequence(path: str | os.PathLike, root: str | os.PathLike | None = None) -> TartanAirSequence:
    """Index one sequence folder; checks that images, depths and pose rows agree one to one."""
    path = Path(path)
    image_dir, depth_dir = path / IMAGE_DIR, path / DEPTH_DIR
    if not image_dir.is_dir():
        raise InputError(f"{image_dir}: folder not found (expected TartanAir's image_left/NNNNNN{IMAGE_SUFFIX})")
    if not depth_dir.is_dir():
        raise InputError(f"{depth_dir}: folder not found (expected TartanAir's depth_left/NNNNNN{DEPTH_SUFFIX})")
    image_names = (p.name for p in image_dir.iterdir() if p.name.endswith(IMAGE_SUFFIX))
    frame_ids = tuple(sorted(name[: -len(IMAGE_SUFFIX)] for name in image_names))
    if not frame_ids:
        raise InputError(f"{image_dir}: no NNNNNN{IMAGE_SUFFIX} images")
    depth_ids = {p.name[: -len(DEPTH_SUFFIX)] for p in depth_dir.iterdir() if p.name.endswith(DEPTH_SUFFIX)}
    missing = [f for f in frame_ids if f not in depth_ids]
    if missing:
        raise InputError(f"{depth_dir}: no depth for {len(missing)} images, first {missing[0]}{DEPTH_SUFFIX}")
    poses = read_pose_file(path / POSE_FILE)
    if len(poses) != len(frame_ids):
        raise InputError(
            f"{path / POSE_FILE}: {len(poses)} pose rows for {len(frame_ids)} images (expected one row per image)"
        )
    name = path.relative_to(root).as_posix() if root is not None else path.name
    return TartanAirSequence(path=path, name=name, frame_ids=frame_ids, poses_ned=poses)


def find_sequences(root: str | os.PathLike) -> list[TartanAirSequence]:
    """Every sequence (a folder holding image_left/) under ``root``, sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: TartanAir root not found (expected <env>/<Easy|Hard>/P000/ folders)")
    folders = sorted(p.parent for p in root.rglob(IMAGE_DIR) if p.is_dir())
    if not folders:
        raise InputError(f"{root}: no TartanAir sequences (no <env>/<Easy|Hard>/P000/{IMAGE_DIR}/ folder)")
    return [load_sequence(folder, root) for folder in folders]


def read_depth_npy(path: Path, expected_hw: tuple[int, int]) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"{path}: depth file not found (expected float32 metres, shape {expected_hw})")
    try:
        depth = np.load(path, allow_pickle=False)
    except ValueError as error:
        raise InputError(f"{path}: not a .npy array ({error})") from None
    if depth.shape != expected_hw or depth.dtype.kind != "f":
        raise InputError(f"{path}: expected float metres of shape {expected_hw}, got {depth.dtype} {depth.shape}")
    return check_depth_finite(depth.astype(np.float32, copy=False), str(path))


class TartanAirDataset(Sequence):
    """All frames of the sequences under a root (or the named ones), read lazily per index.

    ``sequences`` picks sequences by name relative to the root (e.g. "abandonedfactory/Easy/P000").
    ``K`` overrides TartanAir's intrinsics for data written in the same layout with another camera.
    """

    def __init__(self, root: str | os.PathLike, sequences: Sequence[str] | None = None, K: np.ndarray | None = None):
        self.root = Path(root)
        found = find_sequences(self.root)
        if sequences is not None:
            by_name = {s.name: s for s in found}
            unknown = [name for name in sequences if name not in by_name]
            if unknown:
                raise InputError(f"{self.root}: no sequence {unknown[0]!r}; found {sorted(by_name)}")
            found = [by_name[name] for name in sequences]
        self.sequences = found
        self.K = TARTANAIR_K.copy() if K is None else np.asarray(K, dtype=np.float64)
        if self.K.shape != (3, 3):
            raise InputError(f"intrinsics K must be 3x3, got shape {self.K.shape}")
        self._index = [(s, i) for s, seq in enumerate(self.sequences) for i in range(len(seq))]

    def __len__(self) -> int:
        return len(self._index)

    def _locate(self, index: int) -> tuple[TartanAirSequence, int]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"TartanAir set has {len(self)} frames, index {index} is out of range")
        s, i = self._index[index]
        return self.sequences[s], i

    def pose_ned(self, index: int) -> np.ndarray:
        """The raw pose row (tx ty tz qx qy qz qw, NED) of frame ``index``."""
        sequence, i = self._locate(index)
        return sequence.poses_ned[i].copy()

    def __getitem__(self, index: int) -> DepthSample:
        sequence, i = self._locate(index)
        rgb = read_rgb_image(sequence.image_path(i))
        depth = read_depth_npy(sequence.depth_path(i), rgb.shape[:2])
        return DepthSample(name=f"{sequence.name}/{sequence.frame_ids[i]}", rgb=rgb, depth_gt_m=depth, K=self.K.copy())
