"""The bad-input battery (issue 27): every command, given something it cannot use, ends in exit status 2 with
ONE line on stderr that names the input, no traceback, and no new or changed file anywhere (neither in the
inputs nor where the output would have gone).

The commands run in this process (tests/helpers.run_in_process: visynth.cli.main, the code `visynth` runs), so
the battery costs seconds, not an interpreter start per case; one case per family also runs as a real process.
Cases that need a built dataset or a trained network are marked ``slow``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.helpers import generated, run_cli, run_in_process
from visynth.sim.dataset.build import build
from visynth.sim.dataset.config import load_config

ON_SEQ = ("--dataset", "visynth:{seq}")
INFER_IN = ("--image", "{image}", "--sparse", "{sparse_png}", "--gt-depth", "{gt}")
BASE = ("--preset", "indoor", "--quality", "fast", "--frames", "3", "--width", "64", "--height", "48")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """The shared inputs: a good sequence and broken copies of it, and a few bad files. Read-only for the cases."""
    root = tmp_path_factory.mktemp("inputs")
    seq = generated(root / "seq", frames=6, width=64, height=48, imu="d435i", sparse=("uniform:40:gt",))

    def broken(name: str, change) -> Path:
        copy = root / name
        shutil.copytree(seq, copy)
        change(copy)
        return copy

    def nan_depth(s: Path) -> None:
        d = np.load(s / "depth_left" / "000002_left_depth.npy")
        d[10:20, 10:20] = np.nan
        np.save(s / "depth_left" / "000002_left_depth.npy", d)

    def truncated_png(s: Path) -> None:
        png = s / "image_left" / "000004_left.png"
        png.write_bytes(png.read_bytes()[:200])

    def imu_stamps_back(s: Path) -> None:
        lines = (s / "imu" / "imu0.csv").read_text().splitlines()
        lines[50], lines[51] = lines[51], lines[50]  # one pair of rows out of order
        (s / "imu" / "imu0.csv").write_text("\n".join(lines) + "\n")

    def no_imu(s: Path) -> None:
        meta = json.loads((s / "meta.json").read_text())
        del meta["imu"]
        (s / "meta.json").write_text(json.dumps(meta))
        shutil.rmtree(s / "imu")

    def no_intrinsics(s: Path) -> None:
        meta = json.loads((s / "meta.json").read_text())
        del meta["intrinsics"]
        (s / "meta.json").write_text(json.dumps(meta))

    paths = {
        "seq": seq,
        "nan": broken("nan_depth", nan_depth),
        "trunc": broken("truncated_png", truncated_png),
        "back": broken("imu_back", imu_stamps_back),
        "noimu": broken("no_imu", no_imu),
        "nok": broken("no_intrinsics", no_intrinsics),
        "file": root / "file.txt",
        "dir": root / "a_dir",
        "empty": root / "empty.yaml",
        "notyaml": root / "notyaml.yaml",
        "hello": root / "hello.ckpt",
        "imu_missing": root / "imu_missing.yaml",
        "imu_negative": root / "imu_negative.yaml",
        "nan_npy": root / "nan_sparse.npy",
        "foreign_onnx": root / "foreign.onnx",
        "garbage_onnx": root / "garbage.onnx",
    }
    paths["mono_cfg"] = Path(__file__).parents[1] / "training" / "configs" / "mono_cpu.yaml"
    paths["file"].write_text("x\n")
    paths["dir"].mkdir()
    paths["empty"].write_text("# nothing set\n")
    paths["notyaml"].write_text("a: [1, 2\n")
    paths["hello"].write_text("hello world\n")
    paths["garbage_onnx"].write_text("hello world\n")
    _write_foreign_onnx(paths["foreign_onnx"])
    kalibr = yaml.safe_load((Path(__file__).parents[1] / "imu_synth" / "presets" / "d435i.yaml").read_text())
    paths["imu_missing"].write_text(yaml.safe_dump({k: v for k, v in kalibr.items() if k != "gyroscope_random_walk"}))
    paths["imu_negative"].write_text(yaml.safe_dump({**kalibr, "accelerometer_noise_density": -1.0e-3}))
    np.save(paths["nan_npy"], np.full((48, 64), np.nan, np.float32))
    image = seq / "image_left" / "000000_left.png"
    paths["image"] = image
    paths["sparse_png"] = seq / "sparse" / "uniform_40_gt" / "depth" / "000000.png"
    paths["gt"] = seq / "depth_left" / "000000_left_depth.npy"

    def dataset_config(name: str, **family) -> Path:
        path = root / f"{name}.yaml"
        config = {"frames": 3, "width": 32, "height": 24, "quality": "fast", "splits": {"train": 1.0}}
        config["families"] = [{"family": "indoor", "scenes": 1, **family}]
        path.write_text(yaml.safe_dump(config))
        return path

    paths["ds_zigzag"] = dataset_config("ds_zigzag", sparse=["zigzag:150"])
    paths["ds_imu"] = dataset_config("ds_imu", imu=["bmx999"])
    paths["ds_ok"] = dataset_config("ds_ok")
    paths["train_batch"] = root / "train_batch.yaml"
    paths["train_ok"] = root / "train_ok.yaml"
    paths["train_out_file"] = root / "train_out_file.yaml"
    train = {
        "data": {
            "train": {"kind": "visynth", "root": str(seq), "sparse": "uniform_40_gt"},
            "cache_dir": str(root / "never" / "cache"),
            "train_size": [32, 64],
            "batch_size": 4,
            "num_workers": 0,
        },
        "trainer": {"out_dir": str(root / "never" / "run"), "max_steps": 1, "accelerator": "cpu", "devices": 1},
    }
    study = {"dataset": f"visynth:{seq}", "out": str(root / "never" / "study"), "patterns": ["uniform"]}
    for name, settings in {
        "study_out_file": {"densities": [20], "out": str(paths["file"])},
        "study_density_zero": {"densities": [0]},
        "study_device": {"densities": [20], "device": "tpu9"},
        "study_checkpoint": {"densities": [20], "checkpoint": str(paths["hello"])},
    }.items():
        paths[name] = root / f"{name}.yaml"
        paths[name].write_text(yaml.safe_dump({**study, **settings}))
    paths["train_ok"].write_text(yaml.safe_dump(train))
    paths["train_batch"].write_text(yaml.safe_dump({**train, "data": {**train["data"], "batch_size": -4}}))
    paths["train_out_file"].write_text(
        yaml.safe_dump({**train, "trainer": {**train["trainer"], "out_dir": str(paths["file"])}})
    )
    return paths


def _tree(root: Path) -> dict[str, tuple[int, int] | None]:
    """Every folder below ``root``, and every file with its size and modification time: what a case must not
    change. (A folder's own time is left out: a writer's temporary file, made and removed, changes it.)"""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[str((Path(dirpath) / name).relative_to(root))] = None
        for name in filenames:
            st = (Path(dirpath) / name).lstat()
            out[str((Path(dirpath) / name).relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


# (case id, the command line with {placeholders} from the inputs and {ws} the case's empty work folder, a text
# the message must hold: the input's name).
CASES = [
    # the parser's own refusals: one line too
    ("command-unknown", ["nope"], "nope"),
    ("group-without-subcommand", ["dataset"], "SUBCOMMAND"),
    ("flag-not-an-integer", ["generate", "--frames", "abc", "--out", "{ws}/s"], "--frames"),
    ("flag-choice-unknown", ["vio", "{seq}", "--init", "bogus"], "bogus"),
    # generate: output paths
    ("generate-out-is-a-file", ["generate", *BASE, "--out", "{file}"], "file.txt"),
    ("generate-out-under-a-file", ["generate", *BASE, "--out", "{file}/seq"], "file.txt"),
    ("generate-out-unwritable", ["generate", *BASE, "--out", "/proc/visynth_battery/seq"], "/proc/visynth_battery"),
    # generate: settings checked before the first frame
    ("generate-sparse-unknown-pattern", ["generate", *BASE, "--sparse", "zigzag:150", "--out", "{ws}/s"], "zigzag"),
    ("generate-sparse-zero-points", ["generate", *BASE, "--sparse", "vins:0:gt", "--out", "{ws}/s"], "vins:0:gt"),
    ("generate-sparse-bad-source", ["generate", *BASE, "--sparse", "vins:150:bogus", "--out", "{ws}/s"], "bogus"),
    ("generate-sparse-huge", ["generate", *BASE, "--sparse", "vins:1e9:gt", "--out", "{ws}/s"], "vins:1e9:gt"),
    ("generate-sparse-not-a-number", ["generate", *BASE, "--sparse", "vins:abc:gt", "--out", "{ws}/s"], "abc"),
    ("generate-sparse-bad-name", ["generate", *BASE, "--sparse", "uniform:50:gt:.hidden", "--out", "{ws}/s"], "hidden"),
    ("generate-sparse-vio-no-imu", ["generate", *BASE, "--sparse", "vio:50", "--out", "{ws}/s"], "--imu"),
    ("generate-imu-unknown", ["generate", *BASE, "--imu", "bmx999", "--out", "{ws}/s"], "bmx999"),
    (
        "generate-imu-missing-key",
        ["generate", *BASE, "--imu", "{imu_missing}", "--out", "{ws}/s"],
        "gyroscope_random_walk",
    ),
    ("generate-imu-negative", ["generate", *BASE, "--imu", "{imu_negative}", "--out", "{ws}/s"], "accelerometer_noise"),
    (
        "generate-imu-rate-low",
        ["generate", *BASE, "--imu", "d435i", "--imu-rate", "2", "--out", "{ws}/s"],
        "--imu-rate",
    ),
    ("generate-frames-zero", ["generate", *BASE[:4], "--frames", "0", "--out", "{ws}/s"], "--frames"),
    ("generate-width-negative", ["generate", *BASE[:6], "--width", "-4", "--out", "{ws}/s"], "--width"),
    ("generate-preset-unknown", ["generate", "--preset", "moon", "--out", "{ws}/s"], "moon"),
    ("generate-trajectory-unknown", ["generate", *BASE, "--trajectory", "teleport", "--out", "{ws}/s"], "teleport"),
    ("generate-fps-zero", ["generate", *BASE, "--fps", "0", "--out", "{ws}/s"], "--fps"),
    ("generate-config-missing", ["generate", "--config", "{ws}/nope.yaml", "--out", "{ws}/s"], "nope.yaml"),
    ("generate-config-folder", ["generate", "--config", "{dir}", "--out", "{ws}/s"], "is a folder"),
    ("generate-config-empty", ["generate", "--config", "{empty}", "--out", "{ws}/s"], "empty.yaml"),
    ("generate-config-not-yaml", ["generate", "--config", "{notyaml}", "--out", "{ws}/s"], "notyaml.yaml"),
    ("generate-realism-missing", ["generate", *BASE, "--realism", "{ws}/r.yaml", "--out", "{ws}/s"], "r.yaml"),
    (
        "generate-trajectory-file-missing",
        ["generate", *BASE, "--trajectory-file", "{ws}/t.tum", "--out", "{ws}/s"],
        "t.tum",
    ),
    (
        "generate-trajectory-file-folder",
        ["generate", *BASE, "--trajectory-file", "{dir}", "--out", "{ws}/s"],
        "is a folder",
    ),
    ("generate-mesh-folder", ["generate", *BASE, "--mesh", "{dir}", "--out", "{ws}/s"], "is a folder"),
    ("generate-mesh-missing", ["generate", *BASE, "--mesh", "{ws}/chair.obj", "--out", "{ws}/s"], "chair.obj"),
    ("generate-other-sequence", ["generate", *BASE, "--out", "{seq}"], "different sequence"),
    # scene
    ("scene-out-no-extension", ["scene", "--preset", "indoor", "--out", "{ws}/map"], "{ws}/map"),
    ("scene-out-folder", ["scene", "--preset", "indoor", "--out", "{dir}"], "is a folder"),
    ("scene-preset-unknown", ["scene", "--preset", "moon", "--out", "{ws}/map.png"], "moon"),
    # sparsify
    ("sparsify-missing-sequence", ["sparsify", "{ws}/none", "--pattern", "uniform", "--points", "9"], "none"),
    ("sparsify-sequence-is-a-file", ["sparsify", "{file}", "--pattern", "uniform", "--points", "9"], "file.txt"),
    ("sparsify-pattern-unknown", ["sparsify", "{seq}", "--pattern", "zigzag", "--points", "9"], "zigzag"),
    ("sparsify-points-zero", ["sparsify", "{seq}", "--pattern", "uniform", "--points", "0"], "points"),
    ("sparsify-source-unknown", ["sparsify", "{seq}", "--pattern", "vins", "--points", "9", "--source", "x"], "'x'"),
    ("sparsify-name-path", ["sparsify", "{seq}", "--pattern", "uniform", "--points", "9", "--name", "a/b"], "a/b"),
    (
        "sparsify-params-missing",
        ["sparsify", "{seq}", "--pattern", "grid", "--points", "9", "--params", "{ws}/p.yaml"],
        "p.yaml",
    ),
    ("sparsify-nan-depth", ["sparsify", "{nan}", "--pattern", "uniform", "--points", "9"], "000002_left_depth.npy"),
    ("sparsify-meta-without-intrinsics", ["sparsify", "{nok}", "--pattern", "uniform", "--points", "9"], "intrinsics"),
    # imu
    ("imu-synth-preset-unknown", ["imu", "synth", "{seq}", "--preset", "bmx999"], "bmx999"),
    ("imu-synth-rate-below-fps", ["imu", "synth", "{seq}", "--preset", "d435i", "--rate", "1"], "1 Hz"),
    ("imu-synth-seed-negative", ["imu", "synth", "{seq}", "--preset", "d435i", "--seed", "-1"], "--seed"),
    ("imu-synth-missing-sequence", ["imu", "synth", "{ws}/none", "--preset", "d435i"], "none"),
    ("imu-check-no-imu", ["imu", "check", "{noimu}"], "no_imu"),
    ("imu-check-stamps-back", ["imu", "check", "{back}"], "imu0.csv"),
    ("imu-check-meta-without-intrinsics", ["imu", "check", "{nok}"], "intrinsics"),
    ("imu-allan-stamps-back", ["imu", "allan", "{back}/imu/imu0.csv", "--out", "{ws}/a.png"], "imu0.csv"),
    ("imu-allan-missing", ["imu", "allan", "{ws}/imu0.csv", "--out", "{ws}/a.png"], "imu0.csv"),
    ("imu-allan-not-csv", ["imu", "allan", "{hello}", "--out", "{ws}/a.png"], "hello.ckpt"),
    ("imu-allan-out-folder", ["imu", "allan", "{seq}/imu/imu0.csv", "--out", "{dir}"], "is a folder"),
    ("imu-allan-out-no-extension", ["imu", "allan", "{seq}/imu/imu0.csv", "--out", "{ws}/plot"], "{ws}/plot"),
    # vio
    ("vio-stamps-back", ["vio", "{back}", "--points", "40"], "imu0.csv"),
    ("vio-no-imu", ["vio", "{noimu}", "--points", "40"], "IMU"),
    ("vio-points-zero", ["vio", "{seq}", "--points", "0"], "points"),
    ("vio-params-missing", ["vio", "{seq}", "--params", "{ws}/vio.yaml"], "vio.yaml"),
    ("vio-meta-without-intrinsics", ["vio", "{nok}"], "intrinsics"),
    # export
    ("export-format-unknown", ["export", "{seq}", "--format", "ros9", "--out", "{ws}/e"], "ros9"),
    ("export-out-is-a-file", ["export", "{seq}", "--format", "tum", "--out", "{file}"], "file.txt"),
    ("export-truncated-png", ["export", "{trunc}", "--format", "euroc", "--out", "{ws}/e"], "000004_left.png"),
    (
        "export-tartanair-truncated-png",
        ["export", "{trunc}", "--format", "tartanair", "--out", "{ws}/e"],
        "000004_left.png",
    ),
    ("export-ros2-stamps-back", ["export", "{back}", "--format", "ros2", "--out", "{ws}/e"], "imu0.csv"),
    ("export-ros2-no-imu", ["export", "{noimu}", "--format", "ros2", "--out", "{ws}/e"], "IMU"),
    (
        "export-ros2-storage-unknown",
        ["export", "{seq}", "--format", "ros2", "--storage", "tape", "--out", "{ws}/e"],
        "tape",
    ),
    ("export-no-imu", ["export", "{noimu}", "--format", "euroc", "--out", "{ws}/e"], "IMU"),
    ("export-rosbag-stamps-back", ["export", "{back}", "--format", "rosbag", "--out", "{ws}/e"], "imu0.csv"),
    ("export-void-no-sparse", ["export", "{seq}", "--format", "void", "--out", "{ws}/e"], "--sparse"),
    ("export-void-unknown-set", ["export", "{seq}", "--format", "void", "--sparse", "x9", "--out", "{ws}/e"], "x9"),
    (
        "export-offset-small",
        ["export", "{seq}", "--format", "tum", "--time-offset-ns", "-5", "--out", "{ws}/e"],
        "offset",
    ),
    ("export-meta-without-intrinsics", ["export", "{nok}", "--format", "tum", "--out", "{ws}/e"], "intrinsics"),
    ("export-missing-sequence", ["export", "{ws}/none", "--format", "tum", "--out", "{ws}/e"], "none"),
    (
        "export-ros2-storage-unknown",
        ["export", "{seq}", "--format", "ros2", "--storage", "zip", "--out", "{ws}/e"],
        "zip",
    ),
    ("export-ros2-no-imu", ["export", "{noimu}", "--format", "ros2", "--out", "{ws}/e"], "IMU"),
    ("export-tartanair-not-a-sequence", ["export", "{dir}", "--format", "tartanair", "--out", "{ws}/e"], "a_dir"),
    (
        "export-void-min-points-zero",
        ["export", "{seq}", "--format", "void", "--sparse", "uniform_40_gt"]
        + ["--void-min-points", "0", "--out", "{ws}/e"],
        "--void-min-points",
    ),
    # view
    ("view-not-a-sequence", ["view", "{dir}", "--out", "{ws}/v.rrd"], "a_dir"),
    ("view-out-not-rrd", ["view", "{seq}", "--out", "{ws}/v.txt"], ".rrd"),
    ("view-out-folder", ["view", "{seq}", "--out", "{dir}"], "is a folder"),
    ("view-no-out", ["view", "{seq}"], "--out FILE.rrd"),
    # ONNX: a .onnx that is not visynth's, where a network or a checkpoint is expected
    ("eval-mono-onnx-foreign", ["eval-mono", "--checkpoint", "{foreign_onnx}", *ON_SEQ, "--out", "{ws}/e"], "foreign"),
    ("eval-mono-onnx-garbage", ["eval-mono", "--checkpoint", "{garbage_onnx}", *ON_SEQ, "--out", "{ws}/e"], "garbage"),
    ("eval-mono-onnx-missing", ["eval-mono", "--checkpoint", "{ws}/m.onnx", *ON_SEQ, "--out", "{ws}/e"], "m.onnx"),
    (
        "eval-mono-runtime-unknown",
        ["eval-mono", "--checkpoint", "{hello}", *ON_SEQ, "--runtime", "tensorrt", "--out", "{ws}/e"],
        "tensorrt",
    ),
    (
        "eval-mono-visynth-onnx-foreign",
        ["eval", "--checkpoint", "none", *ON_SEQ, "--mono", "visynth:{foreign_onnx}", "--runtime", "onnx"]
        + ["--out", "{ws}/e"],
        "foreign.onnx",
    ),
    (
        "infer-checkpoint-onnx",
        ["infer", "--checkpoint", "{foreign_onnx}", *INFER_IN, "--runtime", "onnx", "--out", "{ws}/i"],
        "foreign.onnx",
    ),
    ("export-model-onnx", ["export-model", "{foreign_onnx}", "--out", "{ws}/m.onnx"], "foreign.onnx"),
    # export-model
    ("export-model-missing", ["export-model", "{ws}/none.ckpt", "--out", "{ws}/m.onnx"], "none.ckpt"),
    ("export-model-not-a-checkpoint", ["export-model", "{hello}", "--out", "{ws}/m.onnx"], "hello.ckpt"),
    # dataset build / info / verify
    ("build-sparse-unknown", ["dataset", "build", "--config", "{ds_zigzag}", "--out", "{ws}/d"], "zigzag"),
    ("build-imu-unknown", ["dataset", "build", "--config", "{ds_imu}", "--out", "{ws}/d"], "bmx999"),
    ("build-config-empty", ["dataset", "build", "--config", "{empty}", "--out", "{ws}/d"], "empty.yaml"),
    ("build-preset-unknown", ["dataset", "build", "--preset", "lunar", "--out", "{ws}/d"], "lunar"),
    ("build-out-is-a-file", ["dataset", "build", "--config", "{ds_ok}", "--out", "{file}"], "file.txt"),
    ("build-out-not-empty", ["dataset", "build", "--config", "{ds_ok}", "--out", "{seq}"], "seq"),
    (
        "build-workers-zero",
        ["dataset", "build", "--config", "{ds_ok}", "--workers", "0", "--out", "{ws}/d"],
        "--workers",
    ),
    (
        "build-executor-unknown",
        ["dataset", "build", "--config", "{ds_ok}", "--executor", "slurm", "--out", "{ws}/d"],
        "slurm",
    ),
    ("info-missing", ["dataset", "info", "{ws}/none"], "none"),
    ("info-a-file", ["dataset", "info", "{file}"], "is a file"),
    ("generate-assets-a-file", ["generate", *BASE, "--assets", "{file}", "--out", "{ws}/s"], "is a file"),
    ("sparsify-sequence-a-file", ["sparsify", "{file}", "--pattern", "uniform", "--points", "9"], "is a file"),
    ("info-not-a-dataset", ["dataset", "info", "{dir}"], "a_dir"),
    ("verify-missing", ["dataset", "verify", "{ws}/none"], "none"),
    ("verify-pairs-negative", ["dataset", "verify", "{dir}", "--pairs", "-1"], "--pairs"),
    ("verify-workers-zero", ["dataset", "verify", "{dir}", "--workers", "0"], "--workers"),
    # train / train-mono
    ("train-config-missing", ["train", "--config", "{ws}/t.yaml"], "t.yaml"),
    ("train-config-folder", ["train", "--config", "{dir}"], "is a folder"),
    ("train-config-empty", ["train", "--config", "{empty}"], "empty.yaml"),
    ("train-batch-negative", ["train", "--config", "{train_batch}"], "batch_size"),
    ("train-resume-not-a-checkpoint", ["train", "--config", "{train_ok}", "--resume", "{hello}"], "hello.ckpt"),
    ("train-out-dir-is-a-file", ["train", "--config", "{train_out_file}"], "file.txt"),
    (
        "train-mono-resume-not-a-checkpoint",
        ["train-mono", "--config", "{mono_cfg}", "--resume", "{hello}"],
        "hello.ckpt",
    ),
    ("train-mono-config-missing", ["train-mono", "--config", "{ws}/m.yaml"], "m.yaml"),
    ("train-mono-config-empty", ["train-mono", "--config", "{empty}"], "empty.yaml"),
    # eval / eval-mono / infer
    ("eval-not-a-checkpoint", ["eval", "--checkpoint", "{hello}", *ON_SEQ, "--out", "{ws}/e"], "hello.ckpt"),
    (
        "eval-dataset-a-file",
        ["eval", "--checkpoint", "none", "--dataset", "visynth:{file}", "--out", "{ws}/e"],
        "file.txt",
    ),
    ("eval-dataset-kind", ["eval", "--checkpoint", "none", "--dataset", "kitti:{seq}", "--out", "{ws}/e"], "kitti"),
    ("eval-device-unknown", ["eval", "--checkpoint", "none", *ON_SEQ, "--device", "tpu9", "--out", "{ws}/e"], "tpu9"),
    ("eval-out-is-a-file", ["eval", "--checkpoint", "none", *ON_SEQ, "--out", "{file}"], "file.txt"),
    (
        "eval-sparse-unknown",
        ["eval", "--checkpoint", "none", *ON_SEQ, "--sparse", "zigzag:9", "--out", "{ws}/e"],
        "zigzag",
    ),
    ("eval-mono-not-a-checkpoint", ["eval-mono", "--checkpoint", "{hello}", *ON_SEQ, "--out", "{ws}/e"], "hello.ckpt"),
    (
        "eval-mono-device-unknown",
        ["eval-mono", "--checkpoint", "{hello}", *ON_SEQ, "--device", "tpu9", "--out", "{ws}/e"],
        "tpu9",
    ),
    ("eval-mono-missing-checkpoint", ["eval-mono", "--checkpoint", "{ws}/m.pt", *ON_SEQ, "--out", "{ws}/e"], "m.pt"),
    ("infer-not-a-checkpoint", ["infer", "--checkpoint", "{hello}", *INFER_IN, "--out", "{ws}/i"], "hello.ckpt"),
    (
        "infer-device-unknown",
        ["infer", "--checkpoint", "{hello}", *INFER_IN, "--device", "tpu9", "--out", "{ws}/i"],
        "tpu9",
    ),
    (
        "infer-image-missing",
        ["infer", "--checkpoint", "{hello}", "--image", "{ws}/x.png", "--sparse", "{sparse_png}", "--out", "{ws}/i"],
        "x.png",
    ),
    ("infer-out-is-a-file", ["infer", "--checkpoint", "{hello}", *INFER_IN, "--out", "{file}"], "file.txt"),
    (
        "infer-sparse-nan",
        [
            "infer",
            "--checkpoint",
            "{hello}",
            "--image",
            "{image}",
            "--sparse",
            "{nan_npy}",
            "--gt-depth",
            "{gt}",
            "--out",
            "{ws}/i",
        ],
        "nan_sparse.npy",
    ),
    (
        "infer-mono-unknown",
        ["infer", "--checkpoint", "{hello}", *INFER_IN, "--mono", "dpt9", "--out", "{ws}/i"],
        "dpt9",
    ),
    (
        "infer-intrinsics-bad",
        ["infer", "--checkpoint", "{hello}", *INFER_IN, "--intrinsics", "1,2", "--out", "{ws}/i"],
        "--intrinsics",
    ),
    (
        "eval-mono-weights-not-a-checkpoint",
        ["eval", "--checkpoint", "none", *ON_SEQ, "--mono", "midas_small:{hello}", "--out", "{ws}/e"],
        "hello.ckpt",
    ),
    ("eval-mono-unknown", ["eval", "--checkpoint", "none", *ON_SEQ, "--mono", "dpt9", "--out", "{ws}/e"], "dpt9"),
    (
        "eval-max-frames-zero",
        ["eval", "--checkpoint", "none", *ON_SEQ, "--max-frames", "0", "--out", "{ws}/e"],
        "--max-frames",
    ),
    (
        "eval-mono-max-frames-zero",
        ["eval-mono", "--checkpoint", "{hello}", *ON_SEQ, "--max-frames", "0", "--out", "{ws}/e"],
        "--max-frames",
    ),
    ("bench-runs-zero", ["bench", "pipeline", "--runs", "0"], "runs"),
    ("bench-device-unknown", ["bench", "pipeline", "--device", "tpu9"], "tpu9"),
    # study / demo
    ("study-config-missing", ["study", "sparsity", "--config", "{ws}/s.yaml"], "s.yaml"),
    ("study-out-is-a-file", ["study", "sparsity", "--config", "{study_out_file}"], "file.txt"),
    ("study-density-zero", ["study", "sparsity", "--config", "{study_density_zero}"], "densities"),
    ("study-device-unknown", ["study", "sparsity", "--config", "{study_device}"], "tpu9"),
    ("study-not-a-checkpoint", ["study", "sparsity", "--config", "{study_checkpoint}"], "hello.ckpt"),
    ("study-out-flag-is-a-file", ["study", "sparsity", "--config", "{study_device}", "--out", "{file}"], "file.txt"),
    ("study-config-empty", ["study", "transfer", "--config", "{empty}"], "empty.yaml"),
    ("demo-out-is-a-file", ["demo", "--out", "{file}", "--profile", "tiny"], "file.txt"),
    ("demo-quick-and-profile", ["demo", "--quick", "--profile", "full", "--out", "{ws}/demo"], "--profile"),
]


def _write_foreign_onnx(path: Path) -> None:
    """A valid ONNX model (one Identity) that is not visynth's: no visynth.* metadata."""
    import onnx
    from onnx import TensorProto, helper

    tensor = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 3, 32, 32]) for n in ("image", "inverse_depth")]
    graph = helper.make_graph(
        [helper.make_node("Identity", ["image"], ["inverse_depth"])], "foreign", [tensor[0]], [tensor[1]]
    )
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), str(path))


def _fill(args, inputs: dict[str, Path], ws: Path) -> list[str]:
    values = {**{k: str(v) for k, v in inputs.items()}, "ws": str(ws)}
    return [a.format(**values) for a in args]


def _refused(args, named, inputs, tmp_path, capsys, monkeypatch):
    """Run the case; assert exit 2, one line naming ``named``, no traceback, no file made or changed."""
    ws = tmp_path / "ws"
    ws.mkdir()
    monkeypatch.chdir(ws)  # a default output name lands here, where it is seen
    before = _tree(inputs["seq"].parent), _tree(ws)
    try:
        done = run_in_process(capsys, *_fill(args, inputs, ws))
    except SystemExit as e:  # argparse's refusals exit from inside the parser
        captured = capsys.readouterr()
        done = subprocess.CompletedProcess(args, e.code, captured.out, captured.err)
    err = done.stderr.strip()
    assert done.returncode == 2, (done.returncode, err[-2000:])
    assert "Traceback" not in done.stderr + done.stdout
    assert len(err.splitlines()) == 1, err
    assert err.startswith("visynth"), err
    assert _fill([named], inputs, ws)[0] in err, err
    assert (_tree(inputs["seq"].parent), _tree(ws)) == before, "a refused command changed files"
    return done


@pytest.mark.parametrize("args, named", [pytest.param(a, n, id=i) for i, a, n in CASES])
def test_bad_input_is_one_line_exit_2_and_nothing_written(args, named, inputs, tmp_path, capsys, monkeypatch):
    _refused(args, named, inputs, tmp_path, capsys, monkeypatch)


def test_the_real_command_exits_2_in_one_line(inputs, tmp_path):
    """One case through a real interpreter: the exit status and stderr are the process's own."""
    done = run_cli("generate", *BASE, "--sparse", "zigzag:150", "--out", tmp_path / "s")
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "zigzag" in done.stderr
    assert not (tmp_path / "s").exists()


@pytest.fixture(scope="module")
def dataset(inputs) -> Path:
    """A built dataset (one sequence of 3 frames, 32x24)."""
    out = inputs["seq"].parent / "dataset"
    summary = build(load_config(inputs["ds_ok"]), out, workers=1, progress=False)
    assert summary.complete == summary.total == 1
    return out


DATASET_CASES = [
    ("info-sheet-folder", ["dataset", "info", "{dataset}", "--sheet", "{dir}"], "is a folder"),
    ("info-sheet-no-extension", ["dataset", "info", "{dataset}", "--sheet", "{ws}/sheet"], "{ws}/sheet"),
    ("info-sheet-under-a-file", ["dataset", "info", "{dataset}", "--sheet", "{file}/sheet.png"], "file.txt"),
    ("info-max-sequences-negative", ["dataset", "info", "{dataset}", "--max-sequences", "-1"], "--max-sequences"),
    ("verify-pairs-zero", ["dataset", "verify", "{dataset}", "--pairs", "0"], "--pairs"),
    ("build-another-config", ["dataset", "build", "--config", "{ds_zigzag}", "--out", "{dataset}"], "zigzag"),
    (
        "export-void-dataset-no-set",
        ["export", "{dataset}", "--format", "void", "--sparse", "x9", "--out", "{ws}/v"],
        "x9",
    ),
    ("export-dataset-not-void", ["export", "{dataset}", "--format", "tum", "--out", "{ws}/v"], "dataset build"),
]


@pytest.mark.slow
@pytest.mark.parametrize("args, named", [pytest.param(a, n, id=i) for i, a, n in DATASET_CASES])
def test_bad_input_on_a_dataset(args, named, inputs, dataset, tmp_path, capsys, monkeypatch):
    done = _refused(args, named, {**inputs, "dataset": dataset}, tmp_path, capsys, monkeypatch)
    assert done.stdout == ""  # nothing printed before the refusal (info's table once came first)
