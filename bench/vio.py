"""ms per frame of the VIO (vins tracker + GTSAM fixed-lag back end) at 640x480 with 150 tracks, beside the
tracker alone, on a rendered sequence with an IMU; says whether it keeps up with the sequence's frame rate.
The tracker runs alone over the frames, then the VIO back end over its tracks (``visynth vio`` runs the two one
after the other per frame, so their sum is the command's cost). Wall and CPU time are both printed: on a shared
machine the wall time says more about the neighbours than about the code.

Run: ``.venv/bin/python bench/vio.py [SEQ] [--frames N]`` from the repository root. Without SEQ it renders a
5 s handheld sequence (640x480, 30 fps, d435i IMU) into a temporary folder first (not timed). Frames are
decoded into memory before timing, so disk and PNG decoding are not counted; both runs see the same frames.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from visynth.base.cli import run_command
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.depth import DepthContext
from visynth.sim.sparse.trackers import VinsTracker
from visynth.vio.params import VioParams
from visynth.vio.source import VioDepth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("sequence", nargs="?", type=Path)
    ap.add_argument("--frames", type=int, default=None, help="first N frames only")
    ap.add_argument("--points", type=int, default=150)
    args = ap.parse_args()
    tmp = None
    seq_dir = args.sequence
    if seq_dir is None:
        tmp = tempfile.TemporaryDirectory()
        seq_dir = Path(tmp.name) / "seq"
        print("rendering a 5 s 640x480 sequence (not timed) ...")
        generate(
            GenerateConfig(
                preset="indoor",
                trajectory="handheld",
                frames=150,
                fps=30.0,
                width=640,
                height=480,
                seed=7,
                quality="fast",
                imu="d435i",
            ),
            seq_dir,
            progress=False,
        )
    seq = load_sequence(seq_dir)
    n = len(seq) if args.frames is None else min(args.frames, len(seq))
    frames = [seq[i] for i in range(n)]
    w, h = seq.meta["intrinsics"]["width"], seq.meta["intrinsics"]["height"]

    tracker = VinsTracker({"max_features": args.points}, seq.K)
    tracked, t_track, cpu_track = [], [], []
    for f in frames:
        t0, c0 = time.perf_counter(), time.process_time()
        tracked.append(tracker.track(f.rgb))
        t_track.append(time.perf_counter() - t0)
        cpu_track.append(time.process_time() - c0)

    src = VioDepth(DepthContext(seq.K, seq.poses, 0, seq, "bench"), VioParams())
    t_vio, cpu_vio = [], []
    for i, (f, tr) in enumerate(zip(frames, tracked)):
        t0, c0 = time.perf_counter(), time.process_time()
        src.depths(i, tr, f.depth)
        t_vio.append(time.perf_counter() - t0)
        cpu_vio.append(time.process_time() - c0)

    track_ms, vio_ms = 1e3 * np.array(t_track), 1e3 * np.array(t_vio)
    total = track_ms + vio_ms
    fps = seq.fps
    print(
        f"{n} frames {w}x{h}, {np.mean([len(t) for t in tracked]):.0f} tracks per frame (max {args.points}), "
        f"{src.vio.counters.keyframes} keyframes; sequence frame rate {fps:g} fps ({1e3 / fps:.1f} ms/frame)"
    )
    print(
        f"  tracker alone (vins)      {track_ms.mean():7.1f} ms/frame  ({1e3 / track_ms.mean():6.1f} fps)   "
        f"p95 {np.percentile(track_ms, 95):6.1f} ms"
    )
    print(
        f"  VIO back end alone        {vio_ms.mean():7.1f} ms/frame  ({1e3 / vio_ms.mean():6.1f} fps)   "
        f"p95 {np.percentile(vio_ms, 95):6.1f} ms"
    )
    print(
        f"  tracker + VIO             {total.mean():7.1f} ms/frame  ({1e3 / total.mean():6.1f} fps)   "
        f"p95 {np.percentile(total, 95):6.1f} ms"
    )
    cpu = 1e3 * (np.array(cpu_track) + np.array(cpu_vio))
    print(
        f"  CPU time (all threads)    tracker {1e3 * np.mean(cpu_track):.1f} + VIO {1e3 * np.mean(cpu_vio):.1f} "
        f"= {cpu.mean():.1f} ms/frame "
        "(less sensitive to other processes on a shared machine)"
    )
    # What the code costs, whatever the neighbours do: on two free cores the frame rate is about 1000 / CPU ms.
    verdict = "keeps up with" if 1e3 / cpu.mean() >= fps else "falls short of"
    print(
        f"  -> by CPU time, tracker + VIO run at {1e3 / cpu.mean():.1f} fps: it {verdict} the {fps:g} fps sequence "
        f"(wall time here: {1e3 / total.mean():.1f} fps); "
        f"the VIO adds x{cpu.mean() / (1e3 * np.mean(cpu_track)):.2f} to the tracker"
    )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    sys.exit(run_command("bench/vio.py", main))
