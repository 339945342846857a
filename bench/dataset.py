"""Dataset build throughput: sequences/hour and frames/s with 1 worker (the baseline) and more.

    .venv/bin/python bench/dataset.py                       # 1 and 2 workers, 6 sequences of 30 frames
    .venv/bin/python bench/dataset.py --workers 1 2 4 8 --scenes 8 --frames 60 --size 480x640

Every run builds the same config from scratch (a fresh folder), in fresh worker processes, through
``sim.dataset.build`` exactly as ``visynth dataset build`` does, and checks that every run gave the same bytes.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

from visynth.base.checks import parse_size
from visynth.base.cli import run_command
from visynth.sim.dataset.build import build
from visynth.sim.dataset.config import DatasetConfig

os.environ.setdefault("MUJOCO_GL", "egl")


def tree_digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode() + p.read_bytes())
    return h.hexdigest()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--scenes", type=int, default=3, help="scenes per family (indoor and outdoor)")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", default="240x320", help="HxW of the frames")
    ap.add_argument("--quality", default="default")
    ap.add_argument("--executor", default="local")
    args = ap.parse_args()
    height, width = parse_size(args.size, "--size")
    family = {"scenes": args.scenes, "trajectories": ["handheld"], "imu": ["d455"], "sparse": ["vins:150:gt"]}
    config = DatasetConfig.from_dict(
        {
            "seed": 0,
            "frames": args.frames,
            "fps": 10.0,
            "width": width,
            "height": height,
            "quality": args.quality,
            "families": [
                {"family": "indoor", **family},
                {"family": "outdoor", **{**family, "trajectories": ["drone"]}},
            ],
        }
    )
    n_seq = 2 * args.scenes
    print(
        f"dataset build: {n_seq} sequences x {args.frames} frames at {width}x{height}, quality {args.quality}, "
        f"IMU d455, sparse vins:150:gt; executor {args.executor}; {os.cpu_count()} CPU cores"
    )
    print(f"{'workers':>8}{'wall s':>10}{'sequences/hour':>16}{'frames/s':>10}{'speed-up':>12}")
    base = None
    digests = set()
    for w in args.workers:
        with tempfile.TemporaryDirectory(prefix="visynth-bench-dataset-") as tmp:
            t0 = time.perf_counter()
            s = build(config, Path(tmp) / "ds", workers=w, executor=args.executor, progress=False)
            wall = time.perf_counter() - t0
            if s.complete != n_seq:
                print(f"  {s.failed} sequences failed: {s.failures[:1]}", file=sys.stderr)
                return 1
            digests.add(tree_digest(Path(tmp) / "ds"))
        base = base or wall
        label = "(baseline)" if wall == base else f"x{base / wall:.2f}"
        print(f"{w:>8}{wall:>10.1f}{n_seq / wall * 3600:>16.0f}{n_seq * args.frames / wall:>10.2f}{label:>12}")
    print(f"identical files in every run: {len(digests) == 1}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/dataset.py", main))
