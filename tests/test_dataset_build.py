"""Dataset builds: determinism over workers and executors, resume after SIGKILL, retries and failures,
verify and info. Tiny sequences (32x24, 3 frames, quality fast)."""

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from visynth.sim.camera import PinholeCamera
from visynth.sim.dataset import cli as dataset_cli
from visynth.sim.dataset.build import build
from visynth.sim.dataset.config import load_config
from visynth.sim.dataset.executors import run_sequence
from visynth.sim.dataset.manifest import load_manifest
from visynth.sim.dataset.verify import MAX_MEDIAN_REL_ERROR, check_pair, consistency_problem
from visynth.sim.sequence.meta import read_meta, write_meta
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sequence.writer import write_poses

ROOT = Path(__file__).resolve().parents[1]
TINY = {
    "seed": 5,
    "frames": 3,
    "fps": 10.0,
    "width": 32,
    "height": 24,
    "quality": "fast",
    "attempts": 2,
    "splits": {"train": 0.5, "val": 0.5},
    "families": [
        {"family": "indoor", "scenes": 2, "trajectories": ["handheld"], "imu": ["euroc"], "sparse": ["uniform:10:gt"]}
    ],
}  # two sequences, one per split


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def parser():
    p = argparse.ArgumentParser()
    dataset_cli.register(p.add_subparsers(dest="command"))
    return p


def run_handler(*argv) -> int:
    args = parser().parse_args(["dataset", *map(str, argv)])
    return args.func(args)


def dataset_entry() -> list[str]:
    return ["-m", "visynth", "dataset"]


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


@pytest.fixture(scope="module")
def reference(tiny_config, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ds"
    summary = build(load_config(tiny_config), out, workers=1, progress=False)
    assert (summary.complete, summary.failed, summary.total) == (2, 0, 2)
    return out


def test_layout_and_manifest(reference):
    m = load_manifest(reference)
    assert [r.status for r in m.sequences] == ["complete"] * 2
    assert sorted(m.splits["train"] + m.splits["val"]) == ["indoor_0000", "indoor_0001"]
    assert len(m.splits["train"]) == len(m.splits["val"]) == 1
    for r in m.sequences:
        seq = load_sequence(reference / r.split / r.scene / r.sequence)
        assert len(seq) == r.frames == 3 and seq[0].rgb.shape == (24, 32, 3)
        assert seq.meta["config"]["seed"] == r.seed and r.scene in m.splits[r.split]
        assert (r.files, r.attempts) == (sum(p.is_file() for p in r.path(reference).rglob("*")), 1)
        listed = (reference / "checksums" / r.split / r.scene / f"{r.sequence}.sha256").read_text()
        assert hashlib.sha256(listed.encode()).hexdigest() == r.sha256
        assert set(seq.meta["sparse"]) == {"uniform_10_gt"} and seq.meta["imu"]
    assert m.config_hash and json.loads((reference / "manifest.json").read_text())["config"]["seed"] == 5


def test_two_workers_give_the_same_bytes(reference, tiny_config, tmp_path):
    build(load_config(tiny_config), tmp_path / "ds", workers=2, progress=False)
    assert tree_digest(tmp_path / "ds") == tree_digest(reference)


def test_ray_gives_the_same_bytes(reference, tiny_config, tmp_path):
    pytest.importorskip("ray")
    assert (
        run_handler(
            "build", "--config", tiny_config, "--out", tmp_path / "ds", "--executor", "ray", "--workers", "2", "--quiet"
        )
        == 0
    )
    assert tree_digest(tmp_path / "ds") == tree_digest(reference)


def test_killed_build_resumes_to_the_same_files(reference, tiny_config, tmp_path):
    out = tmp_path / "ds"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.Popen(
        [
            sys.executable,
            *dataset_entry(),
            "build",
            "--config",
            str(tiny_config),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        try:
            if load_manifest(out).counts()["complete"] >= 1:
                break
        except Exception:  # not written yet
            pass
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert load_manifest(out).counts()["complete"] < 2, "the kill should land mid-build"
    before = tree_digest(out)
    time.sleep(1.5)
    assert tree_digest(out) == before, "a worker outlived the killed build and kept writing"
    assert run_handler("build", "--config", tiny_config, "--out", out, "--workers", "2", "--quiet") == 0
    assert tree_digest(out) == tree_digest(reference)  # no frame missing, duplicated or different
    for r in load_manifest(out).sequences:
        assert sorted(p.name for p in (r.path(out) / "image_left").iterdir()) == [f"{i:06d}_left.png" for i in range(3)]
    assert run_handler("verify", out) == 0


def test_failing_sequence_is_retried_then_recorded(tmp_path, capsys):
    broken = tmp_path / "broken.glb"
    broken.write_bytes(b"glTF\x02\x00\x00\x00garbage")  # a real failure: a corrupt mesh fails when the scene loads
    cfg = {
        **TINY,
        "families": [
            {"family": "indoor", "scenes": 1},
            {"family": "indoor", "name": "cluttered", "scenes": 1, "meshes": ["broken.glb"]},
        ],
    }
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "ds"
    assert run_handler("build", "--config", path, "--out", out, "--workers", "2", "--quiet") == 1
    m = {r.scene: r for r in load_manifest(out).sequences}
    assert m["indoor_0000"].status == "complete" and m["indoor_0000"].attempts == 1
    bad = m["cluttered_0000"]
    assert bad.status == "failed" and bad.attempts == 2 and "broken.glb" in bad.error
    capsys.readouterr()
    assert run_handler("info", out) == 0
    text = capsys.readouterr().out
    assert "1 failed sequence" in text and bad.id in text and "broken.glb" in text
    assert run_handler("verify", out) == 2
    err = capsys.readouterr().err
    assert bad.id in err and "failed after 2 attempt" in err and "indoor_0000" not in err
    # a re-run (the retry budget may change; it is not part of the config hash) tries the failed one again
    path.write_text(yaml.safe_dump({**cfg, "attempts": 1}))
    assert run_handler("build", "--config", path, "--out", out, "--workers", "1", "--quiet") == 1
    again = {r.scene: r for r in load_manifest(out).sequences}
    assert again["cluttered_0000"].attempts == 3 and again["indoor_0000"].attempts == 1


def test_info_counts_and_contact_sheet(reference, tmp_path, capsys):
    sheet = tmp_path / "sheet.png"
    assert run_handler("info", reference, "--sheet", sheet) == 0
    text = capsys.readouterr().out
    rows = {line.split()[0]: line.split() for line in text.splitlines()[2:6]}
    assert rows["train"][1:5] == rows["val"][1:5] == ["1", "1", "1", "0"]  # scenes sequences complete failed
    assert rows["total"][6] == "6"  # frames
    assert text.strip().endswith("(2 sequences)")  # every complete sequence, when there are few
    two = cv2.imread(str(sheet))
    assert run_handler("info", reference, "--sheet", tmp_path / "one.png", "--max-sequences", "1") == 0
    one = cv2.imread(str(tmp_path / "one.png"))
    assert two.shape[1] == one.shape[1] and two.shape[0] == 2 * one.shape[0]  # a row per sequence
    assert two.std() > 10


def test_verify_finds_broken_files(reference, tmp_path, capsys):
    ds = tmp_path / "ds"
    shutil.copytree(reference, ds)
    assert run_handler("verify", ds) == 0
    r0, r1 = load_manifest(ds).sequences[:2]
    depth = r0.path(ds) / "depth_left" / "000001_left_depth.npy"
    np.save(depth, np.load(depth) * 1.01)
    (r1.path(ds) / "image_left" / "000002_left.png").unlink()
    capsys.readouterr()
    assert run_handler("verify", ds) == 2
    err = capsys.readouterr().err
    assert f"{r0.id}: checksum mismatch: {r0.id}/depth_left/000001_left_depth.npy" in err
    assert f"{r1.id}: missing files: {r1.id}/image_left/000002_left.png" in err
    # Only the lists that hold something: no empty "extra )" after the missing frame.
    assert "image_left holds 2 frames, expected 3 (missing 000002_left.png)\n" in err


def test_depth_pose_check_fails_on_wrong_geometry(reference, tmp_path):
    r = load_manifest(reference).sequences[0]
    seq = load_sequence(r.path(reference))
    good = [check_pair(seq, k) for k in range(2)]
    assert all(c.informative and c.median_rel_error < 1e-5 for c in good)
    assert consistency_problem(seq, pairs=3) is None
    c = seq.camera
    wrong_focal = PinholeCamera(c.fx * 1.05, c.fy * 1.05, c.cx, c.cy, c.width, c.height)
    assert min(check_pair(seq, k, wrong_focal).median_rel_error for k in range(2)) > MAX_MEDIAN_REL_ERROR
    # frame 1's pose moved 3 cm along its optical axis
    copy = tmp_path / "seq"
    shutil.copytree(r.path(reference), copy)
    poses = seq.poses.copy()
    poses[1, :3, 3] += 0.03 * poses[1, :3, 2]
    write_poses(copy, seq.times, poses)
    problem = consistency_problem(load_sequence(copy), pairs=3)
    assert problem is not None and "disagree" in problem


def test_resume_computes_sparse_sets_an_interruption_left_out(reference, tmp_path):
    """generate() writes status complete before the sparse sets; a kill there must not lose them."""
    ds = tmp_path / "ds"
    shutil.copytree(reference, ds)
    r = load_manifest(ds).sequences[0]
    seq_dir = r.path(ds)
    shutil.rmtree(seq_dir / "sparse" / "uniform_10_gt")
    meta = read_meta(seq_dir)
    del meta["sparse"]
    write_meta(seq_dir, meta)
    assert run_handler("verify", ds) == 2
    outcome = run_sequence(str(ds), r)
    assert outcome.ok and outcome.rendered == 0 and outcome.sha256 == r.sha256
    assert tree_digest(seq_dir) == tree_digest(r.path(reference))
