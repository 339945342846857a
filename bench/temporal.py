"""Temporal GA and the temporally trained SML against per-frame GA / the per-frame SML (issue 25's acceptance):
iRMSE, TAE, iTAE and the GA log-scale jitter of each setting on one test set, with each row's change against
the first. The frames and their monocular maps are made once and held in memory; every setting scores the same
frames (eval.run.evaluate_frames, eval.temporal, as `visynth eval --temporal` does).

    # temporal GA settings, GA only
    python bench/temporal.py --dataset visynth:DIR --split test --sparse xivo_150_vio \\
        --ga none,kalman:0.05,window:10
    # SML checkpoints (per-frame GA), GA+SML rows
    python bench/temporal.py --dataset visynth:DIR --split test --sparse xivo_150_vio \\
        --checkpoint plain=runs/a.ckpt --checkpoint temporal=runs/b.ckpt

Prints a markdown table (and writes it as JSON with --json FILE). For the GA rows, a second table: the GA
log-scale jitter *relative to the oracle* (``oracle_jitter``): the same jitter (eval.temporal.rate_jitter, the mean
over sequences of the sd per second of the change between consecutive scored frames) of ``log s_GA - log
s_oracle``, where the oracle is GA fitted on every valid ground-truth pixel of the same frame (the protocol's
pixels); beside it the oracle's own jitter, which is the monocular map's (the stand-in's drift) and which a right
GA must follow. ``--oracle`` adds a GA row aligned with that oracle fit itself (not causal: the floor of TAE for any
alignment of scale and shift).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from visynth.base.cli import run_command


def _row(label, ga_text, results, acc, method, summaries):
    overall = acc.overall()
    figures = overall.get(method, {})
    return {
        "setting": label,
        "temporal_ga": ga_text,
        "method": method,
        "frames": summaries[method].n_scored,
        "irmse": summaries[method].means["irmse"],
        "tae": figures.get("tae", float("nan")),
        "itae": figures.get("itae", float("nan")),
        "pairs": figures.get("pairs", 0),
        "ga_log_scale_jitter": overall["ga_log_scale_jitter"],
        "per_sequence_jitter": [s["ga_log_scale_jitter"] for s in acc.summaries()],
        "inverted": overall["ga_inverted_frames"],
    }


def oracle_fits(source, mono_cache, protocol) -> dict:
    """Per frame name, the GA fitted on every valid ground-truth pixel (the protocol's) of the frame."""
    from visynth.training.align import fit_global_alignment
    from visynth.training.inputs import inverse_of_valid

    out = {}
    for frame in source:
        gt = frame.sample.depth_gt_m
        valid = protocol.valid_mask(gt)
        out[frame.sample.name] = fit_global_alignment(mono_cache[frame.sample.name], inverse_of_valid(gt, valid), valid)
    return out


class OracleGA:
    """Stands where a TemporalGA stands in eval.run.evaluate_frames: each frame aligned with its oracle fit (every
    ground-truth pixel; not causal, no sensor gives it), the floor of what any alignment of scale and shift can do
    for TAE. A frame whose own fit is degenerate stays so, as in every other row."""

    text = "oracle"
    needs_frame = False

    def __init__(self, fits_in_order: list) -> None:
        self.fits = fits_in_order

    def make(self) -> "_NextOracleFit":
        return _NextOracleFit(iter(self.fits))


class _NextOracleFit:
    """The filter OracleGA makes: the frames come in source order, so each update takes the next oracle fit."""

    def __init__(self, fits) -> None:
        self.fits = fits

    def update(self, sequence, time_s, fit, z, v, pixels=None):
        oracle = next(self.fits)
        return oracle if int(fit.status) == 0 else fit  # 0: training.align.AlignStatus.OK


def oracle_jitter(results, source, oracle: dict[str, float]) -> dict:
    """GA's log-scale jitter relative to the oracle, and the oracle's own, over the scored frames whose GA and
    oracle scales are both > 0: per sequence and their mean (as eval.temporal's GA jitter)."""
    from visynth.eval.run import frame_position
    from visynth.eval.temporal import rate_jitter

    times = {f.sample.name: f.time_s for f in source}
    sequences: dict[str, list[tuple[float, float, float]]] = {}
    for r in results:
        if r.degenerate or not (r.ga_scale > 0 and oracle[r.name] > 0):
            continue
        sequence, position = frame_position(r.name)
        time_s = times[r.name] if times[r.name] is not None else float(position)
        sequences.setdefault(sequence, []).append((time_s, np.log(r.ga_scale), np.log(oracle[r.name])))
    relative, own = [], []
    for rows in sequences.values():
        t, ga, best = (np.array(c) for c in zip(*rows))
        relative.append(rate_jitter(ga - best, t))
        own.append(rate_jitter(best, t))

    def mean(values):
        values = [v for v in values if np.isfinite(v)]
        return float(np.mean(values)) if values else float("nan")

    return {
        "relative": mean(relative),
        "oracle": mean(own),
        "relative_per_sequence": relative,
        "oracle_per_sequence": own,
    }


def main(argv=None) -> int:
    from visynth.eval.protocols import protocol_for
    from visynth.eval.run import evaluate_frames, method_summaries
    from visynth.eval.temporal import TemporalAccumulator
    from visynth.training.align import DepthRange
    from visynth.training.inputs import SmlPredictor
    from visynth.training.mono.spec import MonoChoice
    from visynth.training.sources import DatasetArg, held_frames, resolve_sparse
    from visynth.training.temporal import TemporalGA

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--split", default=None)
    parser.add_argument("--sparse", default=None)
    parser.add_argument("--mono", default="simulated")
    parser.add_argument("--ga", default="none", help="comma-separated --temporal-ga settings (GA only rows)")
    parser.add_argument("--checkpoint", action="append", default=[], help="LABEL=CKPT (GA+SML rows, per-frame GA)")
    parser.add_argument(
        "--oracle", action="store_true", help="add a GA row aligned on every ground-truth pixel (TAE's floor)"
    )
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)

    dataset = DatasetArg.parse(args.dataset)
    protocol = protocol_for(dataset.kind, None)
    sparse = resolve_sparse(dataset, args.sparse, args.split)
    start = time.perf_counter()
    source = held_frames(dataset, sparse, args.split, args.max_frames, args.seed)
    estimator = MonoChoice.parse(args.mono, args.seed).build("cpu")
    mono_cache: dict = {}
    rows = []
    fits = oracle = None
    for text in args.ga.split(","):
        ga = TemporalGA.parse(text.strip())
        acc = TemporalAccumulator(["GA only"])
        results, _ = evaluate_frames(
            source, estimator, protocol, None, progress=False, mono_cache=mono_cache, temporal_ga=ga, temporal=acc
        )
        rows.append(_row(f"GA {ga.text}", ga.text, results, acc, "GA only", method_summaries(results, False)))
        if oracle is None:  # after the first pass, which fills mono_cache
            fits = oracle_fits(source, mono_cache, protocol)
            oracle = {name: float(fit.scale) for name, fit in fits.items()}
        rows[-1]["oracle_jitter"] = oracle_jitter(results, source, oracle)
    if args.oracle:
        acc = TemporalAccumulator(["GA only"])
        results, _ = evaluate_frames(
            source,
            estimator,
            protocol,
            None,
            progress=False,
            mono_cache=mono_cache,
            temporal_ga=OracleGA([fits[f.sample.name] for f in source]),
            temporal=acc,
        )
        rows.append(
            _row(
                "GA oracle (every ground-truth pixel)",
                "oracle",
                results,
                acc,
                "GA only",
                method_summaries(results, False),
            )
        )
    for entry in args.checkpoint:
        label, _, path = entry.partition("=")
        sml = SmlPredictor(path, prediction_range=DepthRange(protocol.min_pred_m, protocol.max_pred_m), device="cpu")
        acc = TemporalAccumulator(["GA only", "GA+SML"])
        results, _ = evaluate_frames(
            source, estimator, protocol, sml, progress=False, mono_cache=mono_cache, temporal=acc
        )
        rows.append(_row(label, "none", results, acc, "GA+SML", method_summaries(results, True)))

    def change(key, row, first):
        if not (np.isfinite(row[key]) and np.isfinite(first[key])) or first[key] == 0:
            return ""
        return f" ({100 * (row[key] - first[key]) / first[key]:+.1f} %)"

    points = np.mean([int(f.sample.sparse_valid.sum()) for f in source])
    print(
        f"{args.dataset} split {args.split} sparse {sparse.text}: {len(source)} frames, {points:.0f} points per "
        f"frame, {estimator.label}; {time.perf_counter() - start:.0f} s"
    )
    print("| setting | frames | iRMSE [1/km] | TAE [%] | iTAE [1/km] | GA log-scale jitter [1/s] (per sequence) |")
    print("|---|---|---|---|---|---|")
    groups = {
        "GA only": [r for r in rows if r["method"] == "GA only"],
        "GA+SML": [r for r in rows if r["method"] != "GA only"],
    }
    for group in groups.values():
        for row in group:
            first = group[0]
            per_seq = ", ".join(f"{j:.2f}" for j in row["per_sequence_jitter"])
            print(
                f"| {row['setting']} | {row['frames']} | {row['irmse']:.2f}{change('irmse', row, first)} | "
                f"{row['tae']:.3f}{change('tae', row, first)} | {row['itae']:.2f}{change('itae', row, first)} | "
                f"{row['ga_log_scale_jitter']:.3f}{change('ga_log_scale_jitter', row, first)} ({per_seq}) |"
            )
    ga_rows = [r for r in rows if "oracle_jitter" in r]
    if ga_rows:
        print(
            "\n| setting | GA log-scale jitter [1/s] | oracle's own [1/s] "
            "| GA relative to the oracle [1/s] (per sequence) |"
        )
        print("|---|---|---|---|")
        for row in ga_rows:
            o, first = row["oracle_jitter"], ga_rows[0]["oracle_jitter"]
            per_seq = ", ".join(f"{j:.2f}" for j in o["relative_per_sequence"])
            rel = (
                f"{100 * (o['relative'] - first['relative']) / first['relative']:+.1f} %"
                if row is not ga_rows[0]
                else ""
            )
            print(
                f"| {row['setting']} | {row['ga_log_scale_jitter']:.3f} | {o['oracle']:.3f} | "
                f"{o['relative']:.3f}{f' ({rel})' if rel else ''} ({per_seq}) |"
            )
    # checkpoints labelled "NAME seed K": mean +- sd (over the seeds) per NAME, and each NAME's change against
    # the first NAME's mean
    seeded: dict[str, list[dict]] = {}
    for row in rows:
        name, sep, seed = row["setting"].rpartition(" seed ")
        if sep and seed.isdigit():
            seeded.setdefault(name, []).append(row)
    if seeded:
        print("\n| SML | seeds | iRMSE [1/km] | TAE [%] | iTAE [1/km] |")
        print("|---|---|---|---|---|")
        base = None
        for name, group in seeded.items():
            stats = {
                k: (np.mean([r[k] for r in group]), np.std([r[k] for r in group])) for k in ("irmse", "tae", "itae")
            }
            base = base or stats
            cells = [
                f"{m:.2f} ± {sd:.2f}"
                + (f" ({100 * (m - base[k][0]) / base[k][0]:+.1f} %)" if stats is not base else "")
                for k, (m, sd) in stats.items()
            ]
            print(f"| {name} | {len(group)} | " + " | ".join(cells) + " |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/temporal.py", main))
