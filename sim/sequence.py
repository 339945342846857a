"""The sequence on disk (docs/design.md §4): the one writer and the one reader (``load_sequence``).

    <seq>/image_left/000000_left.png         uint8 RGB
    <seq>/depth_left/000000_left_depth.npy   float32 planar depth, metres (0 = no surface)
    <seq>/seg_left/000000_left_seg.npy       int32 instance ids (0 = background; ids are in scene.json)
    <seq>/pose_left.txt                      TartanAir: tx ty tz qx qy qz qw per frame (NED world, x-forward body)
    <seq>/times.txt                          frame timestamps, seconds
    <seq>/trajectory.json                    the continuous spline every sensor samples
    <seq>/scene.json                         the scene description that was rendered
    <seq>/meta.json                          intrinsics, rates, seeds, full config, versions, status

Every file is written under a temporary name in its own folder and renamed into place (``base.io``), so a
file under its final name is always complete. ``meta.json`` says ``"status": "complete"`` only after every
frame is on disk; until then a re-run with the same config resumes, skipping finished frames. ``write_meta``
starts a sequence, ``update_meta`` is every later change of meta.json (a locked read-modify-write),
``clear_sequence`` removes one, and ``FrameWriter`` encodes and writes frames off the render thread.
The format, atomicity and resume guarantees: docs/sequences.md.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import os
import queue
import shutil
import struct
import threading
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import deflate
import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_path, atomic_write, remove_temp_files
from visynth.sim.camera import PinholeCamera
from visynth.sim.frames import cv_pose_to_tartanair, tartanair_to_cv_pose

FORMAT_VERSION = 1
META = "meta.json"


def image_path(seq: Path, i: int) -> Path:
    return seq / "image_left" / f"{i:06d}_left.png"


def depth_path(seq: Path, i: int) -> Path:
    return seq / "depth_left" / f"{i:06d}_left_depth.npy"


def seg_path(seq: Path, i: int) -> Path:
    return seq / "seg_left" / f"{i:06d}_left_seg.npy"


def encode_png(image: np.ndarray) -> bytes:
    """uint8 RGB / grey or uint16 grey (H x W [x 3]) -> lossless PNG bytes (PNG spec 1.2: IHDR, one IDAT,
    IEND). Every row takes the SUB filter (each byte minus the byte one pixel left, mod 256: one numpy
    subtract) and the zlib stream comes from libdeflate at level 1, whose output is a pure function of its
    input (the same frame gives the same bytes, so a dataset's checksums repeat; ISA-L's did not on every CPU).
    That is about half of libpng's time at OpenCV's settings, for files 2.5% larger (docs/sequences.md):
    after the render, encoding is most of what a frame costs."""
    a = np.asarray(image)
    if a.dtype not in (np.uint8, np.uint16) or not (
        a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8)
    ):
        raise ValueError(f"encode_png takes uint8 RGB or uint8/uint16 grey images, got {a.dtype} {a.shape}")
    height, width = a.shape[:2]
    bpp = a.itemsize * (3 if a.ndim == 3 else 1)  # bytes per pixel, the SUB filter's offset
    rows = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder(">")).view(np.uint8).reshape(height, width * bpp)
    filtered = np.empty((height, width * bpp + 1), np.uint8)
    filtered[:, 0] = 1  # filter type SUB
    filtered[:, 1 : bpp + 1] = rows[:, :bpp]
    np.subtract(rows[:, bpp:], rows[:, :-bpp], out=filtered[:, bpp + 1 :])
    header = struct.pack(">IIBBBBB", width, height, 8 * a.itemsize, 2 if a.ndim == 3 else 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + b"".join(
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        for kind, data in ((b"IHDR", header), (b"IDAT", deflate.zlib_compress(filtered.data, 1)), (b"IEND", b""))
    )


def write_png(path: Path, image: np.ndarray) -> None:
    """RGB (or single-channel) array -> lossless PNG, atomically (``encode_png``)."""
    atomic_write(path, encode_png(image))


def read_image_file(path: str | os.PathLike, expected: str) -> np.ndarray:
    """An image file as OpenCV decodes it, unchanged (bit depth and channels kept, colour in BGR order);
    ``expected`` ("a 16-bit VOID PNG") ends the message when the file is missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found (expected {expected})")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not a readable image (expected {expected})")
    return image


def write_npy(path: Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.save(f, array, allow_pickle=False)


def config_hash(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def write_meta(seq: Path, meta: dict) -> None:
    """Write a new sequence's meta.json (``generate`` starts a sequence with it). Every later change goes
    through ``update_meta``."""
    atomic_write(Path(seq) / META, json.dumps(meta, indent=1, sort_keys=True) + "\n")


def read_meta(seq: Path) -> dict | None:
    path = Path(seq) / META
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: corrupt meta.json ({e})") from None


@contextmanager
def _locked(seq: Path) -> Iterator[None]:
    # An advisory lock on the sequence folder itself (no lock file to leave behind): two writers of one
    # sequence (say two `visynth sparsify` runs) never lose each other's meta.json entries.
    try:
        fd = os.open(seq, os.O_RDONLY)
    except FileNotFoundError:
        raise InputError(f"{seq}: not a sequence folder (it does not exist)") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def update_meta(seq: str | os.PathLike, change: Callable[[dict], None] | None = None, **entries: Any) -> dict:
    """The one read-modify-write of a sequence's meta.json: set the top-level ``entries``, then let
    ``change(meta)`` edit it in place; written atomically under a lock. Returns the new meta."""
    seq = Path(seq)
    with _locked(seq):
        meta = read_meta(seq)
        if meta is None:
            raise InputError(f"{seq}: no meta.json, so not a visynth sequence")
        meta.update(entries)
        if change is not None:
            change(meta)
        write_meta(seq, meta)
    return meta


# What a sequence folder holds (docs/design.md §4); ``clear_sequence`` removes exactly this, nothing a user put there.
FRAME_DIRS = ("image_left", "depth_left", "seg_left")
DERIVED_DIRS = ("imu", "sparse")
FILES = ("pose_left.txt", "times.txt", "trajectory.json", "scene.json")


def clear_sequence(seq: str | os.PathLike) -> None:
    """Remove a sequence's files and every writer's leftover temp file. meta.json is marked in progress
    first and removed last, so a clear that is itself killed leaves an incomplete sequence that a re-run
    resumes or clears, never a 'complete' one with files missing nor files with no meta.json."""
    seq = Path(seq)
    if (seq / META).is_file():
        update_meta(seq, status="in_progress")
    for name in FRAME_DIRS + DERIVED_DIRS:
        shutil.rmtree(seq / name, ignore_errors=True)
    for name in FILES:
        (seq / name).unlink(missing_ok=True)
    remove_temp_files(seq)
    (seq / META).unlink(missing_ok=True)


def frame_done(seq: Path, i: int) -> bool:
    """Frame ``i`` is on disk: its image is written last, but a kill between files is checked for all three."""
    return image_path(seq, i).is_file() and depth_path(seq, i).is_file() and seg_path(seq, i).is_file()


def write_frame(seq: Path, i: int, frame) -> None:
    """One rendered frame (``rgb``, ``depth``, ``instance``) -> its three files, the image last."""
    write_npy(depth_path(seq, i), frame.depth)
    write_npy(seg_path(seq, i), frame.instance)
    write_png(image_path(seq, i), frame.rgb)


def _lower_thread_priority(increment: int) -> None:
    """Raise this thread's nice value (Linux: a thread has its own): the renderer's threads go first, and the
    writer takes the CPU time they leave. The bounded queue keeps it from falling behind: a full queue
    blocks the render thread, which frees the CPU for the writer."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), os.getpriority(os.PRIO_PROCESS, 0) + increment)
    except (AttributeError, OSError):  # not Linux, or not allowed: the writer runs at the renderer's priority
        pass


class FrameWriter:
    """Encodes and writes frames on its own thread, behind a bounded queue of ``max_pending`` frames.

    The render thread only hands frames over (``put``), so PNG/npy encoding and the file writes overlap
    with the next render (OpenCV's encoder and file I/O release the GIL). The bound keeps memory flat when
    the disk is slower than the renderer: ``put`` then waits. A failed write is raised in the render
    thread at the next ``put`` or at ``close``; the frames after it are dropped (each file is atomic, so
    a re-run redoes exactly the missing frames)."""

    def __init__(self, seq: str | os.PathLike, max_pending: int = 4):
        self.seq = Path(seq)
        for name in FRAME_DIRS:
            (self.seq / name).mkdir(parents=True, exist_ok=True)
        self._queue: queue.Queue = queue.Queue(maxsize=max_pending)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name=f"write {self.seq.name}", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        _lower_thread_priority(10)
        while (item := self._queue.get()) is not None:
            if self._error is None:
                try:
                    write_frame(self.seq, *item)
                except BaseException as e:  # noqa: BLE001 - handed to the render thread
                    self._error = e

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def put(self, i: int, frame) -> None:
        self._raise()
        self._queue.put((i, frame))

    def close(self) -> None:
        """Wait until every queued frame is on disk; raise the first write error."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._raise()

    def __enter__(self) -> "FrameWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_poses(seq: Path, times: np.ndarray, T_world_cam: np.ndarray) -> None:
    rows = cv_pose_to_tartanair(T_world_cam)
    # %.17g round-trips float64 exactly, so the reader gets back the very poses that were rendered.
    atomic_write(seq / "pose_left.txt", "".join(" ".join(f"{x:.17g}" for x in r) + "\n" for r in rows))
    atomic_write(seq / "times.txt", "".join(f"{t:.17g}\n" for t in times))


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
        from visynth.sim.trajectory import SplineTrajectory

        path = self.root / "trajectory.json"
        if not path.is_file():
            raise InputError(f"{self.root}: the sequence has no trajectory.json (needed to re-simulate sensors)")
        return SplineTrajectory.load(path)

    @cached_property
    def scene(self):
        from visynth.scenes.io import load_scene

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
        raise InputError(
            f"{root}: the sequence is incomplete (status {meta.get('status')!r}); re-run the same "
            "`visynth generate` command to finish it"
        )
    return Sequence(root, meta)


def package_versions() -> dict[str, Any]:
    return dict(_package_versions())


@functools.cache  # reading package metadata costs ~0.08 s; installed versions do not change within a process
def _package_versions() -> dict[str, Any]:
    from importlib import metadata

    out = {}
    for name in ("visynth", "numpy", "scipy", "mujoco", "opencv-python-headless", "trimesh"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
