"""Reader for the VOID release (Wong et al. 2020; docs/design.md §5).

Layout (paths inside the list files are relative to the release root, as the VOID and VI-Depth tools use them):

    <root>/void_{150,500,1500}/{train,test}_{image,sparse_depth,validity_map,ground_truth,intrinsics}.txt
    <root>/void_N/data/<seq>/{image,sparse_depth,validity_map,ground_truth}/<ts>.png
    <root>/void_N/data/<seq>/absolute_pose/<ts>.txt      camera-to-world, 3x4 or 4x4 numpy text
    <root>/void_N/data/<seq>/K.txt                       3x3 numpy text

The PNG encoding belongs to ``sim.formats.void``; this module only finds and assembles the files.
``{split}_absolute_pose.txt`` is read when present (the public release has it); otherwise the pose is taken
from ``absolute_pose/<ts>.txt`` beside the image folder when that file exists, else it is None.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.sim.formats.depth import check_depth_finite
from visynth.sim.formats.void import read_depth_png, read_validity_png
from visynth.training.datasets import DepthSample, read_rgb_image

DENSITIES = (150, 500, 1500)
SPLITS = ("train", "test")
LIST_KINDS = ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics")


@dataclass(frozen=True)
class VoidFrameFiles:
    """The files that make one VOID frame."""

    image: Path
    sparse_depth: Path
    validity_map: Path
    ground_truth: Path
    intrinsics: Path
    absolute_pose: Path | None

    @property
    def name(self) -> str:
        # .../data/<seq>/image/<ts>.png -> "<seq>/<ts>"
        return f"{self.image.parent.parent.name}/{self.image.stem}"


def list_file_path(release_root: str | os.PathLike, density: int, split: str, kind: str) -> Path:
    return Path(release_root) / f"void_{density}" / f"{split}_{kind}.txt"


def read_list_file(path: str | os.PathLike) -> list[str]:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: VOID list file not found (expected one relative path per line)")
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


@lru_cache(maxsize=256)
def _read_intrinsics_cached(path: str) -> np.ndarray:
    if not Path(path).is_file():
        raise InputError(f"{path}: intrinsics file not found (expected a 3x3 numpy text matrix)")
    try:
        K = np.loadtxt(path, dtype=np.float64)
    except ValueError as error:
        raise InputError(f"{path}: not a numpy text matrix ({error}); expected a 3x3 K") from None
    if K.shape != (3, 3):
        raise InputError(f"{path}: expected a 3x3 intrinsics matrix, got shape {K.shape}")
    K.setflags(write=False)
    return K


def read_intrinsics(path: str | os.PathLike) -> np.ndarray:
    """K.txt -> 3x3 float64 (cached: every frame of a sequence shares one file)."""
    return _read_intrinsics_cached(str(path)).copy()


def read_pose(path: str | os.PathLike) -> np.ndarray:
    """absolute_pose/<ts>.txt (camera-to-world, 3x4 or 4x4) -> 4x4 float64."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: pose file not found (expected a 3x4 or 4x4 numpy text matrix)")
    try:
        pose = np.loadtxt(path, dtype=np.float64)
    except ValueError as error:
        raise InputError(f"{path}: not a numpy text matrix ({error}); expected a 3x4 or 4x4 pose") from None
    if pose.shape == (3, 4):
        pose = np.vstack([pose, [0.0, 0.0, 0.0, 1.0]])
    if pose.shape != (4, 4) or not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"{path}: expected a 3x4 or 4x4 rigid transform, got shape {pose.shape}")
    return pose


def _sibling_pose_path(image_path: Path) -> Path | None:
    candidate = image_path.parent.parent / "absolute_pose" / f"{image_path.stem}.txt"
    return candidate if candidate.is_file() else None


def void_frame_files(release_root: str | os.PathLike, density: int, split: str) -> list[VoidFrameFiles]:
    """Read the five (six with poses) list files of one density and split, checked to agree in length."""
    if density not in DENSITIES:
        raise InputError(f"VOID density must be one of {DENSITIES}, got {density!r}")
    if split not in SPLITS:
        raise InputError(f"VOID split must be one of {SPLITS}, got {split!r}")
    root = Path(release_root)
    if not root.is_dir():
        raise InputError(f"{root}: VOID release root not found (expected a folder holding void_{density}/)")
    lists = {kind: read_list_file(list_file_path(root, density, split, kind)) for kind in LIST_KINDS}
    pose_list_path = list_file_path(root, density, split, "absolute_pose")
    if pose_list_path.is_file():
        lists["absolute_pose"] = read_list_file(pose_list_path)
    lengths = {kind: len(entries) for kind, entries in lists.items()}
    if len(set(lengths.values())) != 1:
        raise InputError(
            f"{root / f'void_{density}'}: the {split} list files must list the same number of frames, got {lengths}"
        )
    frames = []
    for i in range(lengths["image"]):
        image = root / lists["image"][i]
        pose = root / lists["absolute_pose"][i] if "absolute_pose" in lists else _sibling_pose_path(image)
        frames.append(
            VoidFrameFiles(
                image=image,
                sparse_depth=root / lists["sparse_depth"][i],
                validity_map=root / lists["validity_map"][i],
                ground_truth=root / lists["ground_truth"][i],
                intrinsics=root / lists["intrinsics"][i],
                absolute_pose=pose,
            )
        )
    return frames


def read_void_frame(files: VoidFrameFiles) -> DepthSample:
    rgb = read_rgb_image(files.image)
    depth = check_depth_finite(read_depth_png(files.ground_truth), str(files.ground_truth))
    sparse = check_depth_finite(read_depth_png(files.sparse_depth), str(files.sparse_depth))
    valid = read_validity_png(files.validity_map)
    for path, array in ((files.ground_truth, depth), (files.sparse_depth, sparse), (files.validity_map, valid)):
        if array.shape != rgb.shape[:2]:
            raise InputError(f"{path}: size {array.shape} differs from its image {files.image} ({rgb.shape[:2]})")
    return DepthSample(
        name=files.name,
        rgb=rgb,
        depth_gt_m=depth,
        K=read_intrinsics(files.intrinsics),
        sparse_depth_m=sparse,
        sparse_valid=valid,
        pose=read_pose(files.absolute_pose) if files.absolute_pose is not None else None,
    )


class VoidDataset(Sequence):
    """VOID frames of one density and split, read lazily per index."""

    def __init__(self, release_root: str | os.PathLike, density: int = 150, split: str = "test"):
        self.release_root = Path(release_root)
        self.density = density
        self.split = split
        self.frames = void_frame_files(release_root, density, split)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> DepthSample:
        if not -len(self) <= index < len(self):
            raise IndexError(f"VOID {self.split} has {len(self)} frames, index {index} is out of range")
        return read_void_frame(self.frames[index])
