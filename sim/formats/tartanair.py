"""A sequence in TartanAir's own layout and conventions (``visynth export --format tartanair``), so TartanAir
sequences (the paper's pretraining data) and visynth's can be read by one loader:

    <out>/<sequence>/Easy/P000/image_left/000000_left.png        uint8 RGB
    <out>/<sequence>/Easy/P000/depth_left/000000_left_depth.npy  float32 planar depth, metres; sky SKY_DEPTH_M
    <out>/<sequence>/Easy/P000/seg_left/000000_left_seg.npy      uint8 ids (when the sequence has ids < 256)
    <out>/<sequence>/Easy/P000/pose_left.txt                     tx ty tz qx qy qz qw per frame, NED
    <out>/<sequence>/Easy/P000/visynth_tartanair.json            what TartanAir does not carry: K, frame times

The sequence's name stands for TartanAir's environment, and ``Easy/P000`` for its level and trajectory folders
(TartanAir's tools and most loaders glob ``<env>/<level>/P*``; "Easy" is a name here, not a rating).

* Poses: :func:`sim.frames.cv_pose_to_tartanair`, the one function that owns the NED conversion
  (docs/design.md §3): NED world (x_ned = x, y_ned = -y, z_ned = -z) and the camera body x forward, y right,
  z down, so TartanAir's ``ned2cam`` turns it back into the optical frame.
* Depth: TartanAir renders the sky as a far dome, so "no surface" is a large depth, never 0 or inf (its
  tools' data_type.md: "the sky has a large depth value (e.g. 10000)"); visynth's 0 (no surface) becomes
  :data:`SKY_DEPTH_M`.
* Intrinsics: TartanAir's are fixed (fx = fy = 320, cx = 320, cy = 240 at 640 x 480); a sequence with another
  camera has its K in ``visynth_tartanair.json`` (give it to ``TartanAirDataset(root, K=...)``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from tqdm import tqdm

from visynth.base.io import atomic_path
from visynth.sim.frames import cv_pose_to_tartanair
from visynth.sim.sequence.codec import check_png_file
from visynth.sim.sequence.layout import image_path, seg_path
from visynth.sim.sequence.reader import Sequence

SKY_DEPTH_M = 10000.0
TRAJECTORY = Path("Easy") / "P000"
NOTE = "visynth_tartanair.json"


def tartanair_depth(depth_m: np.ndarray) -> np.ndarray:
    """visynth depth (0 = no surface) -> TartanAir depth (sky = SKY_DEPTH_M), float32."""
    depth = np.asarray(depth_m, dtype=np.float32)
    return np.where(depth > 0, depth, np.float32(SKY_DEPTH_M)).astype(np.float32)


def export_tartanair(seq: Sequence, out: Path) -> Path:
    """Write the trajectory folder ``out/<sequence>/Easy/P000`` (replacing an earlier export whole); returns it."""
    final = Path(out) / seq.root.name / TRAJECTORY
    rows = cv_pose_to_tartanair(seq.poses)
    has_seg = all(seg_path(seq.root, i).is_file() for i in range(len(seq)))
    with atomic_path(final) as root:
        for sub in ("image_left", "depth_left") + (("seg_left",) if has_seg else ()):
            (root / sub).mkdir(parents=True)
        seg_written = has_seg
        for i in tqdm(range(len(seq)), desc="tartanair export", unit="frame", disable=None):
            stem = f"{i:06d}"
            frame = check_png_file(image_path(seq.root, i), "an 8-bit RGB PNG frame")  # copied as it is: checked
            shutil.copyfile(frame, root / "image_left" / f"{stem}_left.png")
            depth = seq.depth(i)  # the sequence's checked depth reader
            np.save(root / "depth_left" / f"{stem}_left_depth.npy", tartanair_depth(depth))
            if seg_written:
                ids = np.load(seg_path(seq.root, i), allow_pickle=False)
                if ids.min() < 0 or ids.max() > 255:  # TartanAir's ids are uint8: leave the folder out, say so
                    seg_written = False
                    shutil.rmtree(root / "seg_left")
                else:
                    np.save(root / "seg_left" / f"{stem}_left_seg.npy", ids.astype(np.uint8))
        (root / "pose_left.txt").write_text("".join(" ".join(f"{x:.17g}" for x in r) + "\n" for r in rows))
        c = seq.camera
        note = {
            "source": str(seq.root),
            "K": seq.K.tolist(),
            "width": c.width,
            "height": c.height,
            "times_s": [float(t) for t in seq.times],
            "sky_depth_m": SKY_DEPTH_M,
            "seg_left": seg_written,
            "pose": "pose_left.txt: T_world_cam in NED world, x-forward body (sim.frames.cv_pose_to_tartanair)",
        }
        (root / NOTE).write_text(json.dumps(note, indent=1) + "\n")
    return final
