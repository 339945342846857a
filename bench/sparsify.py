"""ms per frame of the ``vins`` tracker (VINS-Mono front end) at 640x480 with 150 points, beside plain
OpenCV LK + Shi–Tomasi (goodFeaturesToTrack on every frame + calcOpticalFlowPyrLK) on the same frames.

The frames are a random texture moved by small random homographies (made here, no data needed).
Run: ``.venv/bin/python bench/sparsify.py [--frames N] [--repeats R]`` from the repository root.
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from visynth.base.cli import run_command
from visynth.sim.sparse.synthetic import random_texture
from visynth.sim.sparse.trackers import VinsParams, VinsTracker, XivoParams, XivoTracker

W, H, POINTS = 640, 480, 150


def textured_frames(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    texture = random_texture(1400, rng, blur_px=1.2)
    centre = np.array([[1, 0, -380.0], [0, 1, -460.0], [0, 0, 1]])  # view the middle of the texture
    frames, Hk = [], np.eye(3)
    for _ in range(n):
        step = np.eye(3)
        a = rng.normal(0, 0.003)
        s = 1 + rng.normal(0, 0.003)
        step[:2, :2] = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        step[:2, 2] = rng.normal(0, 1.5, 2)
        step[2, :2] = rng.normal(0, 2e-6, 2)
        Hk = step @ Hk
        gray = cv2.warpPerspective(texture, Hk @ centre, (W, H), flags=cv2.INTER_LINEAR, borderValue=128)
        frames.append(np.dstack([gray] * 3))
    return frames


def plain_lk_shi_tomasi(frames: list[np.ndarray]) -> list[int]:
    """The baseline: fresh corners every frame, tracked into the next frame; no mask, no outlier rejection."""
    counts, prev, prev_pts = [], None, None
    for frame in frames:
        gray = cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY)
        if prev is not None and prev_pts is not None:
            tracked, status, _ = cv2.calcOpticalFlowPyrLK(prev, gray, prev_pts, None, winSize=(21, 21), maxLevel=3)
            counts.append(int(status.sum()))
        prev_pts = cv2.goodFeaturesToTrack(gray, POINTS, 0.01, 30)
        prev = gray
    return counts


def time_interleaved(
    runs: dict[str, object], frames: list[np.ndarray], repeats: int
) -> dict[str, tuple[float, object]]:
    """Best ms/frame of each run over ``repeats`` rounds, the runs interleaved within each round so a busy
    machine slows them alike."""
    best: dict[str, tuple[float, object]] = {name: (np.inf, None) for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start = time.perf_counter()
            result = run(frames)
            ms = (time.perf_counter() - start) / len(frames) * 1e3
            if ms < best[name][0]:
                best[name] = (ms, result)
    return best


def tracker_run(make):
    def run(frames):
        tracker = make()
        return [len(tracker.track(f)) for f in frames]

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=120)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    cv2.setNumThreads(1)  # one core each, so the comparison does not depend on the machine's load
    frames = textured_frames(args.frames)
    K = np.array([[320.0, 0, 320], [0, 320.0, 240], [0, 0, 1]])
    runs = {
        "plain OpenCV LK + Shi-Tomasi (baseline)": plain_lk_shi_tomasi,
        "vins (VINS-Mono front end)": tracker_run(lambda: VinsTracker(VinsParams(max_features=POINTS), K)),
        "vins + forward-backward check": tracker_run(
            lambda: VinsTracker(VinsParams(max_features=POINTS, forward_backward=True), K)
        ),
        "xivo (FAST, small mask, mature tracks)": tracker_run(lambda: XivoTracker(XivoParams(max_features=POINTS), K)),
    }
    best = time_interleaved(runs, frames, args.repeats)
    print(
        f"{args.frames} synthetic frames {W}x{H}, {POINTS} points, best of {args.repeats} interleaved rounds, "
        f"OpenCV {cv2.__version__}, 1 thread"
    )
    print(f"{'method':42s} {'ms/frame':>9s} {'points/frame':>13s}")
    baseline_ms = next(iter(best.values()))[0]
    for name, (ms, counts) in best.items():
        print(f"{name:42s} {ms:9.2f} {np.mean(counts):13.1f}   ({ms / baseline_ms:.2f}x baseline)")


if __name__ == "__main__":
    sys.exit(run_command("bench/sparsify.py", main))
