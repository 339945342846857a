"""Print the table of scripts/sml_learned_mono.sh: per monocular input (the demo's stand-in, the learned network) and
held-out sparse set, GA's iRMSE, GA x the scaffolding alone, and GA+SML over three seeds (mean +- sd of the change
against GA), with the points' hull coverage; then each seed's row as scripts/sml_levers_table.py prints it."""

import csv
import statistics
import sys
from pathlib import Path

from sml_levers_table import DEMO_TEST_SETS, row

SETS = ("vins_150_gt", "xivo_150_vio", "vins_150_vio")  # the order of the table


def scored(folder: Path) -> list[dict[str, str]]:
    """The rows of frames.csv that both methods scored."""
    with open(folder / "frames.csv", newline="") as f:
        return [r for r in csv.DictReader(f) if r["ga_irmse"] and r["sml_irmse"]]


def change(folder: Path) -> tuple[float, float]:
    """GA's mean iRMSE and GA+SML's change against it [%] over the frames both scored."""
    frames = scored(folder)
    ga = statistics.mean(float(r["ga_irmse"]) for r in frames)
    return ga, 100 * (statistics.mean(float(r["sml_irmse"]) for r in frames) / ga - 1)


def scaffold_only(path: Path) -> dict[str, str]:
    """sparse set -> the change column of scripts/scaffold_only.py's table."""
    rows = [line.split("|")[1:-1] for line in path.read_text().splitlines() if line.startswith("| ") and "%" in line]
    return {cells[0].strip(): cells[6].strip() for cells in rows}


def main(demo: Path, out: Path) -> None:
    folders = {
        "stand-in": lambda sp: [demo / "eval" / DEMO_TEST_SETS[sp] / f"seed{s}" for s in range(3)],
        "network": lambda sp: [out / f"sml_s{s}" / f"eval_{sp}" for s in range(3)],
    }
    print("| monocular input | test set | GA iRMSE [1/km] | GA x scaffolding | GA+SML (3 seeds) | coverage |")
    print("|---|---|---|---|---|---|")
    for name, seeds in folders.items():
        alone = scaffold_only(out / f"scaffold_only_{name}.md")
        for sp in SETS:
            ga, _ = change(seeds(sp)[0])
            changes = [change(f)[1] for f in seeds(sp)]
            coverage = statistics.median(float(r["coverage"]) for r in scored(seeds(sp)[0]))
            print(
                f"| {name} | {sp} | {ga:.2f} | {alone[sp]} | "
                f"{statistics.mean(changes):+.1f} ± {statistics.stdev(changes):.1f} % | {coverage:.2f} |"
            )
    print()
    print("| seed | test set | GA iRMSE [1/km] | GA+SML | change | frames better | coverage | Clark-Evans |")
    print("|---|---|---|---|---|---|---|---|")
    for name, seeds in folders.items():
        for sp in SETS:
            for s, folder in enumerate(seeds(sp)):
                print(row(f"{name}, seed {s}", sp, folder))


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
