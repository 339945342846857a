"""The worlds contact sheet: 16 indoor and 16 outdoor frames, each seen by MuJoCo and by Cycles from the
same pose, so a reader can judge the realism with their own eyes.

    python bench/contact_sheet.py [--out docs/img/worlds.png] [--size 120x160] [--samples 8]

Rows: indoor seeds 0-7 and 8-15 (MuJoCo above, Cycles below), then outdoor the same way. Each frame is
the hand-held trajectory's pose at t = 2 s of ``visynth generate --preset P --seed S``. Cycles: 8 spp,
denoised, auto-exposure + AgX.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import numpy as np
from tqdm import tqdm

from bench.realism import render, sequence_poses
from visynth.base.checks import parse_size
from visynth.base.cli import run_command
from visynth.base.io import atomic_write
from visynth.sim.camera import PinholeCamera
from visynth.sim.render.base import RenderSettings


def encode(sheet: np.ndarray) -> bytes:
    """PNG with a 256-colour palette (median cut, dithered): a third of the size, so the sheet stays < 1 MB."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(sheet).quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(buf, "PNG", optimize=True)
    return buf.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("docs/img/worlds.png"))
    ap.add_argument("--size", default="120x160", help="HxW of each tile")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--per-family", type=int, default=16)
    args = ap.parse_args()
    h, w = parse_size(args.size, "--size")
    cam = PinholeCamera(w / 2, w / 2, w / 2, h / 2, w, h)
    per_row = 8
    rows = []
    jobs = [(fam, seed) for fam in ("indoor", "outdoor") for seed in range(args.per_family)]
    tiles = {}
    for fam, seed in tqdm(jobs, desc="contact sheet"):
        _, scene, poses, _ = sequence_poses(fam, seed)
        pose = poses[2:3]
        m = render("mujoco", scene, cam, pose, RenderSettings("default", exposure="auto"))[0].rgb
        c = render(
            "blender", scene, cam, pose, RenderSettings(samples=args.samples, denoise=True, exposure="auto", seed=seed)
        )[0].rgb
        tiles[fam, seed] = (m, c)
    for fam in ("indoor", "outdoor"):
        for start in range(0, args.per_family, per_row):
            seeds = range(start, min(start + per_row, args.per_family))
            for k, label in ((0, "MuJoCo"), (1, "Cycles")):
                row = np.concatenate([tiles[fam, s][k] for s in seeds], axis=1).copy()
                cv2.putText(
                    row,
                    f"{fam} {label} seeds {seeds[0]}-{seeds[-1]}",
                    (4, 12),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.35,
                    (255, 255, 255),
                    1,
                    cv2.LINE_AA,
                )
                rows.append(row)
    sheet = np.concatenate(rows, axis=0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out, encode(sheet))
    print(f"{args.out}: {sheet.shape[1]}x{sheet.shape[0]}, {args.out.stat().st_size / 1e6:.2f} MB")


if __name__ == "__main__":
    sys.exit(run_command("bench/contact_sheet.py", main))
