"""The VIO's exactness figure: ideal IMU + perfect associations (the ``truth`` tracker: projections of true 3-D
points) on a sequence; prints ATE (SE(3), Sim(3)), scale error, and the sparse depth's error against the true
depth of each tracked point (not the rendered depth at the rounded pixel, which adds the pixel rounding).

Run: ``.venv/bin/python bench/vio_exact.py SEQ [--points N]`` (SEQ made with ``--imu ideal``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from visynth.base.cli import run_command
from visynth.sim.frames import invert_pose
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.depth import DepthContext
from visynth.sim.sparse.trackers import TruthTracker
from visynth.vio.params import VioParams
from visynth.vio.source import VioDepth


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--points", type=int, default=150)
    args = ap.parse_args()
    seq = load_sequence(args.sequence)
    src = VioDepth(DepthContext(seq.K, seq.poses, 0, seq, ""), VioParams())
    tracker = TruthTracker({"max_features": args.points}, seq.K)
    rel = []
    for i in tqdm(range(len(seq)), desc="vio", unit="frame"):
        f = seq[i]
        tracked = tracker.track_truth(f.depth, f.T_world_cam)
        d = src.depths(i, tracked, f.depth)
        T_cw = invert_pose(f.T_world_cam)
        true = np.array([T_cw[2, :3] @ tracker.world_points[t] + T_cw[2, 3] for t in tracked.ids.tolist()])
        rel.append(np.abs(d.depth[d.kept] - true[d.kept]) / true[d.kept])
    src.finish()
    r, rel = src.report, np.concatenate(rel)
    tr = r["trajectory"]
    print(
        f"{args.sequence}: {len(seq)} frames, {tr['duration_s']:.1f} s, path {tr['path_length_m']:.2f} m, "
        f"IMU {seq.meta['imu']['preset']}"
    )
    print(
        f"  ATE SE(3) {1e3 * tr['ate_se3_rmse_m']:.3f} mm   Sim(3) {1e3 * tr['ate_sim3_rmse_m']:.3f} mm   "
        f"scale error {tr['scale_error_percent']:+.4f} %   RPE 1 m {1e3 * tr['rpe_1m']['translation_rmse_m']:.3f} mm"
    )
    print(
        f"  sparse depth vs the true point depth: {len(rel)} points, median {100 * np.median(rel):.4f} %, "
        f"mean {100 * rel.mean():.4f} %, 95th pct {100 * np.percentile(rel, 95):.4f} %, "
        f"within 0.1 %: {100 * np.mean(rel < 1e-3):.1f} % of points"
    )
    print(f"  counts {r['counts']}")


if __name__ == "__main__":
    sys.exit(run_command("bench/vio_exact.py", main))
