"""`visynth generate` with the Blender back-end and with sensor realism: the same layout, seeded, metric."""

import hashlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.sequence.reader import load_sequence

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(preset="indoor", trajectory="handheld", frames=3, fps=10.0, width=48, height=36, seed=5, quality="fast")


def digest(root: Path) -> dict:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_realism_is_seeded_and_makes_depth_holes(tmp_path):
    realism = {
        "photons_at_white": 500,
        "read_noise": 0.01,
        "exposure_time_s": 0.02,
        "motion_blur_samples": 3,
        "depth": {"max_m": 2.5, "far_dropout_start_m": 2.0, "edge_px": 1},
    }
    generate(GenerateConfig(**TINY), tmp_path / "clean", progress=False)
    for name in ("a", "b"):
        generate(GenerateConfig(**TINY, realism=realism), tmp_path / name, progress=False)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    clean, real = load_sequence(tmp_path / "clean"), load_sequence(tmp_path / "a")
    for i in range(3):
        assert (real[i].depth > 0).sum() < (clean[i].depth > 0).sum()
        assert real[i].depth.max() <= 2.5
        kept = real[i].depth > 0
        assert np.array_equal(real[i].depth[kept], clean[i].depth[kept])  # holes, never moved depth
        assert not np.array_equal(real[i].rgb, clean[i].rgb)
    assert real.meta["realism"]["settings"]["photons_at_white"] == 500


def test_bad_engine_and_realism_key_exit_2(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl"}
    base = [sys.executable, "-m", "visynth", "generate", "--frames", "2", "--width", "32", "--height", "24", "--quiet"]
    r = subprocess.run(
        [*base, "--engine", "povray", "--out", str(tmp_path / "x")], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert r.returncode == 2 and "engine" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "r.yaml"
    bad.write_text("photon_count: 3\n")
    r = subprocess.run(
        [*base, "--realism", str(bad), "--out", str(tmp_path / "y")], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert r.returncode == 2 and "photon_count" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="bpy not installed (pip install bpy==5.0.1)")
def test_generate_with_blender_matches_mujoco_depth(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl"}
    args = [
        "--preset",
        "indoor",
        "--frames",
        "2",
        "--fps",
        "10",
        "--width",
        "48",
        "--height",
        "36",
        "--seed",
        "5",
        "--quality",
        "fast",
        "--quiet",
    ]
    for renderer in ("mujoco", "blender"):
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "visynth",
                "generate",
                *args,
                "--renderer",
                renderer,
                "--samples",
                "2",
                "--out",
                str(tmp_path / renderer),
            ],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=600,
        )
        assert r.returncode == 0, r.stderr
    mj, bl = load_sequence(tmp_path / "mujoco"), load_sequence(tmp_path / "blender")
    assert mj.camera == bl.camera and np.array_equal(mj.poses, bl.poses)
    assert bl.meta["renderer"]["name"] == "blender" and bl.meta["renderer"]["samples"] == 2
    for i in range(2):
        both = (mj[i].depth > 0) & (bl[i].depth > 0)
        assert both.mean() > 0.9
        assert np.median(np.abs(mj[i].depth[both] - bl[i].depth[both])) < 2e-3
