"""`visynth eval` on small VOID- and NYU-format data written here (docs/design.md §5 layouts), reference numbers,
bad input, and the pipeline benchmark."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
import scipy.io
import torch

import visynth.cli
from visynth.base.errors import InputError
from visynth.cli import build_parser
from visynth.eval.bench_pipeline import STAGES, BenchConfig, bench_device, format_report
from visynth.eval.cli import eval_config_from_argv
from visynth.eval.metrics import METRIC_KEYS, compute_metrics
from visynth.eval.protocols import get_protocol
from visynth.eval.reference_numbers import REFERENCE_ROWS, Setting, canonical_depth_model, matching_rows
from visynth.eval.run import eval_config_from_args
from visynth.sim.formats.void import write_depth_png, write_validity_png
from visynth.training.infer import infer
from visynth.training.sml import ScaleMapLearner, save_checkpoint
from visynth.training.sources import DatasetArg
from visynth.training.temporal import TemporalGA

ROOT = Path(__file__).resolve().parents[1]
H, W = 48, 64
NORM = "0.4,0.2,0.5,0.3"


def scene_depth(rng: np.random.Generator, h: int = H, w: int = W) -> np.ndarray:
    """A slanted wall with a nearer box; a band without depth (0) and a patch beyond VOID's 5 m range."""
    rows, cols = np.mgrid[0:h, 0:w].astype(np.float64)
    depth = 1.0 + 3.0 * cols / w + 0.5 * rows / h
    r0, c0 = rng.integers(0, h // 2), rng.integers(0, w // 2)
    depth[r0 : r0 + h // 3, c0 : c0 + w // 3] = rng.uniform(0.6, 1.2)
    depth[:3] = 0.0
    depth[-4:, -6:] = 6.5
    return depth.astype(np.float32)


def sparse_mask(rng, depth, points):
    candidates = np.flatnonzero((depth > 0.2) & (depth < 5.0))
    valid = np.zeros(depth.shape, bool)
    valid.flat[rng.choice(candidates, points, replace=False)] = True
    return valid


def write_void_release(root: Path, n: int = 3, points: tuple[int, ...] = (40, 40, 40), seed: int = 0) -> Path:
    """void_150/data/room/{image,sparse_depth,validity_map,ground_truth}/<ts>.png, K.txt and the test list files."""
    rng = np.random.default_rng(seed)
    seq = root / "void_150" / "data" / "room"
    kinds = ("image", "sparse_depth", "validity_map", "ground_truth")
    for kind in kinds:
        (seq / kind).mkdir(parents=True, exist_ok=True)
    np.savetxt(seq / "K.txt", np.array([[50.0, 0, W / 2], [0, 50.0, H / 2], [0, 0, 1]]))
    lists = {kind: [] for kind in kinds + ("intrinsics",)}
    for i in range(n):
        ts = f"{1000 + i}"
        depth = scene_depth(rng)
        valid = sparse_mask(rng, depth, points[i])
        cv2.imwrite(str(seq / "image" / f"{ts}.png"), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))
        write_depth_png(seq / "ground_truth" / f"{ts}.png", depth)
        write_depth_png(seq / "sparse_depth" / f"{ts}.png", np.where(valid, depth, 0))
        write_validity_png(seq / "validity_map" / f"{ts}.png", valid)
        for kind in kinds:
            lists[kind].append(f"void_150/data/room/{kind}/{ts}.png")
        lists["intrinsics"].append("void_150/data/room/K.txt")
    for kind, entries in lists.items():
        (root / "void_150" / f"test_{kind}.txt").write_text("\n".join(entries) + "\n")
    return root


def write_nyu(folder: Path, n: int = 3, seed: int = 1) -> Path:
    """nyu_depth_v2_labeled.mat (HDF5, MATLAB's column-major axes) + splits.mat (frame 1 train, the rest test)."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    rgb = rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8)
    depth = np.stack([scene_depth(rng) for _ in range(n)])
    with h5py.File(folder / "nyu_depth_v2_labeled.mat", "w") as f:
        f["images"] = rgb.transpose(0, 3, 2, 1)
        f["depths"] = depth.transpose(0, 2, 1)
    scipy.io.savemat(folder / "splits.mat", {"trainNdxs": np.array([[1]]), "testNdxs": np.arange(2, n + 1)[:, None]})
    return folder / "nyu_depth_v2_labeled.mat"


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    base = tmp_path_factory.mktemp("eval_data")
    torch.manual_seed(0)
    checkpoint = save_checkpoint(ScaleMapLearner(), base / "random_sml.ckpt")
    return {
        "void": write_void_release(base / "void", points=(40, 2, 40)),  # frame 1 has too few points for GA
        "nyu": write_nyu(base / "nyu"),
        "checkpoint": checkpoint,
        "base": base,
    }


def run_cli(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def check_table_against_predictions(out: Path, protocol_name: str, methods: dict[str, str]) -> None:
    """Property: every metric of our rows equals compute_metrics on the saved arrays, averaged over images."""
    protocol = get_protocol(protocol_name)
    per_method = {method: [] for method in methods}
    files = sorted((out / "predictions").glob("*.npz"))
    assert files
    for file in files:
        saved = np.load(file)
        gt = saved["gt_depth_m"]
        valid = (gt > protocol.min_depth_m) & (gt < protocol.max_depth_m)
        for method, key in methods.items():
            pred = np.clip(saved[key], protocol.min_pred_m, protocol.max_pred_m)
            per_method[method].append(compute_metrics(pred, gt, valid))
    rows = {r["method"]: r for r in read_csv(out / "results.csv") if r["source"] == "ours"}
    assert set(rows) == set(methods)
    for method, per_image in per_method.items():
        assert int(rows[method]["images"]) == len(per_image)
        for key in METRIC_KEYS:
            expected = np.mean([m[key] for m in per_image])
            assert float(rows[method][key]) == pytest.approx(expected, rel=1e-12, abs=1e-12), (method, key)


def test_void_eval_table_figure_and_metrics(data, tmp_path):
    out = tmp_path / "void_eval"
    assert (
        run_cli(
            [
                "eval",
                "--checkpoint",
                str(data["checkpoint"]),
                "--dataset",
                f"void:{data['void']}",
                "--protocol",
                "void",
                "--sparse",
                "150",
                "--norm",
                NORM,
                "--save-predictions",
                "--figures",
                "3",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    markdown = (out / "results.md").read_text()
    assert "| ours | GA only |" in markdown and "| ours | GA+SML |" in markdown
    assert "STAND-IN" in markdown  # the default simulated monocular depth is labelled everywhere
    figure = cv2.imread(str(out / "figures" / "frames.png"))
    assert figure is not None and figure.shape[1] > 3 * figure.shape[0] / 2  # 9 panels wide, 2 rows
    check_table_against_predictions(out, "void", {"GA only": "ga_depth_m", "GA+SML": "sml_depth_m"})
    # The frame with 2 sparse points is degenerate: counted, left out of both methods.
    frames = read_csv(out / "frames.csv")
    assert [f["scored"] for f in frames] == ["True", "False", "True"]
    assert frames[1]["ga_status"] == "TOO_FEW_POINTS"
    payload = json.loads((out / "results.json").read_text())
    assert payload["summaries"]["GA only"]["n_scored"] == payload["summaries"]["GA+SML"]["n_scored"] == 2
    assert any("degenerate" in note for note in payload["notes"])
    # Both sizes: the metrics at the sensor's (the saved predictions' size), the SML at the network's.
    sensor = np.load(sorted((out / "predictions").glob("*.npz"))[0])["gt_depth_m"].shape
    assert payload["resolution"]["sensor_sizes"] == [[sensor[0], sensor[1], 3]]
    assert sum(n for _, _, n in payload["resolution"]["network_sizes"]) == 2  # the SML runs on scored frames
    assert f"sensor {sensor[1]}x{sensor[0]}, network " in payload["title"]


def test_nyu_eval_table_and_figure(data, tmp_path):
    out = tmp_path / "nyu_eval"
    assert (
        run_cli(
            [
                "eval",
                "--checkpoint",
                str(data["checkpoint"]),
                "--dataset",
                f"nyuv2:{data['nyu']}",
                "--protocol",
                "void",
                "--sparse",
                "uniform:30",
                "--norm",
                NORM,
                "--save-predictions",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = read_csv(out / "results.csv")
    assert [r["method"] for r in rows if r["source"] == "ours"] == ["GA only", "GA+SML"]
    assert (out / "figures" / "frames.png").is_file()
    check_table_against_predictions(out, "void", {"GA only": "ga_depth_m", "GA+SML": "sml_depth_m"})
    names = [f["name"] for f in read_csv(out / "frames.csv")]
    assert names == ["nyuv2/0002", "nyuv2/0003"]  # the official test split (1-based frames 2, 3)


def test_ga_only_and_paper_rows_beside_ours(data, tmp_path):
    # Depth maps "from DPT-Hybrid" (here: the ground truth's inverse, an affine map of it) -> the paper's VOID 150
    # DPT-Hybrid rows are shown beside ours; without an SML only the GA-only rows.
    maps = tmp_path / "dpt_hybrid_maps"
    maps.mkdir()
    frames = data["void"] / "void_150/data/room"
    for name in ("1000", "1001", "1002"):
        gt = cv2.imread(str(frames / "ground_truth" / f"{name}.png"), cv2.IMREAD_UNCHANGED) / 256.0
        np.save(maps / f"room_{name}.npy", np.where(gt > 0, 2.0 / np.maximum(gt, 1e-6) + 0.3, 0).astype(np.float32))
    out = tmp_path / "with_sml"
    run_cli(
        [
            "eval",
            "--checkpoint",
            str(data["checkpoint"]),
            "--dataset",
            f"void:{data['void']}",
            "--norm",
            NORM,
            "--mono",
            f"precomputed:{maps}",
            "--depth-model",
            "dpt_hybrid",
            "--figures",
            "0",
            "--quiet",
            "--save-predictions",
            "--out",
            str(out),
        ]
    )
    # The SML depth of a frame is what `visynth infer` gives for it (one way to run the network).

    (maps / "1000.npy").write_bytes((maps / "room_1000.npy").read_bytes())  # infer names maps by the image stem
    single = infer(
        data["checkpoint"],
        frames / "image/1000.png",
        frames / "sparse_depth/1000.png",
        tmp_path / "infer",
        validity=frames / "validity_map/1000.png",
        mono=f"precomputed:{maps}",
        norm=NORM,
        valid_range="0.2,5.0",
    )
    saved = np.load(out / "predictions" / "000000.npz")
    np.testing.assert_allclose(saved["sml_depth_m"], np.load(single.depth_npy), rtol=1e-6)
    np.testing.assert_allclose(saved["ga_depth_m"], np.load(single.ga_npy), rtol=1e-6)
    rows = read_csv(out / "results.csv")
    paper = [(r["method"], r["trained_on"], float(r["imae"]), float(r["irmse"])) for r in rows if r["source"] != "ours"]
    assert ("GA only", "", 75.74, 106.37) in paper
    assert ("GA+SML", "VOID", 46.62, 74.67) in paper
    assert "STAND-IN" not in (out / "results.md").read_text()
    # An affine map of the true inverse depth is aligned exactly by GA wherever it is not clamped.
    ours = {r["method"]: r for r in rows if r["source"] == "ours"}
    assert float(ours["GA only"]["imae"]) < 1e-3

    out = tmp_path / "ga_only"
    run_cli(
        [
            "eval",
            "--checkpoint",
            "none",
            "--dataset",
            f"void:{data['void']}",
            "--mono",
            f"precomputed:{maps}",
            "--depth-model",
            "DPT-Hybrid",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    rows = read_csv(out / "results.csv")
    assert {r["method"] for r in rows} == {"GA only"}
    assert {(float(r["imae"]), float(r["irmse"])) for r in rows if r["source"] != "ours"} >= {(75.74, 106.37)}
    assert (out / "figures" / "frames.png").is_file()


def test_stand_in_never_gets_paper_rows(data, tmp_path):
    out = tmp_path / "stand_in"
    run_cli(
        [
            "eval",
            "--checkpoint",
            "none",
            "--dataset",
            f"void:{data['void']}",
            "--figures",
            "0",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    rows = read_csv(out / "results.csv")
    assert {r["source"] for r in rows} == {"ours"}
    assert "none shown — the monocular depth is a simulated stand-in" in (out / "results.md").read_text()


def test_eval_config_from_argv_is_the_config_the_command_runs(data, tmp_path):
    """demo.evaluate records a command line and runs the config parsed from it: the parse must be the command's."""
    argv = [
        *("--checkpoint", str(data["checkpoint"]), "--dataset", f"void:{data['void']}", "--sparse", "150"),
        *("--seed", "3", "--figures", "0", "--device", "cpu", "--temporal", "--temporal-ga", "kalman:0.2"),
        *("--out", str(tmp_path / "x")),
    ]
    args = build_parser().parse_args(["eval", *argv])
    config = eval_config_from_argv(argv)
    assert config == eval_config_from_args(args, DatasetArg.parse(args.dataset))
    assert (config.checkpoint, config.seed, config.figures, config.temporal) == (data["checkpoint"], 3, 0, True)
    assert config.temporal_ga == TemporalGA("kalman", 0.2) and config.protocol == get_protocol("void")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--dataset", "kitti:/tmp"], "unknown dataset kind 'kitti'"),
        (["--dataset", "void:/no/such/release"], "does not exist"),
        (["--protocol", "kitti"], "unknown evaluation protocol 'kitti'"),
        (["--sparse", "300"], "choose its density"),
        (["--mono", "dpt:/x"], "expected simulated"),
        (["--checkpoint", "/no/such.ckpt"], "file not found"),
    ],
)
def test_bad_input_is_an_input_error(data, tmp_path, argv, message):
    base = {
        "--checkpoint": "none",
        "--dataset": f"void:{data['void']}",
        "--protocol": "void",
        "--out": str(tmp_path / "x"),
    }
    base.update(dict(zip(argv[::2], argv[1::2])))
    with pytest.raises(InputError, match=message):
        run_cli(["eval", "--quiet", *[v for kv in base.items() for v in kv]])


def test_checkpoint_without_normalisation_needs_norm(data, tmp_path):
    with pytest.raises(InputError, match="--norm"):
        run_cli(
            [
                "eval",
                "--checkpoint",
                str(data["checkpoint"]),
                "--dataset",
                f"void:{data['void']}",
                "--quiet",
                "--out",
                str(tmp_path / "x"),
            ]
        )


BAD_EVAL_INPUT = [
    ("kitti:/tmp", "void", "unknown dataset kind"),
    ("void:/no/such/release", "void", "does not exist"),
    (None, "kitti", "unknown evaluation protocol"),
]


@pytest.mark.parametrize("dataset, protocol, message", BAD_EVAL_INPUT)
def test_visynth_main_exits_2_with_one_message(data, tmp_path, capsys, dataset, protocol, message):
    code = visynth.cli.main(
        [
            "eval",
            "--checkpoint",
            "none",
            "--dataset",
            dataset or f"void:{data['void']}",
            "--protocol",
            protocol,
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_python_m_eval_cli_exits_2_without_traceback(tmp_path):
    # One real process (starting the command costs seconds): the exit status and stderr as a user sees them.
    argv = [
        sys.executable,
        "-m",
        "visynth",
        "eval",
        "--checkpoint",
        "none",
        "--dataset",
        "kitti:/tmp",
        "--protocol",
        "void",
        "--out",
        str(tmp_path / "x"),
    ]
    done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [
        "visynth eval: error: --dataset 'kitti:/tmp': unknown dataset kind 'kitti'; "
        "expected one of void, nyuv2, tartanair, visynth"  # the registry's one message (base.registry)
    ]


def test_bench_pipeline_reports_every_stage(capsys):
    config = BenchConfig(height=64, width=64, points=20, runs=1, warmup=0)
    timings = bench_device("cpu", config)
    assert list(timings.stages) == [key for key, _ in STAGES]
    assert all(t.runs == 1 and t.mean_ms >= 0 for t in timings.stages.values())
    assert timings.total_mean_ms == pytest.approx(sum(t.mean_ms for t in timings.stages.values()))
    report = format_report([timings], config)
    for _, label in STAGES:
        assert label in report
    assert "| Total |" in report and "41.9" in report and "18.5" in report  # the paper's Orin totals beside ours
    with pytest.raises(InputError, match="multiple of 32"):
        BenchConfig(height=48)


def test_reference_rows_match_only_their_exact_setting():
    rows = matching_rows(Setting("void", 150, "void", "DPT-Hybrid"))
    values = {(r.method, r.training_set, r.samples): (r.metrics["imae"], r.metrics["irmse"]) for r in rows}
    assert values[("GA only", "", 800)] == (75.74, 106.37)
    assert values[("GA+SML", "VOID", 800)] == (46.62, 74.67)
    assert values[("GA+SML", "TartanAir (zero-shot)", 800)] == (45.55, 74.28)
    assert ("KBNet", "VOID", None) in values  # depth completion rows of the same density come along
    assert all(r.depth_model in ("DPT-Hybrid", "") for r in rows)
    # Another density, another model, another sparsifier, other SML inputs, no SML: other rows or none.
    small = {(r.method, r.metrics["irmse"]) for r in matching_rows(Setting("void", 500, "void", "MiDaS-small"))}
    assert ("GA+SML", 69.25) in small and all(m != "GA only" for m, _ in small)
    vins = matching_rows(Setting("void", 50, "vins", canonical_depth_model("dpt_hybrid"), with_sml=False))
    assert [(r.method, r.metrics["irmse"]) for r in vins] == [("GA only", 114.72)]
    ablation = matching_rows(Setting("tartanair", 150, "vins", "DPT-Hybrid", sml_inputs=("ga_depth",)))
    assert {r.metrics["irmse"] for r in ablation if r.method == "GA+SML"} == {35.30}
    assert matching_rows(Setting("void", 150, "void", None)) == []
    assert matching_rows(Setting("visynth", 150, "vins", "DPT-Hybrid")) == []
    # Every row's numbers are unique to its setting: no two rows with one setting and method disagree silently.
    keys = [
        (
            r.table,
            r.dataset,
            r.points,
            r.sparsifier,
            r.depth_model,
            r.method,
            r.training_set,
            r.sml_inputs,
            r.regress,
            r.note,
        )
        for r in REFERENCE_ROWS
    ]
    assert len(keys) == len(set(keys))
    with pytest.raises(InputError, match="unknown depth model"):
        canonical_depth_model("resnet")
