"""How long a tracker's tracks live, by the kind of surface each one was born on.

    python scripts/track_life.py SEQ [SEQ ...] [--pattern xivo] [--params YAML] [--top 12]

Runs a tracker of sim.sparse.trackers (its defaults, or the ``pattern_params`` of a `visynth sparsify --params`
YAML) along each visynth sequence, every frame at the sequence's own rate and resolution, as `visynth sparsify`
does. A track's kind is the kind of surface under its first pixel (scenes.assets.InstanceGroups, the kinds of
scripts/error_budget.py --by-kind). Per kind it prints the tracks born, the share that live to the tracker's
reporting age (xivo's ``min_track_age``; vins reports every track), their median life in frames (a track still alive
at a sequence's end counts the frames it had), and the point-frames reported on them. A kind that FAST finds corners
on but whose tracks die young loses its points in the tracker, not in its texture.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter, defaultdict

import numpy as np

from visynth.base.cli import run_command


def track_lives(sequence, pattern: str, params: dict | None) -> tuple[dict[str, list[int]], Counter, int]:
    """One sequence: per kind, each track's life in frames; per kind, the point-frames reported; and the age at
    which a track is reported."""
    from visynth.scenes.assets import InstanceGroups
    from visynth.sim.sparse.trackers import make_tracker

    groups = InstanceGroups.of(sequence.scene)
    tracker = make_tracker(pattern, params, np.asarray(sequence.K))
    born: dict[int, tuple[int, str]] = {}  # id -> (first frame, kind)
    last: dict[int, int] = {}
    reported: Counter = Counter()
    for i in range(len(sequence)):
        frame = sequence[i]
        tracked = tracker.track(frame.rgb)
        live = tracked.live()
        height, width = frame.instance.shape
        for tid, (u, v) in zip(live.ids.tolist(), live.pixels.tolist()):
            if tid not in born:
                row, col = min(max(round(v), 0), height - 1), min(max(round(u), 0), width - 1)
                born[tid] = (i, groups.kinds[groups.kind_of[frame.instance[row, col]]])
            last[tid] = i
        reported.update(born[tid][1] for tid in tracked.ids.tolist())
    lives: dict[str, list[int]] = defaultdict(list)
    for tid, (first, kind) in born.items():
        lives[kind].append(last[tid] - first + 1)
    return lives, reported, int(getattr(tracker.params, "min_track_age", 1))


def main(argv=None) -> int:
    from visynth.base.checks import positive_int
    from visynth.base.errors import InputError
    from visynth.base.io import read_yaml_mapping
    from visynth.sim.sequence.reader import load_sequence

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sequences", nargs="+", metavar="SEQ", help="visynth sequence folders")
    parser.add_argument("--pattern", default="xivo", help="the tracker (vins or xivo; default xivo)")
    parser.add_argument("--params", default=None, metavar="YAML", help="a sparsify --params file (pattern_params)")
    parser.add_argument("--top", type=int, default=12, help="the kinds with the most tracks born (default 12)")
    args = parser.parse_args(argv)
    if args.pattern not in ("vins", "xivo"):
        raise InputError(f"--pattern {args.pattern!r}: expected vins or xivo (an image tracker)")
    top = positive_int(args.top, "--top")
    params = None
    if args.params is not None:
        params = read_yaml_mapping(args.params, "--params").get("pattern_params")
    lives: dict[str, list[int]] = defaultdict(list)
    reported: Counter = Counter()
    for path in args.sequences:
        one, shown, age = track_lives(load_sequence(path), args.pattern, params)
        for kind, values in one.items():
            lives[kind] += values
        reported += shown
    print(f"{args.pattern} tracks on {len(args.sequences)} sequence(s), by the kind of surface each was born on")
    print(
        f"| kind born on | tracks born | living {age} frames or more | median life [frames] | point-frames reported |"
    )
    print("|---|---|---|---|---|")
    for kind, values in sorted(lives.items(), key=lambda kv: -len(kv[1]))[:top]:
        values = np.asarray(values)
        print(
            f"| {kind} | {len(values)} | {100 * np.mean(values >= age):.0f} % | {np.median(values):.0f} | "
            f"{reported[kind]} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(run_command("scripts/track_life.py", main))
