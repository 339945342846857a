"""`visynth study sparsity` and `visynth study transfer` end to end on tiny visynth sequences (and a tiny VOID)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch  # noqa: F401  (torch and timm are imported before MuJoCo renders: importing them after EGL crashes)
import yaml
from test_eval_run import NORM, write_void_release

from visynth.base.errors import InputError
from visynth.cli import build_parser
from visynth.sim.generate import GenerateConfig, generate
from visynth.training.sml import ScaleMapLearner, save_checkpoint


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    base = tmp_path_factory.mktemp("study_data")
    for name, preset, seed in (("indoor", "indoor", 0), ("outdoor", "outdoor", 1)):
        generate(
            GenerateConfig(preset=preset, frames=4, width=64, height=48, quality="fast", seed=seed),
            base / name / "seq",
            progress=False,
        )
    torch.manual_seed(0)
    return {
        "indoor": base / "indoor",
        "outdoor": base / "outdoor",
        "void": write_void_release(base / "void"),
        "checkpoint": save_checkpoint(ScaleMapLearner(), base / "random_sml.ckpt"),
    }


def run_cli(argv):
    args = build_parser().parse_args(argv)
    return args.func(args)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_sparsity_study_end_to_end(sequences, tmp_path):
    config = {
        "dataset": f"visynth:{sequences['indoor']}",
        "checkpoint": str(sequences["checkpoint"]),
        "norm": [float(v) for v in NORM.split(",")],
        "patterns": ["uniform", "vins"],
        "densities": [10, 30],
        "sources": ["gt", "triangulated"],
        "max_frames": 2,
        "out": str(tmp_path / "ignored"),
    }
    path = tmp_path / "sparsity.yaml"
    path.write_text(yaml.safe_dump(config))
    out = tmp_path / "sparsity"
    assert run_cli(["study", "sparsity", "--config", str(path), "--out", str(out), "--quiet"]) == 0
    rows = read_csv(out / "sparsity.csv")
    combos = {(r["pattern"], r["points"], r["source"]) for r in rows}
    # uniform x triangulated cannot exist (a sampler has no tracks) and is skipped, with a note.
    assert combos == {
        ("uniform", "10", "gt"),
        ("uniform", "30", "gt"),
        ("vins", "10", "gt"),
        ("vins", "30", "gt"),
        ("vins", "10", "triangulated"),
        ("vins", "30", "triangulated"),
    }
    assert sorted(r["method"] for r in rows) == ["GA only"] * 6 + ["GA+SML"] * 6
    assert "uniform with source triangulated" in (out / "sparsity.md").read_text()
    for r in rows:
        if r["pattern"] == "uniform":  # a sampler places exactly its count (all on valid indoor depth)
            assert float(r["mean_points"]) == float(r["points"])
            assert int(r["scored"]) == 2 and int(r["degenerate"]) == 0
        assert 0.0 <= float(r["coverage"]) <= 1.0
        assert int(r["scored"]) + int(r["degenerate"]) == 2
    for plot in ("error_vs_density", "coverage_vs_error"):
        assert (out / "plots" / f"{plot}.png").stat().st_size > 0

    # The study's GA row for uniform:10 is what `visynth eval` gives for the same setting (same seeded points).
    eval_out = tmp_path / "eval"
    run_cli(
        [
            "eval",
            "--checkpoint",
            "none",
            "--dataset",
            f"visynth:{sequences['indoor']}",
            "--sparse",
            "uniform:10",
            "--max-frames",
            "2",
            "--figures",
            "0",
            "--quiet",
            "--out",
            str(eval_out),
        ]
    )
    evaluated = next(r for r in read_csv(eval_out / "results.csv") if r["source"] == "ours")
    study_row = next(
        r for r in rows if (r["pattern"], r["points"], r["source"], r["method"]) == ("uniform", "10", "gt", "GA only")
    )
    for key in ("mae", "rmse", "imae", "irmse", "iabsrel"):
        assert float(study_row[key]) == pytest.approx(float(evaluated[key]), rel=1e-12)


def test_sparsity_config_errors_name_the_setting(sequences, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "dataset": f"visynth:{sequences['indoor']}",
                "out": str(tmp_path),
                "patterns": ["spiral"],
                "densities": [10],
            }
        )
    )
    with pytest.raises(InputError, match="unknown pattern"):
        run_cli(["study", "sparsity", "--config", str(path)])
    path.write_text(
        yaml.safe_dump(
            {
                "dataset": f"visynth:{sequences['indoor']}",
                "out": str(tmp_path),
                "patterns": ["uniform"],
                "densities": [10],
                "colour": "red",
            }
        )
    )
    with pytest.raises(InputError, match="unknown key"):
        run_cli(["study", "sparsity", "--config", str(path)])


def test_transfer_study_end_to_end(sequences, tmp_path):
    config = {
        "out": str(tmp_path / "transfer"),
        "domains": [
            {"name": "indoor", "dataset": f"visynth:{sequences['indoor']}", "sparse": "uniform:30"},
            {"name": "indoor-few", "dataset": f"visynth:{sequences['indoor']}", "sparse": "uniform:8"},
            {"name": "outdoor", "dataset": f"visynth:{sequences['outdoor']}", "sparse": "uniform:30"},
            {"name": "void", "dataset": f"void:{sequences['void']}", "sparse": "150"},
            {"name": "two-points", "dataset": f"visynth:{sequences['indoor']}", "sparse": "uniform:2"},
        ],
        "mixes": [{"name": "mix", "of": ["indoor", "indoor-few"], "weights": [3, 1]}],
        "train_on": ["indoor", "mix"],
        "seeds": [0, 1],
        "max_frames": 3,
        "temporal_ga": "kalman",  # GA and GA+SML both through the filter; degenerate frames stay degenerate
        "training": {
            "data": {"train_size": [32, 32], "batch_size": 2, "num_workers": 0},
            "trainer": {"max_epochs": 1, "max_steps": 2, "num_sanity_val_steps": 0, "log_every_n_steps": 1},
        },
    }
    path = tmp_path / "transfer.yaml"
    path.write_text(yaml.safe_dump(config))
    assert run_cli(["study", "transfer", "--config", str(path), "--quiet"]) == 0
    out = tmp_path / "transfer"
    rows = read_csv(out / "transfer.csv")
    labels = {(r["trained_on"], r["evaluated_on"], r["method"], r["transfer"]) for r in rows}
    assert labels == {
        ("—", "indoor", "GA only", "no training"),
        ("indoor", "indoor", "GA+SML", "in-domain"),
        ("mix", "indoor", "GA+SML", "in the mix"),
        ("—", "indoor-few", "GA only", "no training"),
        ("indoor", "indoor-few", "GA+SML", "zero-shot"),
        ("mix", "indoor-few", "GA+SML", "in the mix"),
        ("—", "outdoor", "GA only", "no training"),
        ("indoor", "outdoor", "GA+SML", "zero-shot"),
        ("mix", "outdoor", "GA+SML", "zero-shot"),
        ("—", "void", "GA only", "no training"),
        ("indoor", "void", "GA+SML", "zero-shot"),
        ("mix", "void", "GA+SML", "zero-shot"),
        ("—", "two-points", "GA only", "no training"),
        ("indoor", "two-points", "GA+SML", "zero-shot"),
        ("mix", "two-points", "GA+SML", "zero-shot"),
    }
    assert {r["protocol"] for r in rows if r["evaluated_on"] == "void"} == {"void"}
    assert {r["protocol"] for r in rows if r["evaluated_on"] != "void"} == {"synthetic"}
    # Two points a frame: GA cannot be fitted on any frame, so the set is degenerate, never a gain or a loss.
    status = {r["evaluated_on"]: r["status"] for r in rows if r["method"] == "GA only"}
    assert status["two-points"].startswith("degenerate") and "0 of 3 frames scored" in status["two-points"]
    assert status["indoor"] == "ok" and {r["frames"] for r in rows if r["evaluated_on"] == "indoor"} == {"3 of 3"}
    # Every cell: mean and sd over the 2 seeds of 100 (SML - GA) / GA iRMSE, from each seed's own metrics.
    payload = json.loads((out / "transfer_matrix.json").read_text())
    assert payload["temporal_ga"]["text"] == "kalman:0.05" and payload["config"]["temporal_ga"] == "kalman"
    assert json.loads((out / "transfer.json").read_text())["temporal_ga"]["mode"] == "kalman"
    cells = payload["cells"]
    assert len(cells) == 2 * 2 * 5 and {c["seed"] for c in cells} == {0, 1}
    # The network sizes count each frame the SML ran on once (one predictor serves the test sets of a range).
    sizes = json.loads((out / "transfer.json").read_text())["resolution"]["network_sizes"]
    assert sum(n for _, _, n in sizes) == sum(c["scored"] for c in cells) > 0
    for row in (r for r in rows if r["method"] == "GA+SML" and r["evaluated_on"] != "two-points"):
        mine = [c for c in cells if c["trained_on"] == row["trained_on"] and c["tested_on"] == row["evaluated_on"]]
        changes = [100 * (c["sml"]["irmse"] - c["ga"]["irmse"]) / c["ga"]["irmse"] for c in mine]
        assert int(row["seeds"]) == 2
        assert float(row["irmse_change"]) == pytest.approx(np.mean(changes), rel=1e-9)
        assert float(row["irmse_change_sd"]) == pytest.approx(np.std(changes, ddof=1), rel=1e-9)
    # The seeds change the network, not the data: one cache per training source, and different weights.
    assert len(list((out / "cache").glob("sml-cache-*.h5"))) == 2
    weights = [
        torch.load(next((out / "train" / "indoor" / f"seed{k}" / "checkpoints").glob("*.ckpt")), weights_only=True)
        for k in (0, 1)
    ]
    assert weights[0]["hyper_parameters"]["data"]["train_size"] == [32, 32]
    assert not all(torch.equal(a, weights[1]["state_dict"][k]) for k, a in weights[0]["state_dict"].items())
    mix = torch.load(next((out / "train" / "mix" / "seed0" / "checkpoints").glob("*.ckpt")), weights_only=True)
    assert [s["weight"] for s in mix["hyper_parameters"]["data"]["train_sparse"]] == [0.75, 0.25]
    # Training ran the recipe in memory, as eval does (same points, same seeds): nothing was written into the dataset.
    assert not (sequences["indoor"] / "seq" / "sparse").exists()
    matrix = read_csv(out / "transfer_matrix.csv")
    assert [r["row"] for r in matrix[:2]] == ["indoor", "mix"]
    assert all("±" in matrix[k][d] for k in (0, 1) for d in ("indoor", "indoor-few", "outdoor", "void"))
    assert matrix[0]["two-points"].startswith("degenerate")
    assert any(r["row"] == "*hull coverage (median)*" for r in matrix)
    notes = " ".join(payload["notes"])
    assert "The paper's ordering" in notes and "The mix (mix) against the in-domain SML" in notes
    assert "sensor's resolution" in notes and "two-points is degenerate: GA itself fails" in notes
    assert (out / "plots" / "transfer_heatmap.png").stat().st_size > 0
    markdown = (out / "transfer.md").read_text()
    assert "STAND-IN" in markdown and "zero-shot" in markdown
