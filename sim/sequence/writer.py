"""Writing a sequence: ``FrameWriter`` encodes and writes frames off the render thread, ``write_poses`` the pose
and time tables, and ``clear_sequence`` removes a sequence. Every file goes through ``base.io``'s atomic writes,
so a file under its final name is always complete, and ``frame_done`` tells a re-run which frames to skip."""

from __future__ import annotations

import os
import queue
import shutil
import threading
from pathlib import Path

import numpy as np

from visynth.base.io import atomic_write, remove_temp_files
from visynth.sim.frames import cv_pose_to_tartanair
from visynth.sim.sequence.codec import write_npy, write_png
from visynth.sim.sequence.layout import DERIVED_DIRS, FILES, FRAME_DIRS, META, depth_path, image_path, seg_path
from visynth.sim.sequence.meta import update_meta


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
