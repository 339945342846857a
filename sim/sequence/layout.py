"""Where each file of a sequence folder lives (docs/design.md §4): the frame file names and the folders and files
a sequence owns (``writer.clear_sequence`` removes exactly these, nothing a user put there)."""

from __future__ import annotations

from pathlib import Path

FORMAT_VERSION = 1
META = "meta.json"


def image_path(seq: Path, i: int) -> Path:
    return seq / "image_left" / f"{i:06d}_left.png"


def depth_path(seq: Path, i: int) -> Path:
    return seq / "depth_left" / f"{i:06d}_left_depth.npy"


def seg_path(seq: Path, i: int) -> Path:
    return seq / "seg_left" / f"{i:06d}_left_seg.npy"


# What a sequence folder holds (docs/design.md §4); ``clear_sequence`` removes exactly this, nothing a user put there.
FRAME_DIRS = ("image_left", "depth_left", "seg_left")
DERIVED_DIRS = ("imu", "sparse")
FILES = ("pose_left.txt", "times.txt", "trajectory.json", "scene.json")
