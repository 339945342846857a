"""`visynth study sparsity` and `visynth study transfer` end to end on tiny visynth sequences (and a tiny VOID)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import torch  # noqa: F401  (torch and timm are imported before MuJoCo renders: importing them after EGL crashes)
import yaml
from test_eval_run import NORM, write_void_release

from visynth.base.errors import InputError
from visynth.cli import build_parser
from visynth.training.sml import ScaleMapLearner, save_checkpoint


@pytest.fixture(scope="module")
def sequences(tmp_path_factory):
    from visynth.sim.generate import GenerateConfig, generate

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
            {"name": "outdoor", "dataset": f"visynth:{sequences['outdoor']}", "sparse": "uniform:30"},
            {"name": "void", "dataset": f"void:{sequences['void']}", "sparse": "150"},
        ],
        "train_on": ["indoor"],
        "max_frames": 2,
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
        ("—", "outdoor", "GA only", "no training"),
        ("indoor", "outdoor", "GA+SML", "zero-shot"),
        ("—", "void", "GA only", "no training"),
        ("indoor", "void", "GA+SML", "zero-shot"),
    }
    assert {r["protocol"] for r in rows if r["evaluated_on"] == "void"} == {"void"}
    assert {r["protocol"] for r in rows if r["evaluated_on"] != "void"} == {"synthetic"}
    assert {int(r["images"]) for r in rows} == {2}
    # Training ran the recipe in memory, as eval does (same points, same seeds): nothing was written into the dataset.
    assert not (sequences["indoor"] / "seq" / "sparse").exists()
    checkpoint = next((out / "train" / "indoor" / "checkpoints").glob("*.ckpt"))
    assert torch.load(checkpoint, weights_only=True)["hyper_parameters"]["data"]["train_size"] == [32, 32]
    assert list((out / "train" / "indoor" / "checkpoints").glob("*.ckpt"))
    markdown = (out / "transfer.md").read_text()
    assert "STAND-IN" in markdown and "zero-shot" in markdown
