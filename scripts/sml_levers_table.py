"""Print the table of scripts/sml_levers.sh: per lever and test set, GA and GA+SML iRMSE, the change, the frames the
SML improves and the test points' hull coverage and Clark-Evans (medians over frames), from each run's files."""

import csv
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


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
