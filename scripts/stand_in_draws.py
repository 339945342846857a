"""Is a held-out scene's gain the scene's own, or the stand-in's draw on it? Scores a demo's checkpoints under
several draws of the `simulated` stand-in, on the same frames and sparse sets.

    python scripts/stand_in_draws.py OUT DEMO_DIR [--draws 0 1 2] [--workers N]

The stand-in's errors (a smooth field and one push per object, training.mono.simulated) are seeded; the demo scores
training seed k's checkpoint under draw k (Demo.mono). Here every MuJoCo test set of DEMO_DIR is scored by every
training seed's checkpoint under each of --draws, into OUT/eval/draw<D>/<test set>/seed<S>; a seed's own draw is
read from DEMO_DIR's evaluation instead. It prints, per test set, the change of GA+SML against GA (mean ± sd over
the training seeds) per held-out scene and draw, then: the headline per draw (each seed's change over the frames,
mean ± sd over seeds); the sd over scenes of the scenes' mean changes against the sd over draws within a scene
(pooled); the scenes' share of the variance; and Spearman's rho between the first draw and each other over the
scenes. OUT resumes: a finished evaluation is kept.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.base.io import claim_output
from visynth.base.parallel import run_jobs
from visynth.base.threads import available_cpus
from visynth.demo.pipeline import change_entry, eval_job, frames_change, scene_changes
from visynth.demo.report import change_text
from visynth.demo.settings import Demo, read_json


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, metavar="OUT", help="folder for the evaluations")
    parser.add_argument("demo", type=Path, metavar="DEMO_DIR", help="a finished `visynth demo --out` run")
    parser.add_argument("--draws", type=int, nargs="+", default=[0, 1, 2], help="stand-in seeds (default 0 1 2)")
    parser.add_argument("--workers", type=int, default=None, help="jobs at once (default: every CPU)")
    args = parser.parse_args(argv)
    demo = Demo.finished(args.demo.expanduser().absolute())
    if demo.config.mono != "simulated":
        raise InputError(f"{demo.out}: its monocular input is {demo.config.mono!r}, not the `simulated` stand-in")
    draws = args.draws
    if len(draws) < 2 or min(draws) < 0 or len(set(draws)) < len(draws):
        raise InputError(f"--draws must be at least two distinct non-negative seeds, got {draws}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    out = args.out.expanduser().absolute()
    claim_output(out, "OUT", is_ours=lambda folder: (folder / "eval").is_dir())
    here = Demo(dataclasses.replace(demo.config, out=out), demo.settings)  # demo_eval records paths inside OUT
    runs = read_json(demo.path("stages", "train.json"), "train stage record")["runs"]
    tests = [t for t in demo.test_sets() if t.dataset == "data"]  # the MuJoCo sets: one stand-in per frame
    recipes = demo.recipes()
    jobs, results = [], {}  # (test, draw) -> each seed's results.json
    for draw in draws:
        for test in tests:
            for run in runs:
                if draw == run["seed"]:  # the demo scored this seed under this draw
                    results.setdefault((test.key, draw), []).append(
                        demo.eval_dir(test.key, run["seed"]) / "results.json"
                    )
                    continue
                folder = out / "eval" / f"draw{draw}" / test.key / f"seed{run['seed']}"
                options = {"dataset": demo.dataset_dir("data"), "sparse": recipes[test.sparse].name, "draw": draw}
                options |= {"checkpoint": demo.path(run["checkpoint"]), "folder": folder, "figures": 0}
                jobs.append((here, options | {"temporal": False, "progress": False}))
                results.setdefault((test.key, draw), []).append(folder / "results.json")
    run_jobs(eval_job, jobs, args.workers or available_cpus(), desc="eval")
    summary = []
    for test in tests:
        per_seed = {d: [read_json(p, "evaluation results")["frames"] for p in results[(test.key, d)]] for d in draws}
        scenes = {d: scene_changes(per_seed[d]) for d in draws}
        names = sorted(scenes[draws[0]])
        print(f"\n{test.key} ({recipes[test.sparse].name}): change per held-out scene, mean ± sd over training seeds\n")
        print("| scene | " + " | ".join(f"draw {d}" for d in draws) + " |")
        print("|---|" + "---|" * len(draws))
        for name in names:
            print(f"| {name} | " + " | ".join(change_text(scenes[d][name]) for d in draws) + " |")
        headline = []
        for d in draws:
            changes = [c for c in map(frames_change, per_seed[d]) if c is not None]
            headline.append(change_text(change_entry(changes)))
        print("| all (over frames) | " + " | ".join(headline) + " |")
        table = np.array([[-100 * scenes[d][n]["irmse_reduction"] for d in draws] for n in names])
        within = float(np.sqrt(np.mean(np.var(table, axis=1, ddof=1))))
        if len(names) < 3:  # no spread over scenes or rank correlation to speak of
            summary.append(f"| {test.key} | {len(names)} | — | {within:.1f} pt | — | — |")
            continue
        between = float(np.std(table.mean(axis=1), ddof=1))
        scene_var = between**2 - within**2 / len(draws)  # what the draws' noise leaves in a scene's mean removed
        rhos = [spearmanr(table[:, 0], table[:, k]) for k in range(1, len(draws))]
        summary.append(
            f"| {test.key} | {len(names)} | {between:.1f} pt | {within:.1f} pt | "
            f"{max(scene_var, 0.0) / (max(scene_var, 0.0) + within**2):.2f} | "
            + ", ".join(f"{r.statistic:+.2f} (p {r.pvalue:.3f})" for r in rhos)
            + " |"
        )
    print("\nThe scene or the draw: sd over scenes of their mean change (over draws), sd over draws within a scene")
    print("(pooled), the scenes' share of the variance (between-scene variance less what the draws leave in a mean,")
    print(f"over the total), and Spearman's rho between draw {draws[0]} and each other draw over the scenes\n")
    print(
        "| test set | scenes | sd over scenes | sd over draws | scenes' share "
        f"| Spearman rho, draw {draws[0]} vs each |"
    )
    print("|---|---|---|---|---|---|")
    print("\n".join(summary))
    return 0


if __name__ == "__main__":
    sys.exit(run_command("scripts/stand_in_draws.py", main))
