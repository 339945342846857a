"""The demo's one way to run `visynth eval`: the EvalConfig is parsed from the command line the stage records
(eval.cli.eval_config_from_argv), so the record reproduces the run, and a done marker lets a re-run resume. The
pipeline's eval stage and its temporal part (demo.temporal) both call ``demo_eval``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from visynth.base.io import atomic_write
from visynth.eval.cli import eval_config_from_argv
from visynth.eval.run import run_eval
from visynth.training.temporal import TemporalGA


def demo_eval(
    demo,
    *,
    dataset: Path,
    sparse: str,
    checkpoint: Path,
    folder: Path,
    figures: int,
    draw: int,
    temporal_ga: TemporalGA = TemporalGA(),
    save_predictions: bool = False,
    temporal: bool = True,
    progress: bool = True,
    desc: str | None = None,
) -> dict:
    """`visynth eval` of the demo's held-out split into ``folder`` (with the temporal metrics unless ``temporal`` is
    off), the stand-in drawn from ``draw`` (Demo.mono); returns the stage record's entry: the results file and the
    command."""
    argv = [
        *("--checkpoint", str(checkpoint), "--dataset", f"visynth:{dataset}", "--split", "test"),
        *("--sparse", sparse, "--mono", demo.mono(draw), "--seed", str(demo.config.seed), "--figures", str(figures)),
        *("--device", "cpu"),
        *(("--temporal",) if temporal else ()),
        *(("--temporal-ga", temporal_ga.text) if temporal_ga.mode != "none" else ()),
        *(("--save-predictions",) if save_predictions else ()),
        *("--out", str(folder)),
    ]
    command = " ".join(["visynth", "eval", *argv])
    marker = folder / "done.json"
    if not marker.is_file():
        shutil.rmtree(folder, ignore_errors=True)
        run_eval(eval_config_from_argv(argv), progress=progress, desc=desc)
        atomic_write(marker, json.dumps({"command": command}) + "\n")
    return {"results": demo.rel(folder / "results.json"), "command": command}
