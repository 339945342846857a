"""Reader for NYU Depth v2 labeled (``nyu_depth_v2_labeled.mat``) and its official split (docs/design.md §5).

The .mat is MATLAB v7.3, i.e. HDF5; MATLAB stores column-major, so h5py sees the axes reversed:
``images`` (1449, 3, 640, 480) = (N, C, W, H) uint8 and ``depths`` (1449, 640, 480) = (N, W, H) float metres.
A frame is transposed back to H x W (x 3) here and nowhere else. ``splits.mat`` (MATLAB v5, scipy) holds
``trainNdxs`` (795) and ``testNdxs`` (654), 1-based. The real file is 2.8 GB, so frames are read one index at
a time from an h5py handle opened lazily in each process (a handle does not survive a DataLoader fork).

NYUv2 has no sparse depth; pass a protocol from ``training.datasets.sparse_protocols`` to draw it, seeded per
frame, so frame k always gets the same points for the same seed whatever the split or order.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np
import scipy.io

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.sim.formats.depth import check_depth_finite
from visynth.training.datasets import DepthSample, intrinsics_matrix
from visynth.training.datasets.sparse_protocols import SparseProtocol

# RGB camera intrinsics from the toolbox's camera_params.m (as KBNet's NYU setup copies them).
NYU_K = intrinsics_matrix(518.85790117450188, 519.46961112127485, 325.58244941119034, 253.73616633400465)
IMAGES_KEY = "images"
DEPTHS_KEY = "depths"
SPLIT_KEYS = {"train": "trainNdxs", "test": "testNdxs"}
SPLITS = ("train", "test", "all")


def _open_mat(path: Path) -> h5py.File:
    if not path.is_file():
        raise InputError(f"{path}: NYUv2 labeled file not found (expected nyu_depth_v2_labeled.mat)")
    try:
        return h5py.File(path, "r")
    except OSError:
        raise InputError(f"{path}: not a MATLAB v7.3 (HDF5) file; expected nyu_depth_v2_labeled.mat") from None


def check_labeled_layout(path: Path, mat: h5py.File) -> int:
    """Validate dataset names, dtypes and axis order; return the number of frames."""
    for key in (IMAGES_KEY, DEPTHS_KEY):
        if key not in mat or not isinstance(mat[key], h5py.Dataset):
            raise InputError(f"{path}: missing dataset '{key}' (expected '{IMAGES_KEY}' and '{DEPTHS_KEY}')")
    images, depths = mat[IMAGES_KEY], mat[DEPTHS_KEY]
    if images.ndim != 4 or images.shape[1] != 3 or images.dtype != np.uint8:
        raise InputError(
            f"{path}: '{IMAGES_KEY}' must be uint8 of shape (N, 3, W, H) as h5py reads MATLAB's (H, W, 3, N), "
            f"e.g. (1449, 3, 640, 480); got {images.dtype} {images.shape}"
        )
    n, _, width, height = images.shape
    if depths.shape != (n, width, height) or depths.dtype.kind != "f":
        raise InputError(
            f"{path}: '{DEPTHS_KEY}' must be float of shape (N, W, H) = {(n, width, height)} to match "
            f"'{IMAGES_KEY}'; got {depths.dtype} {depths.shape}"
        )
    return n


def read_split_indices(splits_path: str | os.PathLike, split: str, n_frames: int) -> np.ndarray:
    """splits.mat -> 0-based frame indices of one split (the file is 1-based, MATLAB style)."""
    splits_path = Path(splits_path)
    if not splits_path.is_file():
        raise InputError(f"{splits_path}: NYUv2 split file not found (expected splits.mat with trainNdxs/testNdxs)")
    try:
        content = scipy.io.loadmat(splits_path)
    except (ValueError, NotImplementedError, OSError) as error:
        raise InputError(f"{splits_path}: not a readable MATLAB v5 file ({error})") from None
    key = SPLIT_KEYS[split]
    if key not in content:
        raise InputError(f"{splits_path}: missing '{key}' (expected {sorted(SPLIT_KEYS.values())})")
    raw = np.asarray(content[key]).ravel()
    one_based = raw.astype(np.int64)
    if raw.size == 0 or not np.array_equal(one_based, raw):
        raise InputError(f"{splits_path}: '{key}' must be a non-empty list of integer frame numbers")
    if one_based.min() < 1 or one_based.max() > n_frames:
        raise InputError(
            f"{splits_path}: '{key}' holds frame numbers {one_based.min()}..{one_based.max()}; "
            f"expected 1-based numbers in 1..{n_frames}"
        )
    if np.unique(one_based).size != one_based.size:
        raise InputError(f"{splits_path}: '{key}' lists some frames twice")
    return one_based - 1


class NyuV2Dataset(Sequence):
    """Frames of NYUv2 labeled, one split, read lazily; optional sparse depth from a protocol."""

    def __init__(
        self,
        mat_path: str | os.PathLike,
        split: str = "test",
        splits_path: str | os.PathLike | None = None,
        sparse: SparseProtocol | None = None,
        seed: int = 0,
    ):
        if split not in SPLITS:
            raise InputError(f"NYUv2 split must be one of {SPLITS}, got {split!r}")
        self.mat_path = Path(mat_path)
        with _open_mat(self.mat_path) as mat:
            self.n_frames = check_labeled_layout(self.mat_path, mat)
        if split == "all":
            self.indices = np.arange(self.n_frames)
        else:
            splits_path = Path(splits_path) if splits_path is not None else self.mat_path.with_name("splits.mat")
            self.indices = read_split_indices(splits_path, split, self.n_frames)
        self.split = split
        self.sparse = sparse
        self.seed = seed
        self._handle: h5py.File | None = None
        self._handle_pid: int | None = None

    def __len__(self) -> int:
        return int(self.indices.size)

    def _mat(self) -> h5py.File:
        if self._handle is None or self._handle_pid != os.getpid():
            self._handle = _open_mat(self.mat_path)
            self._handle_pid = os.getpid()
        return self._handle

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_handle"], state["_handle_pid"] = None, None
        return state

    def close(self) -> None:
        if self._handle is not None and self._handle_pid == os.getpid():
            self._handle.close()
        self._handle, self._handle_pid = None, None

    def frame_number(self, index: int) -> int:
        """The 1-based NYUv2 frame number (as in splits.mat) of dataset item ``index``."""
        return int(self.indices[index]) + 1

    def __getitem__(self, index: int) -> DepthSample:
        if not -len(self) <= index < len(self):
            raise IndexError(f"NYUv2 {self.split} has {len(self)} frames, index {index} is out of range")
        frame = int(self.indices[index])
        mat = self._mat()
        # (3, W, H) -> (H, W, 3) and (W, H) -> (H, W): undo MATLAB's column-major order.
        rgb = np.ascontiguousarray(mat[IMAGES_KEY][frame].transpose(2, 1, 0))
        depth = np.ascontiguousarray(mat[DEPTHS_KEY][frame].T, dtype=np.float32)
        name = f"nyuv2/{frame + 1:04d}"
        check_depth_finite(depth, f"{self.mat_path} frame {frame + 1}")
        sparse_depth = sparse_valid = requested = None
        if self.sparse is not None:
            drawn = self.sparse.sample(rgb, depth, stream(self.seed, "nyuv2", "sparse", str(frame + 1)))
            sparse_depth, sparse_valid, requested = drawn.depth_m, drawn.valid, drawn.requested
        return DepthSample(
            name=name,
            rgb=rgb,
            depth_gt_m=depth,
            K=NYU_K.copy(),
            sparse_depth_m=sparse_depth,
            sparse_valid=sparse_valid,
            sparse_requested=requested,
        )
