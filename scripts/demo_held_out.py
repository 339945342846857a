"""More held-out scenes for finished demo runs: how far the headline's few test scenes stand from many.

    python scripts/demo_held_out.py OUT DEMO_DIR [DEMO_DIR ...] [--scenes 9]

The full demo holds out 3 scenes, and they differ from each other by more than the training seeds do (metrics.json's
``scenes``). This builds ``--scenes`` new scenes with the first demo's data config, as a family entry of their own
(``<name>_held_out``: other scene seeds, so no demo trained on them; every one is held out), stores the demo's
sparse sets on them and scores every demo's checkpoints there, as the demo scores its own test split (`visynth eval`
through demo.evaluate, seed k under stand-in draw k, without the temporal metrics). Per demo and MuJoCo test set it
prints the change of GA+SML against GA on the demo's own held-out scenes, on the new ones and on all of them: each
seed's change over the frames, then the mean ± sd over the seeds, as the demo's headline. Beside them: the sd of the
per-scene changes over all the scenes, and its standard error (sd / sqrt(scenes)); with several demos, each one's
change minus the first's on the new scenes, paired by scene (mean ± standard error); and per run and set, Spearman's
correlation of the per-scene change with the points' hull coverage, plotted in OUT/scenes.png. Demos given together
must share the data config apart from the scene count and the splits, and the sparse recipes and the monocular
input, so that one new set scores them all. OUT resumes: a finished build, sparse set or evaluation is kept.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import yaml
from scipy.stats import spearmanr

from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.base.io import atomic_write, claim_output
from visynth.base.parallel import run_jobs
from visynth.base.threads import available_cpus
from visynth.demo.pipeline import change_entry, eval_job, frames_change, scene_changes, sparsify_job
from visynth.demo.report import change_text, save_png
from visynth.demo.settings import Demo, read_json
from visynth.sim.dataset.build import build
from visynth.sim.dataset.config import load_config
from visynth.sim.dataset.manifest import load_manifest


def _comparable(demo: Demo) -> dict:
    """What must match between demos scored on one new set: all but the scene count and the splits."""
    data = dict(demo.settings["data"])
    data.pop("splits", None)
    data["families"] = [{k: v for k, v in f.items() if k != "scenes"} for f in data.get("families", [])]
    return {"data": data, "sparse": demo.settings["sparse"], "mono": demo.mono()}


def held_out_config(demo: Demo, scenes: int) -> dict:
    """The demo's data config with one family entry of ``scenes`` new scenes, every one held out."""
    config = yaml.safe_load(demo.config_file("data").read_text())
    family = dict(config["families"][0])
    family["name"] = f"{family.get('name') or family['family']}_held_out"
    family["scenes"] = scenes
    config["families"], config["splits"] = [family], {"test": 1.0}
    return config


def _covered(entry: dict) -> list[dict]:
    """A run's held-out scenes (for one test set) whose points' hull coverage is known."""
    return [s for s in entry["scenes"].values() if s.get("coverage") is not None]


def coverage_figure(demos, tests, table):
    """One panel per test set: each held-out scene's change against its points' hull coverage, a colour per run."""
    matplotlib.use("Agg")
    fig, axes = plt.subplots(1, len(tests), figsize=(4.2 * len(tests), 3.4), squeeze=False)
    for ax, test in zip(axes[0], tests):
        for k, demo in enumerate(demos):
            scenes = _covered(table[(k, test.key)])
            changes = [-100 * s["irmse_reduction"] for s in scenes]
            ax.scatter([s["coverage"] for s in scenes], changes, s=18, label=demo.out.name)
        ax.axhline(0.0, color="grey", lw=0.5)
        ax.set(title=test.key.replace("_", " "), xlabel="hull coverage (median over frames)", xlim=(0, 1))
    axes[0][0].set_ylabel("GA+SML against GA, iRMSE change [%]")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, metavar="OUT", help="folder for the new scenes and their evaluations")
    parser.add_argument("demos", type=Path, nargs="+", metavar="DEMO_DIR", help="finished `visynth demo --out` runs")
    parser.add_argument("--scenes", type=int, default=9, help="new held-out scenes (default 9)")
    parser.add_argument("--workers", type=int, default=None, help="jobs at once (default: every CPU)")
    args = parser.parse_args(argv)
    if args.scenes < 1:
        raise InputError(f"--scenes must be at least 1, got {args.scenes}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    workers = args.workers or available_cpus()
    demos = [Demo.finished(d.expanduser().absolute()) for d in args.demos]
    for demo in demos[1:]:
        if _comparable(demo) != _comparable(demos[0]):
            raise InputError(
                f"{demo.out}: its data config, sparse recipes or monocular input differ from {demos[0].out}'s "
                "(beyond the scene count and splits); score it on a set of its own"
            )
    out = args.out.expanduser().absolute()
    config_path = out / "data.yaml"
    config_text = yaml.safe_dump(held_out_config(demos[0], args.scenes), sort_keys=False)
    claim_output(out, "OUT", is_ours=lambda folder: (folder / "data.yaml").is_file())
    if config_path.is_file() and config_path.read_text() != config_text:
        raise InputError(f"{out}: holds held-out scenes of another config ({config_path}); choose another OUT")
    atomic_write(config_path, config_text)
    data = out / "data"
    summary = build(load_config(config_path), data, workers=workers)
    if summary.failed:
        raise InputError(f"{data}: {summary.failed} sequence(s) failed to build; run again to retry them")
    manifest = load_manifest(data)
    sequences = [r.path(data) for r in manifest.sequences if r.status == "complete"]
    tests = [t for t in demos[0].test_sets() if t.dataset == "data"]  # the MuJoCo sets (Cycles has its own scenes)
    recipes = demos[0].recipes()
    run_jobs(
        sparsify_job,
        [(s, recipes[key]) for key in {t.sparse for t in tests} for s in sequences],
        workers,
        desc="sparse",
    )
    jobs, where = [], []
    for k, demo in enumerate(demos):
        runs = read_json(demo.path("stages", "train.json"), "train stage record")["runs"]
        here = Demo(dataclasses.replace(demo.config, out=out), demo.settings)  # demo_eval records paths inside OUT
        for test in tests:
            for run in runs:
                folder = out / "eval" / f"demo{k}" / test.key / f"seed{run['seed']}"
                options = {
                    "dataset": data,
                    "sparse": recipes[test.sparse].name,
                    "checkpoint": demo.path(run["checkpoint"]),
                    "folder": folder,
                    "figures": 0,
                    "draw": run["seed"],  # as the demo scores it (Demo.mono)
                    "temporal": False,
                    "progress": False,
                }
                jobs.append((here, options))
                where.append((k, test, run["seed"], folder))
    run_jobs(eval_job, jobs, workers, desc="eval")

    print(
        "| demo | train scenes | test set | its held-out scenes | new held-out scenes | all | sd over scenes | s.e. |"
    )
    print("|---|---|---|---|---|---|---|---|")
    table = {}
    for k, demo in enumerate(demos):
        train = len(load_manifest(demo.dataset_dir("data")).splits.get("train", []))
        for test in tests:
            own, new = [], []
            for kk, t, seed, folder in where:
                if kk == k and t.key == test.key:
                    own.append(
                        read_json(demo.eval_dir(test.key, seed) / "results.json", "evaluation results")["frames"]
                    )
                    new.append(read_json(folder / "results.json", "evaluation results")["frames"])
            new_scenes = scene_changes(new)
            scenes = {**scene_changes(own), **new_scenes}
            per_scene = [s["irmse_reduction"] for s in scenes.values()]
            cells = []
            for frames in (own, new, [a + b for a, b in zip(own, new)]):
                changes = [c for c in map(frames_change, frames) if c is not None]
                count = len({f["name"].split("/")[1] for f in frames[0] if f.get("scored")})
                cells.append(f"{change_text(change_entry(changes))} ({count})" if changes else "—")
            sd = float(np.std(per_scene, ddof=1)) if len(per_scene) > 1 else float("nan")
            table[(k, test.key)] = {"scenes": scenes, "new": new_scenes}
            print(
                f"| {demo.out} | {train} | {test.key} | "
                + " | ".join(cells)
                + f" | {100 * sd:.1f} pt | {100 * sd / np.sqrt(len(per_scene)):.1f} pt |"
            )
    if len(demos) > 1:  # the same new scenes under every run: a paired comparison, far tighter than the columns
        print(f"\nOn the {args.scenes} new scenes, paired by scene: each run's change minus {demos[0].out}'s")
        print("\n| demo | test set | difference (mean ± s.e. over scenes) | scenes where it gains more |")
        print("|---|---|---|---|")
        for k, demo in enumerate(demos[1:], start=1):
            for test in tests:
                first, this = table[(0, test.key)]["new"], table[(k, test.key)]["new"]
                common = sorted(set(first) & set(this))
                d = [-100 * (this[s]["irmse_reduction"] - first[s]["irmse_reduction"]) for s in common]
                se = float(np.std(d, ddof=1)) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
                gains_more = sum(x < 0 for x in d)
                print(f"| {demo.out} | {test.key} | {np.mean(d):+.1f} ± {se:.1f} pt | {gains_more} of {len(d)} |")
    print("\nPer-scene change against the points' hull coverage (Spearman's rank correlation over each run's scenes;")
    print("negative: the wider the points spread over the image, the more the SML gains)\n")
    print("| demo | test set | scenes | coverage (median over scenes) | Spearman rho | p |")
    print("|---|---|---|---|---|---|")
    for k, demo in enumerate(demos):
        for test in tests:
            scenes = _covered(table[(k, test.key)])
            if len(scenes) < 3:  # no rank correlation to speak of
                print(f"| {demo.out} | {test.key} | {len(scenes)} | — | — | — |")
                continue
            rho, p = spearmanr([s["coverage"] for s in scenes], [-s["irmse_reduction"] for s in scenes])
            coverage = np.median([s["coverage"] for s in scenes])
            print(f"| {demo.out} | {test.key} | {len(scenes)} | {coverage:.2f} | {rho:+.2f} | {p:.3f} |")
    figure = save_png(coverage_figure(demos, tests, table), out / "scenes.png")
    for entry in table.values():
        entry.pop("new")
    atomic_write(out / "scenes.json", json.dumps({f"demo{k} {key}": v for (k, key), v in table.items()}, indent=1))
    print(f"\nPer-scene changes (mean over seeds) in {out / 'scenes.json'}, plotted in {figure};")
    print(f"the new scenes' config: {config_path}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("scripts/demo_held_out.py", main))
