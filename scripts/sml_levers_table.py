"""Print the table of scripts/sml_levers.sh: per lever and test set, GA and GA+SML iRMSE, the change, the frames the
SML improves and the test points' hull coverage and Clark-Evans (medians over frames), from each run's files.

    python scripts/sml_levers_table.py DEMO_DIR LEVERS_DIR
    python scripts/sml_levers_table.py --steps DEMO_DIR STEPS_DIR   # STEPS_DIR/s<steps>_seed<k>/{train,eval_<set>}

``--steps``: the demo's SML trained longer (docs/results/2026-12-24-xivo-cap.md), beside the demo's own seeds at
300 steps, then each run's training loss per epoch (its CSV log's ``train/loss_epoch``).
"""

import csv
import re
import statistics
import sys
from pathlib import Path

# The demo's held-out sparse sets and the folders its eval stage writes them to (DEMO_DIR/eval/<folder>/seed<k>).
DEMO_TEST_SETS = {"vins_150_gt": "training_condition", "vins_150_vio": "vio_shift", "xivo_150_vio": "sparsity_shift"}


def row(label: str, test: str, folder: Path) -> str:
    with open(folder / "frames.csv", newline="") as f:
        frames = [r for r in csv.DictReader(f) if r["ga_irmse"] and r["sml_irmse"]]
    ga = [float(r["ga_irmse"]) for r in frames]
    sml = [float(r["sml_irmse"]) for r in frames]
    better = sum(s < g for g, s in zip(ga, sml))
    coverage = statistics.median(float(r["coverage"]) for r in frames)
    clark_evans = statistics.median(float(r["clark_evans"]) for r in frames if r["clark_evans"])
    change = 100 * (statistics.mean(sml) / statistics.mean(ga) - 1)
    return (
        f"| {label} | {test} | {statistics.mean(ga):.2f} | {statistics.mean(sml):.2f} | "
        f"{change:+.1f} % | {better} of {len(frames)} | {coverage:.2f} | {clark_evans:.2f} |"
    )


def main(demo: Path, out: Path) -> None:
    print("| lever | test set | GA iRMSE [1/km] | GA+SML | change | frames better | coverage | Clark-Evans |")
    print("|---|---|---|---|---|---|---|---|")
    for test, key in DEMO_TEST_SETS.items():
        print(row("the demo's seed 0 (mix, 300 steps)", test, demo / "eval" / key / "seed0"))
    for lever in ("xivo_only", "steps_1200", "no_push", "alive170"):
        for folder in sorted(p for p in (out / lever).glob("eval_*") if p.is_dir()):
            print(row(lever, folder.name.removeprefix("eval_"), folder))


def steps_table(demo: Path, runs: Path) -> None:
    found = sorted(
        (int(m[1]), int(m[2]), p) for p in runs.iterdir() if (m := re.fullmatch(r"s(\d+)_seed(\d+)", p.name))
    )
    seeds = sorted({seed for _, seed, _ in found})
    print("| run | test set | GA iRMSE [1/km] | GA+SML | change | frames better | coverage | Clark-Evans |")
    print("|---|---|---|---|---|---|---|---|")
    for test, key in DEMO_TEST_SETS.items():
        for seed in seeds:
            for steps, _, folder in sorted((r for r in found if r[1] == seed), reverse=True):
                print(row(f"{steps} steps, seed {seed}", test, folder / f"eval_{test}"))
            print(row(f"300 steps, seed {seed} (the demo)", test, demo / "eval" / key / f"seed{seed}"))
    print("\ntraining loss per epoch (train/loss_epoch):")
    logs = [(f"{steps} steps, seed {seed}", folder / "train") for steps, seed, folder in found]
    logs += [(f"300 steps, seed {seed} (the demo)", demo / "train" / f"seed{seed}") for seed in seeds]
    for label, train in logs:
        with open(next(train.glob("csv/**/metrics.csv")), newline="") as f:
            losses = [float(r["train/loss_epoch"]) for r in csv.DictReader(f) if r["train/loss_epoch"]]
        print(f"{label}: " + ", ".join(f"{v:.3f}" for v in losses))


if __name__ == "__main__":
    if sys.argv[1] == "--steps":
        steps_table(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        main(Path(sys.argv[1]), Path(sys.argv[2]))
