"""Does a training setting move the demo's headline? Retrains a finished demo's SML with changed settings and scores
it as the demo does, beside the demo's own checkpoints on the same frames.

    python scripts/demo_retrain.py OUT DEMO_DIR --set KEY=VALUE [--set ...] [--draws D ...] [--seeds S ...]
        [--workers N]

KEY is a dotted key of the demo's train config (DEMO_DIR/configs/train.yaml) and VALUE is YAML:
`--set data.mono_draws=4`, `--set trainer.max_steps=300`. Every training seed of the demo trains again with the
changes, under OUT/train/seed<S>, the way the demo's train stage does: one cache, the seeds side by side. The cache
is OUT/train_cache's; where the changes leave it as it was, the run's own is linked there. Then every test set is
scored by both the demo's checkpoints and the new ones, with the demo's own evaluation (eval_job): seed k under the
stand-in's draw k, as the demo scores, or under each of --draws. A pair the demo scored itself is read from
DEMO_DIR. It prints per test set each checkpoint set's change of GA+SML against GA (each (seed, draw) pair's change
over its frames; mean ± sd over the pairs) and the paired difference, new minus demo (mean ± s.e. over the pairs
both have). --seeds trains other seeds than the demo's, on the demo's data: a seed the demo did not train has no
demo checkpoint, so it adds to the retrained column only. With a setting the demo already has, that measures the
spread of the training seed alone. Under several --draws a second table gives each retrained seed's change under
every draw and its mean over them. OUT resumes: a finished training or evaluation is kept.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import yaml

from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.base.io import atomic_write, claim_output
from visynth.base.parallel import run_jobs
from visynth.base.threads import available_cpus
from visynth.demo.pipeline import change_entry, eval_job, frames_change, train_job
from visynth.demo.report import change_text
from visynth.demo.settings import Demo, read_json
from visynth.training.cache import cache_path
from visynth.training.cli import quiet_lightning
from visynth.training.trainer import load_config, run_training


def apply_settings(mapping: dict, settings: list[str]) -> dict:
    """The train config ``mapping`` with each ``KEY=VALUE`` set (dotted KEY into nested mappings, VALUE as YAML);
    a key must name an existing section path, so a misspelt one is an error, not a silent new setting."""
    out = json.loads(json.dumps(mapping))
    for item in settings:
        key, sep, text = item.partition("=")
        parts = key.split(".")
        if not sep or not all(parts):
            raise InputError(f"--set {item!r}: expected KEY=VALUE with a dotted KEY, e.g. data.mono_draws=4")
        node = out
        for k, part in enumerate(parts[:-1]):
            if not isinstance(node.get(part), dict):
                raise InputError(f"--set {item!r}: the train config has no section {'.'.join(parts[: k + 1])!r}")
            node = node[part]
        try:
            node[parts[-1]] = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise InputError(f"--set {item!r}: VALUE is not YAML ({error})") from None
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, metavar="OUT", help="folder for the trainings and evaluations")
    parser.add_argument("demo", type=Path, metavar="DEMO_DIR", help="a finished `visynth demo --out` run")
    parser.add_argument("--set", dest="settings", action="append", required=True, metavar="KEY=VALUE")
    parser.add_argument("--draws", type=int, nargs="+", default=None, help="stand-in draws for every seed")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="training seeds (default: the demo's)")
    parser.add_argument("--workers", type=int, default=None, help="jobs at once (default: every CPU)")
    args = parser.parse_args(argv)
    demo = Demo.finished(args.demo.expanduser().absolute())
    for flag, values in (("--draws", args.draws), ("--seeds", args.seeds)):
        if values is not None and (min(values) < 0 or len(set(values)) < len(values)):
            raise InputError(f"{flag} must be distinct non-negative seeds, got {values}")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1, got {args.workers}")
    mapping = apply_settings(yaml.safe_load(demo.config_file("train").read_text()), args.settings)
    out = args.out.expanduser().absolute()
    claim_output(out, "OUT", is_ours=lambda folder: (folder / "configs" / "train.yaml").is_file())
    here = Demo(dataclasses.replace(demo.config, out=out), demo.settings)  # paths inside OUT
    mapping["data"]["cache_dir"] = str(here.path("train_cache"))
    mapping["trainer"]["out_dir"] = str(here.path("train"))
    path = here.config_file("train")
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, yaml.safe_dump(mapping, sort_keys=False))
    config = load_config(path)
    # Settings that leave the cache as it was (the steps, the optimiser) reuse the run's own, linked, not copied.
    data_config = dataclasses.replace(config, data_seed=demo.config.seed)
    name = cache_path(config.data.cache_dir, data_config.precompute_spec()).name
    theirs, mine = demo.path("train_cache", name), here.path("train_cache", name)
    if theirs.is_file() and not mine.exists():
        mine.parent.mkdir(parents=True, exist_ok=True)
        os.link(theirs, mine)
    run_training(dataclasses.replace(config, data_seed=demo.config.seed), precompute_only=True, progress=False)
    runs = read_json(demo.path("stages", "train.json"), "train stage record")["runs"]
    theirs = {run["seed"]: demo.path(run["checkpoint"]) for run in runs}
    seeds = args.seeds if args.seeds is not None else list(theirs)
    done = {}
    for seed in seeds:  # a finished training keeps its checkpoint (a cut-short one trains again, as in the demo)
        kept = sorted(here.path("train", f"seed{seed}", "checkpoints").glob("*.ckpt"))
        if kept and (here.path("train", f"seed{seed}") / "done").is_file():
            done[seed] = kept[-1]
    jobs = [(config, seed, demo.config.seed, here.path("train", f"seed{seed}"), False) for seed in seeds]
    jobs = [job for job in jobs if job[1] not in done]
    for job in jobs:
        shutil.rmtree(job[3], ignore_errors=True)
    for result in run_jobs(
        train_job, jobs, args.workers or demo.train_processes(), desc="train", setup=quiet_lightning
    ):
        (here.path("train", f"seed{result['seed']}") / "done").write_text("")
        done[result["seed"]] = result["checkpoint"]

    recipes = demo.recipes()
    pairs = [(seed, d) for seed in seeds for d in (args.draws if args.draws is not None else [seed])]
    eval_jobs, results = [], {}  # (test, which) -> {(seed, draw): results.json}
    for test in demo.test_sets():
        for seed, draw in pairs:
            for which, checkpoint in (("demo", theirs.get(seed)), ("new", done[seed])):
                if checkpoint is None:  # a seed the demo did not train
                    continue
                own = demo.eval_dir(test.key, seed) / "results.json"
                if which == "demo" and draw == seed and own.is_file():  # the demo scored this pair itself
                    results.setdefault((test.key, which), {})[seed, draw] = own
                    continue
                folder = out / "eval" / which / test.key / f"seed{seed}_draw{draw}"
                options = {"dataset": demo.dataset_dir(test.dataset), "sparse": recipes[test.sparse].name}
                options |= {"checkpoint": checkpoint, "folder": folder, "figures": 0, "draw": draw}
                if not (folder / "results.json").is_file():
                    eval_jobs.append((here, options | {"temporal": False, "progress": False}))
                results.setdefault((test.key, which), {})[seed, draw] = folder / "results.json"
    run_jobs(eval_job, eval_jobs, args.workers or available_cpus(), desc="eval")

    print(f"\n{demo.out} retrained with {', '.join(args.settings)}; (seed, draw) pairs {pairs}\n")
    per_pair = {}  # test set -> the retrained checkpoints' change per (seed, draw)
    print("| test set | sparse | demo | retrained | paired difference (new - demo) |")
    print("|---|---|---|---|---|")
    for test in demo.test_sets():
        changes = {}  # which -> {(seed, draw): change}
        for which in ("demo", "new"):
            changes[which] = {
                pair: frames_change(read_json(path, "evaluation results")["frames"])
                for pair, path in results.get((test.key, which), {}).items()
            }
        both = [pair for pair in changes["new"] if pair in changes["demo"]]
        # frames_change is a reduction (positive: better), the difference a change in points (negative: better)
        diff = np.array([changes["new"][p] - changes["demo"][p] for p in both]) * -100
        se = diff.std(ddof=1) / np.sqrt(diff.size) if diff.size > 1 else float("nan")
        demo_text = change_text(change_entry(list(changes["demo"].values()))) if changes["demo"] else "–"
        paired = f"{diff.mean():+.1f} ± {se:.1f} pt" if both else "– (no pair in common)"
        print(
            f"| {test.key} | {recipes[test.sparse].name} | {demo_text} | "
            f"{change_text(change_entry(list(changes['new'].values())))} | {paired} |"
        )
        per_pair[test.key] = changes["new"]
    if args.draws is not None and len(args.draws) > 1:  # each retrained seed under every draw: the seed's spread
        print("\nretrained, per seed and draw\n")
        print(f"| test set | seed | {' | '.join(f'draw {d}' for d in args.draws)} | mean |")
        print(f"|---|---|{'---|' * (len(args.draws) + 1)}")
        for key, changes in per_pair.items():
            for seed in seeds:
                row = [-100 * changes[seed, d] for d in args.draws]
                print(f"| {key} | {seed} | {' | '.join(f'{c:+.1f} %' for c in row)} | {np.mean(row):+.1f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("scripts/demo_retrain.py", main))
