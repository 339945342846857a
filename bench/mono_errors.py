"""Where a train-mono network's AbsRel comes from: beside the network's score, what a prediction that held
the ground truth's own structure down to 1/4 .. 1/32 of the frame's resolution, and nothing finer, would
score under eval-mono's alignment; and the network's error by depth band.

    python bench/mono_errors.py --checkpoint CKPT --dataset visynth:runs/mono_small --split test

A network that scores like ground truth at 1/32 of the resolution (a 4 x 5 grid at 128 x 160) errs in the
coarse layout of the scene, not at its edges: a sharper decoder would not help it, more learning would.
"""

from __future__ import annotations

import argparse
import itertools
import sys

import cv2
import numpy as np

from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.eval.mono import parse_network, score_frame
from visynth.eval.protocols import protocol_for
from visynth.training.mono.spec import make_estimator
from visynth.training.sources import DatasetArg, frame_groups

FACTORS = (4, 8, 16, 32)
BANDS_M = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, np.inf)


def coarse_ground_truth(gt_depth: np.ndarray, valid: np.ndarray, factor: int) -> np.ndarray:
    """Ground-truth inverse depth area-averaged to 1/factor of the resolution and interpolated back (holes
    filled with the median first, so they do not drag their neighbours to zero)."""
    inverse = np.where(valid, 1.0 / np.where(valid, gt_depth, 1.0), np.median(1.0 / gt_depth[valid]))
    height, width = inverse.shape
    small = cv2.resize(inverse, (max(width // factor, 1), max(height // factor, 1)), interpolation=cv2.INTER_AREA)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", required=True, help="a train-mono checkpoint (CKPT or visynth:CKPT)")
    parser.add_argument("--dataset", required=True, help="KIND:PATH with ground truth, as eval-mono takes it")
    parser.add_argument("--split", default=None)
    parser.add_argument("--max-frames", type=int, default=None)
    args = parser.parse_args()

    from tqdm import tqdm

    kind, weights = parse_network(args.checkpoint)
    dataset = DatasetArg.parse(args.dataset)
    protocol = protocol_for(dataset.kind, None)
    estimator = make_estimator(kind, weights=weights)
    groups = frame_groups(dataset.kind, dataset.path, args.split)
    total = sum(g.length for g in groups) if args.max_frames is None else args.max_frames
    # Frames are read one at a time (a SourceFrame holds its arrays): --max-frames reads no more than it scores.
    frames = itertools.islice((f for g in groups for f in g.frames()), args.max_frames)

    def absrel(pred_inv, gt, valid):
        scored = score_frame(pred_inv, gt, valid, protocol)
        return None if scored is None else (scored[0]["absrel"], scored[1])

    scores = {name: [] for name in ["network", *(f"ground truth at 1/{k}" for k in FACTORS)]}
    band_pixels, band_error = np.zeros(len(BANDS_M) - 1), np.zeros(len(BANDS_M) - 1)
    for frame in tqdm(frames, total=total, desc="mono errors", unit="frame"):
        sample = frame.sample
        gt, valid = sample.depth_gt_m, protocol.valid_mask(sample.depth_gt_m)
        if np.count_nonzero(valid) < 2:
            continue
        scored = absrel(estimator.predict(sample.rgb), gt, valid)
        if scored is None:
            continue
        scores["network"].append(scored[0])
        relative = np.abs(scored[1] - gt)[valid] / gt[valid]
        band = np.digitize(gt[valid], BANDS_M) - 1
        np.add.at(band_pixels, band, 1)
        np.add.at(band_error, band, relative)
        for k in FACTORS:
            scores[f"ground truth at 1/{k}"].append(absrel(coarse_ground_truth(gt, valid, k), gt, valid)[0])

    if not scores["network"]:
        raise InputError(f"{dataset}: no frame with ground truth in the {protocol.name} protocol's range")
    print(f"{estimator.label} on {dataset} ({len(scores['network'])} frames, {protocol.name} protocol)")
    print(f"{'prediction':28s} AbsRel")
    for name, values in scores.items():
        print(f"{name:28s} {np.mean(values):.4f}")
    print(f"\n{'depth band [m]':16s} {'pixels':>7s} {'AbsRel':>7s} {'error share':>12s}")
    for k in range(len(BANDS_M) - 1):
        if band_pixels[k]:
            label = f"{BANDS_M[k]:g}-{BANDS_M[k + 1]:g}"
            print(
                f"{label:16s} {band_pixels[k] / band_pixels.sum():7.1%} {band_error[k] / band_pixels[k]:7.3f} "
                f"{band_error[k] / band_error.sum():12.1%}"
            )
    per_frame = np.array(scores["network"])
    print("\nper-frame network AbsRel, percentiles 10/50/90:", np.percentile(per_frame, [10, 50, 90]).round(3))
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/mono_errors.py", main))
