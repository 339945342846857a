"""What the scaffolding alone does: GA against GA x scale-map scaffolding (no network), per sparse set, on the
same frames and pixels `visynth eval` scores (eval.run.evaluate_frames with the scaffolding standing where the
SML's prediction stands). It is what an SML with ``model.scale_base: scaffolding`` returns before any training
(training.sml), so it is the floor such an SML starts from; beside a trained SML's change it says what the network
added to its own input.

    python scripts/scaffold_only.py --dataset visynth:DIR --split test \\
        --sparse vins_150_gt --sparse xivo_150_vio --mono "simulated:0:scale_field=0.15,object_push=0.15" \\
        --reach 0 --reach 0.5 --neighbours 1 --neighbours 7

Every --reach is run with every --neighbours (training.scaffold.ScaffoldOptions). Prints a markdown table: frames
scored, GA's iRMSE, GA x scaffolding's, the change, and the median hull coverage (of the image).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from visynth.base.cli import run_command


def main(argv=None) -> int:
    from visynth.base.checks import positive_int, positive_number
    from visynth.eval.protocols import protocol_for
    from visynth.eval.run import evaluate_frames, method_summaries
    from visynth.training.inputs import ScaffoldPredictor
    from visynth.training.mono.spec import MonoChoice
    from visynth.training.scaffold import ScaffoldOptions
    from visynth.training.sources import DatasetArg, held_frames, resolve_sparse

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--split", default=None, help="a split (a visynth dataset is read whole without one)")
    parser.add_argument("--sparse", action="append", required=True, help="a stored sparse set or spec (repeatable)")
    parser.add_argument("--mono", default="simulated", help="a --mono spec (default: the stand-in)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reach", type=float, action="append", help="scaffold reach(es) in image widths (default 0)")
    parser.add_argument("--neighbours", type=int, action="append", help="knots' median neighbourhood(s) (default 1)")
    args = parser.parse_args(argv)
    options = [
        ScaffoldOptions(positive_number(r, "--reach", allow_zero=True), positive_int(n, "--neighbours"))
        for r in args.reach or [0.0]
        for n in args.neighbours or [1]
    ]

    dataset = DatasetArg.parse(args.dataset)
    protocol = protocol_for(dataset.kind, None)
    estimator = MonoChoice.parse(args.mono, args.seed).build("cpu")
    print("| sparse | reach | neighbours | frames scored | GA iRMSE [1/km] | GA x scaffolding | change | coverage |")
    print("|---|---|---|---|---|---|---|---|")
    for text in args.sparse:
        sparse = resolve_sparse(dataset, text, args.split)
        stream = held_frames(dataset, sparse, args.split, None, args.seed)
        for option in options:
            frames, _ = evaluate_frames(stream, estimator, protocol, ScaffoldPredictor(option), progress=False)
            summaries = method_summaries(frames, True)
            ga, scaffolded = summaries["GA only"].means["irmse"], summaries["GA+SML"].means["irmse"]
            coverage = np.median([f.coverage for f in frames if not f.degenerate])
            scored = f"{summaries['GA only'].n_scored} of {len(frames)}"
            print(
                f"| {text} | {option.reach:g} | {option.neighbours} | {scored} | "
                f"{ga:.2f} | {scaffolded:.2f} | {100 * (scaffolded / ga - 1):+.1f} % | {coverage:.2f} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(run_command("scripts/scaffold_only.py", main))
