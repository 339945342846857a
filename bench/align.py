"""Benchmark: global alignment and scale-map scaffolding at 640 x 480, beside the VI-Depth baselines.

    .venv/bin/python bench/align.py [--frames 8] [--repeats 7]

Prints ms per frame (best of --repeats runs, so that other load on the machine inflates neither side) for
GA (numpy per frame and batched, torch batched; the baseline is VI-Depth's full-image
``compute_scale_and_shift_ls``) and for scaffolding (the default numpy path, which never calls Qhull; the
``match_griddata_ties=True`` path, which reproduces griddata bit for bit; the torch path on the CPU, and on CUDA
when present; the baseline is scipy griddata at every pixel, as VI-Depth does), with 150 / 500 / 1500 uniformly
random sparse points. It states how the default agrees with griddata: the frames whose knots hold a cocircular
group (there the split of those knots is a choice, griddata's made by Qhull's insertion order), the share of
pixels inside such groups (training.scaffold.cocircular_region), and outside them the share of pixels that differ
and the largest difference; plus the largest difference of the exact path anywhere.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch
from scipy.spatial import Delaunay

from visynth.base.cli import run_command
from visynth.base.seeding import stream
from visynth.training import align, scaffold
from visynth.training.delaunay import delaunay

HEIGHT, WIDTH = 480, 640
DENSITIES = (150, 500, 1500)


def make_frames(n_points: int, n_frames: int, seed: int = 0):
    """Relative inverse depth, sparse inverse depth and validity for n_frames synthetic frames."""
    rng = stream(seed, "bench", "align", str(n_points))
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH]
    z, sparse, valid = [], [], []
    for _ in range(n_frames):
        # A smooth random inverse-depth field (1/m) and an affine-distorted "monocular" copy of it.
        a, b, c = rng.uniform(-1, 1, 3)
        true_inv = 0.4 + 0.3 * (1 + np.sin(a * cols / 90.0 + b * rows / 70.0 + c))
        pred = (true_inv - rng.uniform(0.05, 0.1)) / rng.uniform(0.2, 0.5) + rng.normal(0, 0.02, true_inv.shape)
        mask = np.zeros(HEIGHT * WIDTH, bool)
        mask[rng.choice(HEIGHT * WIDTH, n_points, replace=False)] = True
        mask = mask.reshape(HEIGHT, WIDTH)
        target = np.where(mask, true_inv * rng.uniform(0.9, 1.1, true_inv.shape), 0.0)
        z.append(pred.astype(np.float32))
        sparse.append(target.astype(np.float32))
        valid.append(mask)
    return np.stack(z), np.stack(sparse), np.stack(valid)


def vi_depth_ga(prediction, target, mask):
    """The baseline: VI-Depth's compute_scale_and_shift_ls (normal equations summed over the whole image)."""
    a_00 = np.sum(mask * prediction * prediction)
    a_01 = np.sum(mask * prediction)
    a_11 = np.sum(mask)
    b_0 = np.sum(mask * prediction * target)
    b_1 = np.sum(mask * target)
    det = a_00 * a_11 - a_01 * a_01
    return (a_11 * b_0 - a_01 * b_1) / det, (-a_01 * b_0 + a_00 * b_1) / det


def best_ms(fn, repeats: int) -> float:
    """Best of ``repeats`` timed calls after one warm-up call (numba compilation, allocator, caches)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * min(times)


def ms_per_frame(fn_of_frame, n_frames: int, repeats: int) -> float:
    """Mean over frames of each frame's best time: short calls, so load elsewhere biases neither side."""
    return float(np.mean([best_ms(lambda: fn_of_frame(i), repeats) for i in range(n_frames)]))


def sync(device: str):
    if device == "cuda":
        torch.cuda.synchronize()


def torch_batch_ms(fn, arrays, device: str, repeats: int) -> float:
    """ms per frame of ``fn`` on the whole batch of ``arrays``, moved to ``device`` once, best of ``repeats``."""
    tensors = [torch.from_numpy(a).to(device) for a in arrays]

    def run():
        fn(*tensors)
        sync(device)

    return best_ms(run, repeats) / len(arrays[0])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    print(
        f"640x480, {args.frames} frames; ms per frame: per-frame columns are each frame's best of "
        f"{args.repeats} runs, batch columns the best batch of {args.repeats} over {args.frames} "
        f"(torch {torch.__version__}, {torch.get_num_threads()} threads)"
    )

    print("\nGlobal alignment (fit + apply + clamp to 0.1..8 m)")
    header = f"{'points':>7} {'VI-Depth np':>12} {'numpy':>8} {'np batch':>9}" + "".join(
        f" {'torch ' + d:>11}" for d in devices
    )
    print(header)
    for n in DENSITIES:
        z, v, m = make_frames(n, args.frames)

        def baseline(i):
            s, t = vi_depth_ga(z[i], v[i], m[i])
            np.clip(z[i] * s + t, 1 / 8.0, 1 / 0.1)

        row = [
            ms_per_frame(baseline, len(z), args.repeats),
            ms_per_frame(lambda i: align.global_align(z[i], v[i], m[i]), len(z), args.repeats),
            best_ms(lambda: align.global_align(z, v, m), args.repeats) / len(z),
        ]
        row += [torch_batch_ms(align.global_align_torch, (z, v, m), device, args.repeats) for device in devices]
        print(f"{n:>7} {row[0]:>12.3f} {row[1]:>8.3f} {row[2]:>9.3f}" + "".join(f" {r:>11.3f}" for r in row[3:]))

    print(
        "\nScale-map scaffolding (knots from GA, interpolation, 1 outside the hull). 'default': our own Delaunay"
        " (match_griddata_ties=False, no Qhull); 'exact': griddata's values (Qhull for frames with cocircular knots)"
    )
    print(
        f"{'points':>7} {'griddata':>9} {'default':>8} {'speed-up':>9} {'exact':>7} {'speed-up':>9}"
        f" {'Qhull alone':>12}"
        + "".join(f" {'torch ' + d:>11}" for d in devices)
        + f" {'tie frames':>11} {'in groups':>10} {'differ outside':>15} {'max |d| outside':>16}"
        f" {'max |exact - griddata|':>23}"
    )
    for n in DENSITIES:
        z, v, m = make_frames(n, args.frames)
        ga, _ = align.global_align(z, v, m)
        worst_exact = worst_outside = in_groups = differ_outside = 0.0
        tie_frames = 0
        for i in range(len(z)):
            reference = scaffold.scaffold_reference(ga[i], v[i], m[i])
            exact = scaffold.scaffold(ga[i], v[i], m[i], match_griddata_ties=True)
            worst_exact = max(worst_exact, float(np.abs(exact - reference).max()))
            own = scaffold.scaffold(ga[i], v[i], m[i])
            xy = np.column_stack(np.nonzero(m[i])[::-1]).astype(np.int64)
            simplices, has_tie = delaunay(xy)
            tie_frames += has_tie
            region = scaffold.cocircular_region(xy, simplices, m[i].shape)
            outside = np.abs(own - reference)[~region]
            in_groups += float(region.mean()) / len(z)
            differ_outside += float(np.mean(outside > 1e-5)) / len(z)
            worst_outside = max(worst_outside, float(outside.max()))
        reference_ms = ms_per_frame(lambda i: scaffold.scaffold_reference(ga[i], v[i], m[i]), len(z), args.repeats)
        own_ms = ms_per_frame(lambda i: scaffold.scaffold(ga[i], v[i], m[i]), len(z), args.repeats)
        exact_ms = ms_per_frame(
            lambda i: scaffold.scaffold(ga[i], v[i], m[i], match_griddata_ties=True), len(z), args.repeats
        )
        # The floor of any path that must reproduce griddata's split of cocircular knots: its own Qhull call.
        points = [np.column_stack(np.nonzero(m[i])[::-1]).astype(np.float64) for i in range(len(z))]
        qhull_ms = ms_per_frame(lambda i: Delaunay(points[i]), len(z), args.repeats)
        torch_ms = [torch_batch_ms(scaffold.scaffold_torch, (ga, v, m), device, args.repeats) for device in devices]
        print(
            f"{n:>7} {reference_ms:>9.2f} {own_ms:>8.2f} {reference_ms / own_ms:>8.1f}x {exact_ms:>7.2f}"
            f" {reference_ms / exact_ms:>8.1f}x {qhull_ms:>12.2f}"
            + "".join(f" {t:>11.2f}" for t in torch_ms)
            + f" {f'{tie_frames}/{len(z)}':>11} {100 * in_groups:>9.3f}% {100 * differ_outside:>14.4f}%"
            f" {worst_outside:>16.2e} {worst_exact:>23.2e}"
        )
    print(
        "differ outside: pixels outside the cocircular groups where default and griddata differ by > 1e-5 (griddata"
        " returns its fill value on some hull-boundary pixels by rounding; inside the groups both are valid"
        " Delaunay interpolants of the same knots)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/align.py", main))
