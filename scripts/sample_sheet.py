"""A contact sheet of one sequence and every sensor on it, the README's picture of the main job.

    .venv/bin/python scripts/sample_sheet.py out/sample docs/img/sample_sheet.png [--frames 0,30,59]

Rows: three frames as RGB | metric depth | instance ids | each sparse set's points over the image, coloured
by their depth; then the IMU stream (gyro, specific force) with the frame times, and the camera path seen
from above. The PNG is palette-quantised so it stays small enough to commit.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from PIL import Image

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.imu_synth.formats import read_euroc_imu_csv
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.store import read_sparse


def sheet(seq_dir: Path, out_png: Path, frames: list[int] | None = None) -> None:
    seq = load_sequence(seq_dir)
    sparse_sets = sorted(seq.meta.get("sparse", {}))
    frames = frames or [0, len(seq) // 2, len(seq) - 1]
    if any(not 0 <= k < len(seq) for k in frames):
        raise InputError(f"--frames {frames}: the sequence has frames 0..{len(seq) - 1}")
    cols = 3 + len(sparse_sets)
    fig = plt.figure(figsize=(2.6 * cols, 2.1 * len(frames) + 2.4))
    grid = fig.add_gridspec(len(frames) + 1, cols, height_ratios=[1] * len(frames) + [1.15])
    depth_max = max(float(np.percentile(seq[k].depth[seq[k].depth > 0], 99)) for k in frames)
    for row, k in enumerate(frames):
        f = seq[k]
        grey = f.rgb.mean(axis=2).astype(np.uint8)
        panels = [
            ("RGB", f.rgb, {}),
            ("depth [m]", np.where(f.depth > 0, f.depth, np.nan), {"cmap": "turbo", "vmin": 0, "vmax": depth_max}),
            ("instance ids", np.ma.masked_equal(f.instance, 0), {"cmap": "tab20", "interpolation": "nearest"}),
        ]
        for col, (title, image, kw) in enumerate(panels):
            ax = fig.add_subplot(grid[row, col])
            im = ax.imshow(image, **kw)
            ax.set_title(f"{title}  (frame {k}, t = {seq.times[k]:.1f} s)" if col == 0 else title, fontsize=7)
            ax.axis("off")
            if col == 1:
                fig.colorbar(im, ax=ax, fraction=0.035, pad=0.02).ax.tick_params(labelsize=6)
        for col, name in enumerate(sparse_sets, start=3):
            depth, valid = read_sparse(seq.root, name, k)
            v, u = np.nonzero(valid)
            ax = fig.add_subplot(grid[row, col])
            ax.imshow(grey, cmap="gray", vmin=0, vmax=255)
            ax.scatter(u, v, c=depth[v, u], cmap="turbo", vmin=0, vmax=depth_max, s=5, linewidths=0)
            ax.set_title(f"{name}: {len(u)} points", fontsize=7)
            ax.axis("off")
    half = cols // 2
    if "imu" in seq.meta:
        imu = read_euroc_imu_csv(seq.root / "imu" / "imu0.csv")
        t = (imu.timestamps_ns - imu.timestamps_ns[0]) / 1e9
        for j, (data, label) in enumerate(((imu.gyro, "gyro [rad/s]"), (imu.accel, "specific force [m/s²]"))):
            ax = fig.add_subplot(grid[-1, j * half // 2 : (j + 1) * half // 2 or 1])
            for axis, colour in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
                ax.plot(t, data[:, axis], lw=0.6, color=colour, label="xyz"[axis])
            for k in frames:
                ax.axvline(seq.times[k], color="k", lw=0.5, ls=":")
            ax.set_title(f"IMU {label}, {seq.meta['imu']['preset']} at {seq.meta['imu']['rate_hz']:.0f} Hz", fontsize=7)
            ax.set_xlabel("t [s]", fontsize=7)
            ax.tick_params(labelsize=6)
            ax.legend(fontsize=6, loc="upper right", ncol=3)
    ax = fig.add_subplot(grid[-1, half:])
    p = seq.poses[:, :3, 3]
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:purple", lw=1)
    ax.plot(p[frames, 0], p[frames, 1], "ko", ms=3)
    step = max(1, len(seq) // 12)
    forward = seq.poses[::step, :3, 2]  # the optical axis in the world
    extent = float(np.ptp(p[:, :2], axis=0).max()) or 1.0
    ax.quiver(
        p[::step, 0],
        p[::step, 1],
        forward[:, 0],
        forward[:, 1],
        angles="xy",
        scale_units="xy",
        scale=8 / extent,
        width=0.003,
        color="tab:orange",
    )  # arrows an eighth of the path's extent
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("camera path from above (world x, y in m; arrows: view direction)", fontsize=7)
    ax.tick_params(labelsize=6)
    fig.suptitle(
        f"{seq.root.name}: {len(seq)} frames at {seq.fps:g} Hz, {seq.camera.width}x{seq.camera.height}", fontsize=9
    )
    fig.tight_layout()
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=80)
        plt.close(fig)
        Image.open(tmp).convert("RGB").quantize(colors=256).save(tmp, optimize=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("sequence", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--frames", help="comma-separated frame indices (default: first, middle, last)")
    a = p.parse_args()
    try:
        sheet(a.sequence, a.out, [int(x) for x in a.frames.split(",")] if a.frames else None)
    except (InputError, ValueError) as e:
        print(f"sample_sheet: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {a.out} ({a.out.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
