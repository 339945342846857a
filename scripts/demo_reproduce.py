"""Does a fresh demo run reproduce a documented one? Issue 28's check: the headline within the reported sd.

    python scripts/demo_reproduce.py /tmp/df8 /tmp/fresh      # DOCUMENTED FRESH: two finished `visynth demo` runs
    python scripts/demo_reproduce.py docs/demo.md /tmp/fresh  # or the figures docs/demo.md documents for its profile

Per test set, from each run's metrics.json: frames scored, GA's iRMSE (the mean over the seeds' stand-in draws; GA
has no training, so a machine that renders the same frames gives it to the digit), and GA+SML's change against GA as
mean ± sd over the training seeds. A set is reproduced when the fresh mean lies within the documented sd of the
documented mean; a set that is degenerate in either run is not judged, and a documented run of one seed
(``--quick``) has no sd to judge by. Documented figures read from docs/demo.md (the block scripts/demo_doc.py wrote
for the fresh run's profile) carry its digits (GA's iRMSE to 0.01, the change and its sd to 0.1 point) and no
per-seed changes, so no Welch test. Exit status 0 when every judged set is reproduced, 1 when one is not or there is
no sd, 2 on bad input (a missing or unreadable metrics.json, two different profiles or test sets).

That test is strict. With 3 seeds to a run, and the sd itself taken from those 3, two runs drawn from one
distribution differ by more than the first run's sd about a third of the time (34 % in a normal simulation), and
pass on four sets together about one time in five. So the table also gives Welch's t-test over the two runs'
seeds: p, the chance of a difference this large if both runs' seeds came from one distribution, and the change
over both runs' seeds pooled (mean ± sd).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
from pathlib import Path

from scipy import stats

from visynth.base.cli import run_command
from visynth.base.errors import InputError
from visynth.demo.settings import read_json


def headline(run: Path) -> dict:
    metrics = read_json(run / "metrics.json", "the demo's metrics.json")
    try:
        return {"profile": metrics["identity"]["profile"], "seeds": metrics["seeds"], "sets": metrics["test_sets"]}
    except (KeyError, TypeError) as error:
        raise InputError(f"{run / 'metrics.json'}: not a finished demo's metrics.json (no {error})") from None


def documented_block(doc: Path, profile: str) -> dict:
    """The headline docs/demo.md documents for the profile, read by scripts/demo_doc.py (which writes the block;
    scripts/ is not a package)."""
    spec = importlib.util.spec_from_file_location("demo_doc", Path(__file__).with_name("demo_doc.py"))
    demo_doc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo_doc)
    return demo_doc.read_block(profile, doc)


def compare(documented: dict, fresh: dict) -> tuple[list[str], bool]:
    """The table's lines and whether every judged set is reproduced."""
    lines = [
        "| test set | frames scored | GA iRMSE documented / fresh | change documented | change fresh | difference "
        "| within sd | Welch p | pooled |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    reproduced = True
    for key, old in documented["sets"].items():
        new = fresh["sets"][key]
        ga = [entry["methods"]["GA only"]["means"]["irmse"] for entry in (old, new)]
        frames = f"{old['frames_scored']} / {new['frames_scored']} of {old['frames_total']}"
        ga_cell = f"{ga[0]:.2f} / {ga[1]:.2f}" + (" (same)" if f"{ga[0]:.2f}" == f"{ga[1]:.2f}" else "")
        if old.get("degenerate") or new.get("degenerate"):
            lines.append(f"| {key} | {frames} | {ga_cell} | degenerate | degenerate | — | not judged | — | — |")
            continue
        seeds = [[-100 * run["irmse_reduction"] for run in entry["seeds"]] for entry in (old, new)]
        mean = [-100 * entry["irmse_reduction"] for entry in (old, new)]
        # The demo's own sd over its seeds (metrics.json); none with one seed.
        stored = [entry.get("irmse_reduction_sd") for entry in (old, new)]
        sd = [None if value is None else 100 * value for value in stored]
        change = [f"{m:+.1f} % (1 seed)" if d is None else f"{m:+.1f} ± {d:.1f} %" for m, d in zip(mean, sd)]
        if sd[0] is not None:
            within = abs(mean[1] - mean[0]) <= sd[0]
            within_cell = "yes" if within else "no"
        else:  # one documented seed: no sd to judge against
            within, within_cell = False, "no sd"
        reproduced &= within
        welch = stats.ttest_ind(*seeds, equal_var=False).pvalue if min(map(len, seeds)) >= 2 else None
        pooled = seeds[0] + seeds[1] if seeds[0] else []  # docs/demo.md gives no per-seed changes
        lines.append(
            f"| {key} | {frames} | {ga_cell} | {change[0]} | {change[1]} | {mean[1] - mean[0]:+.2f} pt "
            f"| {within_cell} | {'—' if welch is None else f'{welch:.2f}'} "
            + (
                f"| {statistics.mean(pooled):+.1f} ± {statistics.stdev(pooled):.1f} % ({len(pooled)} seeds) |"
                if pooled
                else "| — |"
            )
        )
    return lines, reproduced


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "documented", type=Path, help="the documented run's folder (its metrics.json), or docs/demo.md (its figures)"
    )
    parser.add_argument("fresh", type=Path, help="the fresh run's folder")
    args = parser.parse_args(argv)
    fresh = headline(args.fresh)
    if args.documented.suffix == ".md":
        documented = documented_block(args.documented, fresh["profile"])
    else:
        documented = headline(args.documented)
    if documented["profile"] != fresh["profile"]:
        raise InputError(
            f"{args.fresh}: the {fresh['profile']!r} profile; the documented run is {documented['profile']!r}"
        )
    if set(documented["sets"]) != set(fresh["sets"]):
        raise InputError(
            f"{args.fresh}: test sets {sorted(fresh['sets'])}; the documented run has {sorted(documented['sets'])}"
        )
    lines, reproduced = compare(documented, fresh)
    print(f"{args.documented} (seeds {documented['seeds']}) against {args.fresh} (seeds {fresh['seeds']}):\n")
    print("\n".join(lines))
    if len(documented["seeds"]) < 2:
        print(f"\nnot judged: {args.documented} has one training seed, so no sd to judge by")
    elif reproduced:
        print("\nreproduced: every judged set's fresh mean change lies within the documented sd")
    else:
        print("\nNOT reproduced: a judged set's fresh mean change lies outside the documented sd")
    return 0 if reproduced else 1


if __name__ == "__main__":
    sys.exit(run_command("scripts/demo_reproduce.py", main))
