"""The one reader of a sequence folder: ``load_sequence`` opens a complete one as a ``Sequence``, whose frames load
lazily."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from visynth.base.errors import InputError
from visynth.imu_synth.params import ImuParams, read_imu_yaml
from visynth.scenes.io import load_scene
from visynth.sim.camera import PinholeCamera
from visynth.sim.formats.depth import check_depth_finite
from visynth.sim.frames import tartanair_to_cv_pose
from visynth.sim.sequence.layout import depth_path, image_path, seg_path
from visynth.sim.sequence.meta import check_meta, read_meta
from visynth.sim.trajectory import SplineTrajectory


@dataclass(frozen=True)
class Frame:
    index: int
    t: float
    T_world_cam: np.ndarray
    rgb: np.ndarray
    depth: np.ndarray
    instance: np.ndarray | None


def _load_txt(path: Path, cols: int | None) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"{path}: missing")
    try:
        a = np.loadtxt(path, ndmin=2 if cols else 1)
    except ValueError as e:
        raise InputError(f"{path}: not a numeric table ({e})") from None
    if cols and a.shape[1] != cols:
        raise InputError(f"{path}: expected {cols} columns, got {a.shape[1]}")
    return a


@dataclass(frozen=True)
class SequenceImu:
    """The IMU a sequence recorded: meta.json's ``imu`` entry (written by ``sim.imu.synthesize``), the one place
    ``T_cam_imu`` and the clock offset are stored, and the files in ``imu/``.

    ``T_cam_imu`` (4x4, Kalibr): maps IMU-frame points into the camera frame. ``timeshift_cam_imu`` (s, Kalibr):
    the IMU clock reads t_imu = t_cam + shift."""

    preset: str
    rate_hz: float
    T_cam_imu: np.ndarray
    timeshift_cam_imu: float
    folder: Path

    @classmethod
    def from_meta(cls, root: Path, entry: dict) -> "SequenceImu":
        missing = [key for key in ("preset", "rate_hz", "T_cam_imu") if key not in entry]
        if missing:
            raise InputError(f"{root / 'meta.json'}: the imu entry lacks {', '.join(missing)}")
        T = np.asarray(entry["T_cam_imu"], dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(f"{root / 'meta.json'}: imu.T_cam_imu must be a 4x4 matrix")
        return cls(
            str(entry["preset"]), float(entry["rate_hz"]), T, float(entry.get("timeshift_cam_imu", 0.0)), root / "imu"
        )

    @property
    def measurements(self) -> Path:
        return self.folder / "imu0.csv"

    @property
    def ground_truth(self) -> Path:
        return self.folder / "imu0_gt.csv"

    @property
    def parameters(self) -> Path:
        return self.folder / "imu0.yaml"

    def params(self) -> ImuParams:
        """imu0.yaml, read by the module that owns it (``imu_synth.params``)."""
        return read_imu_yaml(self.parameters)


class Sequence:
    """A recorded sequence. Frames load lazily: ``seq[i]``, ``for frame in seq``, ``len(seq)``."""

    def __init__(self, root: Path, meta: dict):
        self.root = root
        self.meta = meta
        self.camera = PinholeCamera.from_dict(meta["intrinsics"])
        self.times = _load_txt(root / "times.txt", None).astype(np.float64)
        self.poses = tartanair_to_cv_pose(_load_txt(root / "pose_left.txt", 7))  # T_world_cam, OpenCV
        if len(self.times) != len(self.poses):
            raise InputError(f"{root}: times.txt has {len(self.times)} rows but pose_left.txt has {len(self.poses)}")

    @property
    def K(self) -> np.ndarray:
        return self.camera.K

    @property
    def fps(self) -> float:
        return float(self.meta["fps"])

    @cached_property
    def trajectory(self):
        path = self.root / "trajectory.json"
        if not path.is_file():
            raise InputError(f"{self.root}: the sequence has no trajectory.json (needed to re-simulate sensors)")
        return SplineTrajectory.load(path)

    @cached_property
    def imu(self) -> SequenceImu | None:
        """The recorded IMU, or None for a sequence without one (`visynth imu synth` adds it)."""
        entry = self.meta.get("imu")
        return None if entry is None else SequenceImu.from_meta(self.root, entry)

    def require_imu(self, why: str) -> SequenceImu:
        """The recorded IMU, or one message saying what needs it and how to add it."""
        if self.imu is None:
            raise InputError(f"{self.root}: {why} needs an IMU stream; run `visynth imu synth {self.root} --preset P`")
        return self.imu

    @cached_property
    def scene(self):
        return load_scene(self.root / "scene.json")

    def __len__(self) -> int:
        return len(self.times)

    def __getitem__(self, i: int) -> Frame:
        if not 0 <= i < len(self):
            raise IndexError(i)
        rgb = cv2.imread(str(image_path(self.root, i)), cv2.IMREAD_COLOR)
        if rgb is None:
            raise InputError(f"{image_path(self.root, i)}: missing or not a PNG")
        depth = self.depth(i)
        sp = seg_path(self.root, i)
        instance = np.load(sp, allow_pickle=False) if sp.is_file() else None
        return Frame(i, float(self.times[i]), self.poses[i], rgb[..., ::-1].copy(), depth, instance)

    def depth(self, i: int) -> np.ndarray:
        """Frame ``i``'s depth map, checked (float metres of the camera's size; no NaN, inf or negative depth):
        every command that reads a sequence's depth refuses a corrupt map in the same words."""
        path = depth_path(self.root, i)
        try:
            depth = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise InputError(f"{path}: missing or corrupt ({e})") from None
        shape = (self.camera.height, self.camera.width)
        if depth.shape != shape or depth.dtype.kind != "f":
            raise InputError(f"{path}: expected float metres of shape {shape}, got {depth.dtype} {depth.shape}")
        return check_depth_finite(depth, str(path))

    def check_depths(self) -> None:
        """Read and check every depth map now: a job that runs over the frames refuses a corrupt one before
        its first frame, not half-way."""
        for i in range(len(self)):
            self.depth(i)

    def __iter__(self) -> Iterator[Frame]:
        return (self[i] for i in range(len(self)))


def load_sequence(path: str | os.PathLike) -> Sequence:
    """Open a sequence folder written by visynth (complete ones only)."""
    root = Path(path)
    if root.exists() and not root.is_dir():
        raise InputError(f"{root}: is a file; expected a sequence folder")
    if not root.is_dir():
        raise InputError(f"{root}: not a sequence folder (it does not exist)")
    meta = read_meta(root)
    if meta is None:
        raise InputError(f"{root}: no meta.json, so not a visynth sequence")
    if meta.get("status") != "complete":
        raise InputError(
            f"{root}: the sequence is incomplete (status {meta.get('status')!r}); re-run the same "
            "`visynth generate` command to finish it"
        )
    return Sequence(root, check_meta(meta, root))
