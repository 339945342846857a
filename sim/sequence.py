"""The sequence on disk (docs/design.md §4): the one writer and the one reader (``load_sequence``).

    <seq>/image_left/000000_left.png         uint8 RGB
    <seq>/depth_left/000000_left_depth.npy   float32 planar depth, metres (0 = no surface)
    <seq>/seg_left/000000_left_seg.npy       int32 instance ids (0 = background; ids are in scene.json)
    <seq>/pose_left.txt                      TartanAir: tx ty tz qx qy qz qw per frame (NED world, x-forward body)
    <seq>/times.txt                          frame timestamps, seconds
    <seq>/trajectory.json                    the continuous spline every sensor samples
    <seq>/scene.json                         the scene description that was rendered
    <seq>/meta.json                          intrinsics, rates, seeds, full config, versions, status

Every file is written under a temporary name in its own folder and renamed into place, so a file under
its final name is always complete. ``meta.json`` says ``"status": "complete"`` only after every frame is on
disk; until then a re-run with the same config resumes, skipping finished frames.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Iterator

import cv2
import numpy as np

from base.errors import InputError
from sim.camera import PinholeCamera
from sim.frames import cv_pose_to_tartanair, tartanair_to_cv_pose

FORMAT_VERSION = 1
META = "meta.json"


def image_path(seq: Path, i: int) -> Path:
    return seq / "image_left" / f"{i:06d}_left.png"


def depth_path(seq: Path, i: int) -> Path:
    return seq / "depth_left" / f"{i:06d}_left_depth.npy"


def seg_path(seq: Path, i: int) -> Path:
    return seq / "seg_left" / f"{i:06d}_left_seg.npy"


def _tmp(path: Path) -> Path:
    # Same folder (rename is atomic there), hidden, and keeping the extension OpenCV keys on.
    return path.with_name(f".{path.stem}.partial{path.suffix}")


def write_atomic_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def write_atomic_text(path: Path, text: str) -> None:
    write_atomic_bytes(path, text.encode())


def write_png(path: Path, image: np.ndarray) -> None:
    """RGB (or single-channel) array -> PNG, atomically."""
    ok, buf = cv2.imencode(".png", image[..., ::-1] if image.ndim == 3 else image)
    if not ok:
        raise OSError(f"could not encode {path}")
    write_atomic_bytes(path, buf.tobytes())


def write_npy(path: Path, array: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as f:
        np.save(f, array, allow_pickle=False)
    os.replace(tmp, path)


def remove_partial_files(seq: Path) -> int:
    """Delete leftovers of an interrupted run (temporary names only). Returns how many."""
    n = 0
    for p in seq.rglob(".*.partial*"):
        p.unlink(missing_ok=True)
        n += 1
    return n


def config_hash(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def write_meta(seq: Path, meta: dict) -> None:
    write_atomic_text(seq / META, json.dumps(meta, indent=1, sort_keys=True) + "\n")


def read_meta(seq: Path) -> dict | None:
    path = Path(seq) / META
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: corrupt meta.json ({e})") from None


def write_poses(seq: Path, times: np.ndarray, T_world_cam: np.ndarray) -> None:
    rows = cv_pose_to_tartanair(T_world_cam)
    # %.17g round-trips float64 exactly, so the reader gets back the very poses that were rendered.
    write_atomic_text(seq / "pose_left.txt", "".join(" ".join(f"{x:.17g}" for x in r) + "\n" for r in rows))
    write_atomic_text(seq / "times.txt", "".join(f"{t:.17g}\n" for t in times))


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
        from sim.trajectory import SplineTrajectory

        path = self.root / "trajectory.json"
        if not path.is_file():
            raise InputError(f"{self.root}: the sequence has no trajectory.json (needed to re-simulate sensors)")
        return SplineTrajectory.load(path)

    @cached_property
    def scene(self):
        from scenes.io import load_scene

        return load_scene(self.root / "scene.json")

    def __len__(self) -> int:
        return len(self.times)

    def __getitem__(self, i: int) -> Frame:
        if not 0 <= i < len(self):
            raise IndexError(i)
        rgb = cv2.imread(str(image_path(self.root, i)), cv2.IMREAD_COLOR)
        if rgb is None:
            raise InputError(f"{image_path(self.root, i)}: missing or not a PNG")
        try:
            depth = np.load(depth_path(self.root, i), allow_pickle=False)
        except (OSError, ValueError) as e:
            raise InputError(f"{depth_path(self.root, i)}: missing or corrupt ({e})") from None
        sp = seg_path(self.root, i)
        instance = np.load(sp, allow_pickle=False) if sp.is_file() else None
        return Frame(i, float(self.times[i]), self.poses[i], rgb[..., ::-1].copy(), depth, instance)

    def __iter__(self) -> Iterator[Frame]:
        return (self[i] for i in range(len(self)))


def load_sequence(path: str | os.PathLike) -> Sequence:
    """Open a sequence folder written by visynth (complete ones only)."""
    root = Path(path)
    if not root.is_dir():
        raise InputError(f"{root}: not a sequence folder (it does not exist)")
    meta = read_meta(root)
    if meta is None:
        raise InputError(f"{root}: no meta.json, so not a visynth sequence")
    if meta.get("status") != "complete":
        raise InputError(f"{root}: the sequence is incomplete (status {meta.get('status')!r}); re-run the same "
                         "`visynth generate` command to finish it")
    return Sequence(root, meta)


def package_versions() -> dict[str, Any]:
    from importlib import metadata

    out = {}
    for name in ("visynth", "numpy", "scipy", "mujoco", "opencv-python-headless", "trimesh"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
