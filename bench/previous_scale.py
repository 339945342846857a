"""A previous-scale SML (training.previous_scale) with its previous_scale channel fed three ways, on one test set:

    causal      eval's: the predecessor's scale map warped in with the frame's GA depth and the VIO's pose
    identity    always 1, as for a sequence's first frame (does the network need the channel, or is it worse anyway?)
    first-pass  causal, but the predecessor's map from a second run of it with the identity channel: what training
                warps into frame b (a's map with the identity channel), so no output feeds on an output

    python bench/previous_scale.py --dataset visynth:DIR --split test --sparse xivo_150_vio --checkpoint CKPT

Prints iRMSE, TAE and iTAE of GA+SML per way (eval.run.evaluate_frames, eval.temporal, as bench/temporal.py).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from visynth.base.cli import run_command


def main(argv=None) -> int:
    from visynth.eval import run as eval_run
    from visynth.eval.protocols import protocol_for
    from visynth.eval.temporal import TemporalAccumulator
    from visynth.training import previous_scale
    from visynth.training.align import DepthRange
    from visynth.training.inputs import SmlPredictor
    from visynth.training.mono.spec import MonoChoice
    from visynth.training.sources import DatasetArg, held_frames, resolve_sparse

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--split", default=None)
    parser.add_argument("--sparse", default=None)
    parser.add_argument("--mono", default="simulated")
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--ways", default="causal,identity,first-pass")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    start = time.perf_counter()
    dataset = DatasetArg.parse(args.dataset)
    protocol = protocol_for(dataset.kind, None)
    sparse = resolve_sparse(dataset, args.sparse, args.split)
    source = held_frames(dataset, sparse, args.split, None, args.seed)
    estimator = MonoChoice.parse(args.mono, args.seed).build("cpu")
    mono_cache: dict = {}
    prediction_range = DepthRange(protocol.min_pred_m, protocol.max_pred_m)

    class Identity(previous_scale.PreviousScale):
        def channel(self, sequence, depth, vio_pose, K):
            return np.full(np.shape(depth), previous_scale.IDENTITY, np.float32)

    print(f"{args.checkpoint} on {args.dataset} split {args.split} sparse {sparse.text}")
    print("| channel | frames | iRMSE [1/km] | TAE [%] | iTAE [1/km] |\n|---|---|---|---|---|")
    for way in args.ways.split(","):
        sml = SmlPredictor(args.checkpoint, prediction_range=prediction_range, device="cpu")
        if not sml.needs_previous:
            raise SystemExit(f"{args.checkpoint}: not a previous-scale SML")
        state = previous_scale.PreviousScale
        if way == "identity":
            state = Identity
        elif way == "first-pass":
            predict = sml.predict

            def first_pass(aligned, rgb, channel=None, predict=predict):
                inverse, _ = predict(aligned, rgb, channel)
                _, scales = predict(aligned, rgb, np.ones_like(channel))  # the map training warps into b
                return inverse, scales

            sml.predict = first_pass
        elif way != "causal":
            raise SystemExit(f"--ways: unknown {way!r}")
        eval_run.PreviousScale = state
        acc = TemporalAccumulator(["GA only", "GA+SML"])
        frames, _ = eval_run.evaluate_frames(
            source, estimator, protocol, sml, progress=False, mono_cache=mono_cache, temporal=acc
        )
        eval_run.PreviousScale = previous_scale.PreviousScale
        summary = eval_run.method_summaries(frames, True)["GA+SML"]
        figures = acc.overall()["GA+SML"]
        print(
            f"| {way} | {summary.n_scored} | {summary.means['irmse']:.2f} | {figures['tae']:.3f} | "
            f"{figures['itae']:.2f} |"
        )
    print(f"{time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/previous_scale.py", main))
