"""The coherent stand-in calibrated against a learned network (issue 25, What to build 2): TAE, iTAE, iRMSE and
the GA log-scale jitter of per-frame GA with each monocular estimator, on the same frames and sparse points,
side by side, with each row's ratio to the first (the reference network). The frames are read once; every
estimator scores the same ones (eval.run.evaluate_frames, eval.temporal, as `visynth eval --temporal` does).

    python bench/stand_in.py --dataset visynth:DIR --sparse xivo_150_vio \\
        --mono "network=visynth:runs/mono_cpu/checkpoints/last.ckpt" \\
        --mono "stand-in before=simulated:0:scale_field=0.15,object_push=0.15,drift=0.1" \\
        --mono "stand-in=simulated:0:scale_field=0.15,object_push=0.15"

Beside the figures of the acceptance it prints, per estimator, how much the GA scale moves over a sequence
(the range of log s, mean over sequences) and the mean |d log s / dt|: the drift, which the jitter (an sd of
the rate) does not count; and the median over sequences of TAE and jitter, which one sequence's VIO warm-up
does not dominate. A frame GA cannot fit (fewer than 3 points) is left out of every row alike.
Prints a markdown table (and writes it as JSON with --json FILE).

On a visynth dataset a second table says whether the errors follow whole objects or their parts. After the best
affine map of the monocular inverse depth to the true one (least squares over the frame's pixels, no sparse
points), r = log(z_mapped / z_true); it gives the share of r's variance that one factor per whole object
explains, over the share that one factor per surface (instance id) explains: near 1 where an object errs as one,
lower where each of its parts errs on its own. The median over the frames.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from visynth.base.cli import run_command


def _scale_motion(acc) -> tuple[float, float]:
    """Mean over sequences of the range of log s and of the mean |d log s / dt| (1/s)."""
    ranges, rates = [], []
    for seq in acc.sequences.values():
        scales, times = np.asarray(seq.scales), np.asarray(seq.times)
        keep = scales > 0
        log_s, t = np.log(scales[keep]), times[keep]
        if log_s.size >= 2:
            ranges.append(float(log_s.max() - log_s.min()))
            rates.append(float(np.mean(np.abs(np.diff(log_s) / np.diff(t)))))
    return (float(np.mean(ranges)), float(np.mean(rates))) if ranges else (float("nan"), float("nan"))


def explained(r: np.ndarray, groups: np.ndarray) -> float:
    """The share of r's variance that one mean per group (integer labels) explains."""
    _, index = np.unique(groups, return_inverse=True)
    means = np.bincount(index, weights=r) / np.bincount(index)
    total = np.sum((r - r.mean()) ** 2)
    return float(1.0 - np.sum((r - means[index]) ** 2) / total) if total > 0 else float("nan")


def object_share(mono_inv: np.ndarray, depth: np.ndarray, instances: np.ndarray, object_of: np.ndarray) -> float:
    """One frame's share of r's variance (the docstring's second table) that one factor per whole object explains,
    over the share one factor per surface explains; ``object_of``: each instance id's object
    (scenes.assets.InstanceGroups)."""
    import cv2

    if mono_inv.shape != depth.shape:
        mono_inv = cv2.resize(mono_inv.astype(np.float32), depth.shape[::-1], interpolation=cv2.INTER_LINEAR)
    valid = (depth > 0) & np.isfinite(mono_inv)
    true_inv = 1.0 / depth[valid]
    a, b = np.linalg.lstsq(np.stack([mono_inv[valid], np.ones(true_inv.size)], 1), true_inv, rcond=None)[0]
    mapped = a * mono_inv[valid] + b
    keep = mapped > 0  # a mapped inverse depth <= 0 has no depth
    r = np.log(true_inv[keep] / mapped[keep])
    ids = instances[valid][keep]
    return explained(r, object_of[ids]) / explained(r, ids)


def main(argv=None) -> int:
    from visynth.base.errors import InputError
    from visynth.eval.protocols import protocol_for
    from visynth.eval.run import evaluate_frames, method_summaries
    from visynth.eval.temporal import TemporalAccumulator
    from visynth.training.mono.spec import MonoChoice
    from visynth.training.sources import DatasetArg, SceneGroups, held_frames, resolve_sparse

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--split", default=None, help="a split (a visynth dataset is read whole without one)")
    parser.add_argument("--sparse", default=None)
    parser.add_argument("--mono", action="append", required=True, help="LABEL=SPEC (a --mono spec); first = reference")
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)

    choices = []
    for entry in args.mono:
        label, sep, spec = entry.partition("=")
        if not sep or not label or not spec:
            raise InputError(f"--mono {entry!r}: expected LABEL=SPEC, e.g. network=visynth:CKPT")
        choices.append((label, MonoChoice.parse(spec, args.seed)))

    dataset = DatasetArg.parse(args.dataset)
    protocol = protocol_for(dataset.kind, None)
    sparse = resolve_sparse(dataset, args.sparse, args.split)
    start = time.perf_counter()
    source = held_frames(dataset, sparse, args.split, args.max_frames, args.seed)
    scenes = SceneGroups(dataset.path) if dataset.kind == "visynth" else None
    rows = []
    for label, choice in choices:
        estimator = choice.build("cpu")
        acc = TemporalAccumulator(["GA only"])
        results, _ = evaluate_frames(source, estimator, protocol, None, progress=False, temporal=acc)
        summary = method_summaries(results, False)["GA only"]
        overall = acc.overall()
        log_range, log_rate = _scale_motion(acc)
        shares = [
            object_share(
                np.asarray(f.mono_inverse_depth(estimator)),
                f.sample.depth_gt_m,
                f.instances,
                scenes.of(f.sample.name).object_of,
            )
            for f in source
            if scenes is not None and f.instances is not None
        ]
        rows.append(
            {
                "label": label,
                "mono": choice.text,
                "frames": summary.n_scored,
                "irmse": summary.means["irmse"],
                "tae": overall["GA only"]["tae"],
                "itae": overall["GA only"]["itae"],
                "ga_log_scale_jitter": overall["ga_log_scale_jitter"],
                "sequences": [s["sequence"] for s in acc.summaries()],
                "per_sequence_jitter": [s["ga_log_scale_jitter"] for s in acc.summaries()],
                "per_sequence_tae": [s.get("GA only", {}).get("tae", float("nan")) for s in acc.summaries()],
                "ga_log_scale_range": log_range,
                "ga_log_scale_mean_rate": log_rate,
                "objects_over_surfaces": shares,
            }
        )

    points = np.mean([int(f.sample.sparse_valid.sum()) for f in source])
    print(
        f"{args.dataset} split {args.split} sparse {sparse.text}: {len(source)} frames, {points:.0f} points per "
        f"frame; per-frame GA; {time.perf_counter() - start:.0f} s"
    )
    keys = ("irmse", "tae", "itae", "ga_log_scale_jitter")
    print(
        "| monocular | frames | iRMSE [1/km] | TAE [%] | iTAE [1/km] | GA log-scale jitter [1/s] | "
        "log-scale range | mean abs d log s/dt [1/s] | median over sequences: TAE, jitter | TAE per sequence | "
        "jitter per sequence |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    first = rows[0]
    for row in rows:
        cells = []
        for key in keys:
            ratio = f" ({row[key] / first[key]:.2f}x)" if row is not first and first[key] else ""
            cells.append(f"{row[key]:.3f}{ratio}" if key != "irmse" else f"{row[key]:.2f}{ratio}")
        per_seq = ", ".join(f"{j:.2f}" for j in row["per_sequence_jitter"])
        per_tae = ", ".join(f"{j:.2f}" for j in row["per_sequence_tae"])
        medians = [np.nanmedian(row[k]) for k in ("per_sequence_tae", "per_sequence_jitter")]
        median_cells = ", ".join(
            f"{m:.2f}" + (f" ({m / f:.2f}x)" if row is not first else "")
            for m, f in zip(medians, [np.nanmedian(first[k]) for k in ("per_sequence_tae", "per_sequence_jitter")])
        )
        print(
            f"| {row['label']} (`{row['mono']}`) | {row['frames']} | " + " | ".join(cells) + f" | "
            f"{row['ga_log_scale_range']:.3f} | {row['ga_log_scale_mean_rate']:.3f} | {median_cells} | {per_tae} | "
            f"{per_seq} |"
        )
    print("sequences: " + ", ".join(rows[0]["sequences"]))
    if rows[0]["objects_over_surfaces"]:
        print()
        print("| monocular | frames | whole objects' share of r's variance over surfaces' (median) |")
        print("|---|---|---|")
        for row in rows:
            shares = row["objects_over_surfaces"]
            print(f"| {row['label']} | {len(shares)} | {np.nanmedian(shares):.2f} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/stand_in.py", main))
