"""`visynth demo` stage by stage: wall and CPU seconds, each stage's share of the total, beside the budget it must
beat (full: 20 minutes, --quick: 5 minutes, on 2 CPU cores), so the slowest stage is visible.

    .venv/bin/python bench/demo.py [--quick] [--out DIR]       # runs the demo into DIR (default: a new temp folder)
    .venv/bin/python bench/demo.py --read DIR                   # the figures of a finished run (DIR/stages/times.json)

The CPU column is this process and its finished workers; on a machine shared with other jobs the wall time is
longer than on a quiet one, while the CPU time is roughly what a quiet machine would spend.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from visynth.base.cli import run_command

BUDGET_S = {"full": 20 * 60, "quick": 5 * 60, "tiny": 5 * 60}


def table(times: dict[str, dict], profile: str) -> str:
    total_wall = sum(t["wall_s"] for t in times.values())
    total_cpu = sum(t["cpu_s"] for t in times.values())
    lines = [f"{'stage':<8}{'wall [s]':>10}{'CPU [s]':>10}{'share':>8}"]
    for stage, t in times.items():
        lines.append(f"{stage:<8}{t['wall_s']:>10.1f}{t['cpu_s']:>10.1f}{100 * t['wall_s'] / total_wall:>7.1f}%")
    slowest = max(times, key=lambda s: times[s]["wall_s"])
    budget = BUDGET_S[profile]
    lines += [
        f"{'total':<8}{total_wall:>10.1f}{total_cpu:>10.1f}{100.0:>7.1f}%",
        f"budget ({profile}, 2 CPU cores): {budget} s; "
        f"total wall {total_wall:.0f} s = {100 * total_wall / budget:.0f} % "
        f"of it (CPU {total_cpu:.0f} s = {100 * total_cpu / (2 * budget):.0f} % of 2 cores x budget); "
        f"slowest stage: {slowest}",
        f"load average now: {', '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores",
    ]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--read", type=Path, default=None, help="print the figures of a finished run")
    args = parser.parse_args()
    if args.read is not None:
        root = args.read
    else:
        from visynth.demo.pipeline import run_demo
        from visynth.demo.settings import DemoConfig

        root = args.out or Path(tempfile.mkdtemp(prefix="visynth-demo-bench-")) / "demo"
        result = run_demo(DemoConfig(out=root, profile="quick" if args.quick else "full"), progress=False)
        print(result.summary_line())
    identity = json.loads((root / "demo.json").read_text())["identity"]
    from visynth.demo.pipeline import STAGES

    recorded = json.loads((root / "stages" / "times.json").read_text())  # stored in name order
    times = {stage: recorded[stage] for stage in STAGES if stage in recorded}
    print(table(times, identity["profile"]))
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/demo.py", main))
