"""Sparse depth on rendered sequences: the sparsify command, generate --sparse, VOID files and export."""

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import handheld_config, run_cli, run_in_process

from visynth.sim.export import export
from visynth.sim.generate import generate
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.spec import parse_spec
from visynth.sim.sparse.store import read_sparse
from visynth.training.datasets.void import VoidDataset

INDOOR = handheld_config(frames=8, fps=10.0, width=640, height=480, seed=2, sparse=("vins:150:gt", "uniform:500"))


@pytest.fixture(scope="module")
def indoor(tmp_path_factory):
    d = tmp_path_factory.mktemp("sp") / "seq"
    generate(INDOOR, d, progress=False)
    return d


def test_vins_tracks_100_points_on_indoor_frames(indoor):
    stats = json.loads((indoor / "sparse" / "vins_150_gt" / "stats.json").read_text())
    counts = [f["points"] for f in stats["frames"]]
    assert max(counts) <= 150
    assert np.mean(np.array(counts) >= 100) > 0.5, counts


def test_sparse_files_are_void_encoded_and_exact(indoor):
    seq = load_sequence(indoor)
    for name, exact in (("uniform_500_gt", 500), ("vins_150_gt", None)):
        for i in (0, 5):
            raw = cv2.imread(str(indoor / "sparse" / name / "depth" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
            val = cv2.imread(str(indoor / "sparse" / name / "validity" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
            assert raw.dtype == np.uint16 and val.dtype == np.uint16
            assert set(np.unique(val)) <= {0, 256}
            assert np.array_equal(raw > 0, val == 256)
            if exact:
                assert (val == 256).sum() == exact
            depth, valid = read_sparse(indoor, name, i)
            gt = seq[i].depth
            assert np.all(np.abs(depth[valid] - gt[valid]) <= 0.5 / 256 + 1e-6)  # gt source, 1/256 m encoding
    settings = json.loads((indoor / "sparse" / "vins_150_gt" / "settings.json").read_text())
    assert settings["spec"]["pattern"] == "vins" and "ground-truth" in settings["provenance"]
    assert seq.meta["sparse"]["vins_150_gt"]["source"] == "gt"


def test_sparsify_command_report_and_no_texture_frame(indoor, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(indoor, d)
    grey = np.full((480, 640, 3), 128, np.uint8)
    cv2.imwrite(str(d / "image_left" / "000003_left.png"), grey)  # a frame with nothing to track
    # in this process (test_bad_sparse_input runs the command in a real one)
    r = run_in_process(
        capsys, "sparsify", d, "--pattern", "vins", "--points", "150", "--name", "v", "--report", "--quiet"
    )
    assert r.returncode == 0, r.stderr
    assert "no_features: 1" in r.stdout
    stats = json.loads((d / "sparse" / "v" / "stats.json").read_text())
    assert stats["frames"][3]["points"] == 0 and stats["frames"][3]["issues"] == ["no_features"]
    assert (d / "sparse" / "v" / "report" / "statistics.png").is_file()
    assert list((d / "sparse" / "v" / "report" / "overlay").glob("*.png"))
    # a sampler asked for more points than valid pixels: shortfall reported, never padded
    r = run_in_process(capsys, "sparsify", d, "--pattern", "uniform", "--points", "400000", "--quiet")
    assert r.returncode == 0, r.stderr
    st = json.loads((d / "sparse" / "uniform_400000_gt" / "stats.json").read_text())
    f0 = st["frames"][0]
    assert f0["shortfall"] == 400000 - f0["points"] > 0 and "shortfall" in f0["issues"]


def test_bad_sparse_input(indoor, tmp_path, capsys):
    r = run_cli("sparsify", indoor, "--pattern", "sift", "--points", "10")
    assert r.returncode == 2 and "sift" in r.stderr and "Traceback" not in r.stderr
    r = run_in_process(capsys, "sparsify", indoor, "--pattern", "uniform", "--points", "0")
    assert r.returncode == 2 and "points" in r.stderr
    r = run_in_process(capsys, "sparsify", indoor, "--pattern", "grid", "--points", "50", "--source", "triangulated")
    assert r.returncode == 2 and "triangulated" in r.stderr
    r = run_in_process(capsys, "sparsify", tmp_path / "nothing", "--pattern", "uniform", "--points", "5")
    assert r.returncode == 2 and "nothing" in r.stderr
    assert parse_spec("vins:150") == ("vins_150_gt", "vins", 150, "gt")
    generate_args = ("generate", "--frames", "2", "--width", "32", "--height", "24", "--sparse", "vins")
    r = run_in_process(capsys, *generate_args, "--out", tmp_path / "x")
    assert r.returncode == 2 and "PATTERN:POINTS" in r.stderr


def read_void_release(root: Path, release: str, split: str = "test"):
    """A VOID reader written from the dataset's description: list files relative to the release root;
    depth PNGs are uint16 metres x 256; validity maps {0, 256}; K.txt 3x3; absolute_pose 4x4 camera-to-world."""
    lists = {
        k: (root / release / f"{split}_{k}.txt").read_text().split()
        for k in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics", "absolute_pose")
    }
    out = []
    for i in range(len(lists["image"])):
        out.append(
            dict(
                rgb=cv2.imread(str(root / lists["image"][i]))[..., ::-1],
                sparse=cv2.imread(str(root / lists["sparse_depth"][i]), cv2.IMREAD_UNCHANGED).astype(np.float32)
                / 256.0,
                valid=cv2.imread(str(root / lists["validity_map"][i]), cv2.IMREAD_UNCHANGED) == 256,
                gt=cv2.imread(str(root / lists["ground_truth"][i]), cv2.IMREAD_UNCHANGED).astype(np.float32) / 256.0,
                K=np.loadtxt(root / lists["intrinsics"][i]),
                pose=np.loadtxt(root / lists["absolute_pose"][i]),
            )
        )
    return out


def test_void_export_reads_back(indoor, tmp_path):
    export(indoor, "void", tmp_path / "void", sparse="vins_150_gt")
    frames = read_void_release(tmp_path / "void", "void_150")
    seq = load_sequence(indoor)
    assert len(frames) == len(seq)
    for i, f in enumerate(frames):
        sparse, valid = read_sparse(indoor, "vins_150_gt", i)
        assert np.array_equal(f["rgb"], seq[i].rgb)
        assert np.array_equal(f["sparse"], sparse) and np.array_equal(f["valid"], valid)
        assert np.allclose(f["gt"], seq[i].depth, atol=0.5 / 256 + 1e-6)
        assert np.allclose(f["K"], seq.K) and np.allclose(f["pose"], seq.poses[i], atol=1e-8)
    # and the training loader written from the same description agrees

    ds = VoidDataset(tmp_path / "void", density=150, split="test")
    s = ds[2]
    assert np.array_equal(s.sparse_depth_m, frames[2]["sparse"]) and np.allclose(s.K, seq.K)


def test_generate_remakes_sparse_sets_lost_to_a_kill(indoor, tmp_path):
    """A run killed after the frames but before a sparse set: the re-run makes only the missing set."""
    d = tmp_path / "copy"
    shutil.copytree(indoor, d)
    meta = json.loads((d / "meta.json").read_text())
    del meta["sparse"]["uniform_500_gt"]
    (d / "meta.json").write_text(json.dumps(meta))
    shutil.rmtree(d / "sparse" / "uniform_500_gt")
    before = (d / "sparse" / "vins_150_gt" / "stats.json").stat().st_mtime_ns
    cfg = INDOOR
    result = generate(cfg, d, progress=False)
    assert not result.already_complete and result.rendered == 0
    assert (d / "sparse" / "uniform_500_gt" / "depth" / "000007.png").is_file()
    assert (d / "sparse" / "vins_150_gt" / "stats.json").stat().st_mtime_ns == before
    assert generate(cfg, d, progress=False).already_complete


def test_report_on_an_existing_set_and_a_clash(indoor, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(indoor, d)
    # the same recipe again: kept as is
    r = run_in_process(capsys, "sparsify", d, "--pattern", "vins", "--points", "150", "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_in_process(capsys, "sparsify", d, "--pattern", "vins", "--points", "150", "--report", "--quiet")
    assert r.returncode == 0 and (d / "sparse" / "vins_150_gt" / "report" / "statistics.png").is_file()
    r = run_in_process(
        capsys, "sparsify", d, "--pattern", "vins", "--points", "100", "--name", "vins_150_gt", "--quiet"
    )
    assert r.returncode == 2 and "different sparse set" in r.stderr
