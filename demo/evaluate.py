"""The demo's one way to run `visynth eval`: the EvalConfig and the command line that reproduces it come from one
set of values, and a done marker lets a re-run resume. The pipeline's eval stage and its temporal part
(demo.temporal) both call ``demo_eval``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from visynth.base.io import atomic_write
from visynth.eval.protocols import get_protocol
from visynth.eval.run import EvalConfig, run_eval
from visynth.training.sources import DatasetArg
from visynth.training.temporal import TemporalGA


def demo_eval(
    demo,
    *,
    dataset: Path,
    sparse: str,
    checkpoint: Path,
    folder: Path,
    figures: int,
    temporal_ga: TemporalGA = TemporalGA(),
    save_predictions: bool = False,
    progress: bool = True,
    desc: str | None = None,
) -> dict:
    """`visynth eval` of the demo's held-out split into ``folder`` (temporal metrics always on); returns the stage
    record's entry: the results file and the command."""
    command = (
        f"visynth eval --checkpoint {checkpoint} --dataset visynth:{dataset} --split test --sparse {sparse} "
        f"--mono {demo.mono()} --seed {demo.config.seed} --figures {figures} --device cpu --temporal"
        + (f" --temporal-ga {temporal_ga.text}" if temporal_ga.mode != "none" else "")
        + (" --save-predictions" if save_predictions else "")
        + f" --out {folder}"
    )
    marker = folder / "done.json"
    if not marker.is_file():
        shutil.rmtree(folder, ignore_errors=True)
        run_eval(
            EvalConfig(
                dataset=DatasetArg.parse(f"visynth:{dataset}"),
                protocol=get_protocol("synthetic"),
                out=folder,
                checkpoint=checkpoint,
                sparse=sparse,
                mono=demo.mono(),
                split="test",
                figures=figures,
                device="cpu",
                seed=demo.config.seed,
                temporal=True,
                temporal_ga=temporal_ga,
                save_predictions=save_predictions,
            ),
            progress=progress,
            desc=desc,
        )
        atomic_write(marker, json.dumps({"command": command}) + "\n")
    return {"results": demo.rel(folder / "results.json"), "command": command}
