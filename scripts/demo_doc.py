"""docs/demo.md's measured figures, from a demo run (never typed by hand).

    python scripts/demo_doc.py --quick --out /tmp/demo_quick    # run `visynth demo --quick`, then write the figures
    python scripts/demo_doc.py --read /tmp/demo_quick           # write them from a finished run

It rewrites the block between ``<!-- demo-figures:PROFILE -->`` and ``<!-- /demo-figures:PROFILE -->`` in
docs/demo.md (added at the end of the file the first time): the command, the machine's load average before and after
(when it ran the demo), the stages' wall and CPU seconds from DIR/stages/times.json, and per test set the frames
scored, GA's iRMSE and own iAbsRel, GA+SML's iRMSE (each the mean over the training seeds, each seed under its own
stand-in draw) and the change's mean and sd, all from DIR/metrics.json. ``read_block`` reads a block back
(scripts/demo_reproduce.py judges a fresh run against the documented figures with it).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from visynth.base.errors import InputError
from visynth.demo.report import change_text, scenes_text

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "demo.md"


def load_average() -> str:
    return ", ".join(f"{v:.1f}" for v in os.getloadavg())


def figures_block(out: Path, command: str, load: tuple[str, str] | None) -> tuple[str, str]:
    metrics = json.loads((out / "metrics.json").read_text())
    times = json.loads((out / "stages" / "times.json").read_text())
    profile = metrics["identity"]["profile"]
    seeds = metrics.get("seeds", [])
    wall = sum(t["wall_s"] for t in times.values())
    cpu = sum(t["cpu_s"] for t in times.values())
    lines = [
        f"`{command}`"
        + (f" (load average {load[0]} before, {load[1]} after; 1, 5 and 15 minutes)" if load else "")
        + f": {wall:.0f} s wall over the stages, {cpu:.0f} CPU s; "
        + ", ".join(f"`{k}` {v['wall_s']:.0f} s" for k, v in times.items())
        + ". GA+SML against GA on held-out scenes, "
        + (f"{len(seeds)} training seeds {seeds} (mean ± sd):" if len(seeds) != 1 else f"one training seed {seeds}:"),
        "",
        "| test set | sparse set | frames scored | GA iRMSE [1/km] | GA+SML iRMSE (mean) | change | s.e. over scenes "
        "| GA iAbsRel | change per held-out scene |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, entry in metrics["test_sets"].items():
        ga = entry["methods"].get("GA only", {}).get("means", {}).get("irmse")
        smls = [
            run["methods"]["GA+SML"]["means"]["irmse"]
            for run in entry["seeds"]
            if run["methods"].get("GA+SML", {}).get("means", {}).get("irmse") is not None
        ]
        if entry.get("degenerate"):
            change = f"degenerate: {entry['degenerate']}"
        else:
            change = change_text(entry) if "irmse_reduction" in entry else "—"
        iabsrel, scene_se = entry.get("ga_iabsrel"), entry.get("irmse_reduction_scene_se")
        lines.append(
            f"| {key.replace('_', ' ')} | `{entry['sparse']}` | {entry['frames_scored']} of {entry['frames_total']} "
            f"| {'—' if ga is None else f'{ga:.2f}'} | {f'{sum(smls) / len(smls):.2f}' if smls else '—'} "
            f"| {change} | {'—' if scene_se is None or entry.get('degenerate') else f'± {100 * scene_se:.1f} pt'} "
            f"| {'—' if iabsrel is None else f'{iabsrel:.3f}'} | {scenes_text(entry) or '—'} |"
        )
    lines += ["", f"Written by `python scripts/demo_doc.py --read {out}` from `{out}/metrics.json`."]
    return profile, "\n".join(lines)


def write_block(profile: str, body: str, doc: Path = DOC) -> None:
    start, end = f"<!-- demo-figures:{profile} -->", f"<!-- /demo-figures:{profile} -->"
    text = doc.read_text()
    block = f"{start}\n{body}\n{end}"
    if start in text:
        text = re.sub(re.escape(start) + r".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    else:
        text = text.rstrip() + f"\n\n### Measured by scripts/demo_doc.py: the `{profile}` profile\n\n{block}\n"
    tmp = doc.with_name(f".{doc.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, doc)


# A table row as figures_block writes it: test set, sparse set, frames, GA iRMSE, GA+SML iRMSE, change, and the rest.
_ROW = re.compile(
    r"^\| (?P<title>[a-z ]+) \| `[^`]+` \| (?P<scored>\d+) of (?P<total>\d+) \| (?P<ga>[-\d.]+|—) \| [^|]+ "
    r"\| (?P<change>[^|]+) \|"
)
_CHANGE = re.compile(r"^(?P<mean>[-+]\d+\.\d) (± (?P<sd>\d+\.\d) )?%$")


def read_block(profile: str, doc: Path = DOC) -> dict:
    """The documented headline from a profile's block, in metrics.json's shape (``profile``, ``seeds``, and per test
    set the frames, GA's iRMSE and the change's mean and sd, to the digits the block gives; no per-seed changes)."""
    start, end = f"<!-- demo-figures:{profile} -->", f"<!-- /demo-figures:{profile} -->"
    text = doc.read_text()
    if start not in text or end not in text:
        raise InputError(f"{doc}: no {start} block (write one with scripts/demo_doc.py)")
    block = text.split(start, 1)[1].split(end, 1)[0]
    seeds = re.search(r"(\d+ training seeds|one training seed) (?P<seeds>\[[\d, ]*\])", block)
    sets = {}
    for line in block.splitlines():
        row = _ROW.match(line)
        if not row:
            continue
        entry = {
            "frames_scored": int(row["scored"]),
            "frames_total": int(row["total"]),
            "methods": {"GA only": {"means": {"irmse": None if row["ga"] == "—" else float(row["ga"])}}},
            "degenerate": None,
            "seeds": [],
        }
        change = row["change"].strip()
        if change.startswith("degenerate: "):
            entry["degenerate"] = change.removeprefix("degenerate: ")
        elif (figures := _CHANGE.match(change)) is not None:
            entry["irmse_reduction"] = -float(figures["mean"]) / 100
            entry["irmse_reduction_sd"] = None if figures["sd"] is None else float(figures["sd"]) / 100
        sets[row["title"].replace(" ", "_")] = entry
    if seeds is None or not sets:
        raise InputError(f"{doc}: the {profile} block has no seed list or no test set rows")
    return {"profile": profile, "seeds": json.loads(seeds["seeds"]), "sets": sets}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--read", metavar="DIR", help="a finished demo run: write its figures, run nothing")
    parser.add_argument("--out", metavar="DIR", help="run `visynth demo` into DIR, then write its figures")
    parser.add_argument("--quick", action="store_true", help="the quick profile (with --out)")
    args = parser.parse_args(argv)
    if bool(args.read) == bool(args.out):
        parser.error("give one of --read DIR or --out DIR")
    if args.read:
        out = Path(args.read)
        quick = json.loads((out / "demo.json").read_text())["identity"]["profile"] == "quick"
        command = f"visynth demo{' --quick' if quick else ''} --out {out}"
        profile, body = figures_block(out, command, None)
    else:
        out = Path(args.out)
        command = f"visynth demo{' --quick' if args.quick else ''} --out {out} --quiet"
        before = load_average()
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "visynth", *command.split()[1:]], check=True)
        elapsed = time.perf_counter() - started
        profile, body = figures_block(out, command, (before, load_average()))
        body = body.replace(": ", f" ({elapsed:.0f} s wall for the command): ", 1)
    write_block(profile, body)
    print(f"{DOC}: wrote the {profile} profile's figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
