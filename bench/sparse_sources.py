"""Sparse depth sources at the sensor's resolution: points per frame, depth error by depth, frames under
VI-Depth's minimum, hull coverage and Clark-Evans, per source, pooled over a few short indoor sequences.

    OMP_NUM_THREADS=1 .venv/bin/python bench/sparse_sources.py [--seeds 0 1 2] [--seconds 4] [--clutter 1] [--out DIR]
        [--sources xivo:150:vio xivo:500:vio ...] [--pattern-params '{"fast_threshold": 10}'] [--source-params
        '{"track_min_views": 3}'] [--tag _variant]

Each seed is one hand-held indoor sequence at 640 x 480 and 30 fps with the D435i IMU (``--quality fast``);
every recipe runs over every frame (tracking and the VIO need them all), and every frame is scored, the
warm-up (the frames before the first with 3 valid points) counted apart. Depth error is |d - gt| / gt against
the rendered depth at the pixel each point is written to, pooled over every point. A sequence already in
``--out`` is reused, so a second run with other recipes only sparsifies.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import visynth.vio  # noqa: F401  (registers the "vio" depth source)
from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.sim.formats.void import read_depth_png
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.spec import parse_spec
from visynth.sim.sparse.stats import FrameStats, summarise
from visynth.sim.sparse.store import sparsify_sequence

DEFAULT_SOURCES = ("vins:150:gt", "vins:150:vio", "xivo:150:gt", "xivo:150:vio", "xivo:500:vio", "xivo:1500:vio")


def sequence(out: Path, seed: int, seconds: float, clutter: float) -> Path:
    path = out / (f"indoor_{seed}" if clutter == 1.0 else f"indoor_{seed}_clutter{clutter:g}")
    config = GenerateConfig(
        preset="indoor",
        trajectory="handheld",
        frames=int(round(30 * seconds)),
        fps=30.0,
        width=640,
        height=480,
        seed=seed,
        quality="fast",
        imu="d435i",
        clutter=clutter,
    )
    generate(config, path, progress=False)
    return path


def pooled(paths: list[Path], name: str) -> dict:
    frames, estimate, truth = [], [], []
    for path in paths:
        seq = load_sequence(path)
        stats = json.loads((path / "sparse" / name / "stats.json").read_text())["frames"]
        fields = FrameStats.__dataclass_fields__
        for row in stats:
            values = {k: (float("nan") if row[k] is None else row[k]) for k in fields}
            frames.append(FrameStats(**values))
            d = read_depth_png(path / "sparse" / name / "depth" / f"{row['frame']:06d}.png")
            m = d > 0
            estimate.append(d[m])
            truth.append(seq[row["frame"]].depth[m])
    out = summarise(frames, np.concatenate(estimate), np.concatenate(truth))
    # Each sequence has its own warm-up: the counts under the minimum add up per sequence, not over the pool.
    parts = [json.loads((p / "sparse" / name / "stats.json").read_text())["summary"] for p in paths]
    under = out["frames_under_min_valid_points"]
    for key in ("frames", "warmup_frames", "after_warmup"):
        under[key] = sum(p["frames_under_min_valid_points"][key] for p in parts)
    under["fraction"] = under["frames"] / out["frames"]
    return out


def row(recipe: str, s: dict) -> str:
    e, u = s["depth_error"], s["frames_under_min_valid_points"]

    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f}"

    bins = "; ".join(
        f"{b['from_m']:g}-{'' if b['to_m'] is None else format(b['to_m'], 'g')} m: {pct(b['rel_median'])} / "
        f"{pct(b['rel_p90'])} % ({b['points']})"
        for b in e["by_depth"]
    )
    return (
        f"| {recipe} | {s['points_per_frame']['median']:.0f} | {pct(e['rel_median'])} / {pct(e['rel_p90'])} % "
        f"| {bins} | {u['frames']} of {s['frames']} ({u['warmup_frames']} warm-up) "
        f"| {s['coverage_median']:.2f} | {s['clark_evans_median']:.2f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--sources", nargs="+", default=list(DEFAULT_SOURCES))
    parser.add_argument("--pattern-params", default=None, help="JSON of tracker settings for every recipe")
    parser.add_argument("--source-params", default=None, help="JSON of depth-source settings for every recipe")
    parser.add_argument("--overwrite", action="store_true", help="make the sets again (after a code change)")
    parser.add_argument("--clutter", type=float, default=1.0, help="the worlds' small objects (1 = lived-in)")
    parser.add_argument("--tag", default="", help="suffix of the stored sets' names (another variant beside)")
    parser.add_argument("--out", type=Path, default=Path("/tmp/visynth-bench-sparse"))
    args = parser.parse_args()
    pattern_params = json.loads(args.pattern_params) if args.pattern_params else None
    source_params = json.loads(args.source_params) if args.source_params else None
    paths = [sequence(args.out, seed, args.seconds, args.clutter) for seed in args.seeds]
    print(
        f"{len(paths)} indoor hand-held sequences (seeds {args.seeds}, clutter {args.clutter:g}) of {args.seconds:g} s "
        "at 640 x 480, 30 fps, D435i IMU; every frame scored\n"
    )
    print(
        "| source | points per frame (median) | depth error (median / p90) | by true depth (median / p90, points) "
        "| frames under 3 valid points | hull coverage | Clark-Evans |"
    )
    print("|---|---|---|---|---|---|---|")
    for recipe in args.sources:
        name, pattern, points, source = parse_spec(recipe)
        name += args.tag
        for path in paths:
            try:  # a stored set of the same recipe is reused (unless --overwrite) ...
                sparsify_sequence(
                    path, name, pattern, points, source, pattern_params, source_params, args.overwrite, False
                )
            except InputError as error:  # ... one of other settings (an older run) is made again
                if "a different sparse set" not in str(error):
                    raise
                sparsify_sequence(path, name, pattern, points, source, pattern_params, source_params, True, False)
        print(row(recipe, pooled(paths, name)), flush=True)


if __name__ == "__main__":
    sys.exit(run_command("bench/sparse_sources.py", main))
