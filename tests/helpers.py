"""What several test files share: the `visynth` command in a subprocess or in this process, small generated
sequences, and a small camera with rigid poses."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.cli import main
from visynth.sim.generate import GenerateConfig, generate

ROOT = Path(__file__).resolve().parents[1]


# A small pinhole camera and rigid poses for the analytic temporal tests (warps, TAE, window GA).
H, W = 48, 64
K = np.array([[40.0, 0, 31.5], [0, 40.0, 23.5], [0, 0, 1]])


def pose(rotation_deg=(0.0, 0.0, 0.0), translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("xyz", rotation_deg, degrees=True).as_matrix()
    out[:3, 3] = translation
    return out


def run_cli(*args, timeout: float = 300) -> subprocess.CompletedProcess:
    """`python -m visynth ARGS` from the checkout, offscreen MuJoCo; stdout and stderr captured as text."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    return subprocess.run(
        [sys.executable, "-m", "visynth", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=timeout,
    )


def run_in_process(capsys, *args) -> subprocess.CompletedProcess:
    """The command in this process (visynth.cli.main: an InputError becomes one message and status 2), with
    its output captured by pytest's ``capsys``: the same code as ``run_cli`` without a new interpreter's imports
    (seconds each). Keep one ``run_cli`` case per command for the real process's exit status."""
    capsys.readouterr()
    status = main(list(map(str, args)))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(args, status, captured.out, captured.err)


def handheld_config(**settings) -> GenerateConfig:
    """A fast MuJoCo indoor sequence along handheld motion; ``settings`` are GenerateConfig fields."""
    return GenerateConfig(**{"preset": "indoor", "trajectory": "handheld", "quality": "fast", **settings})


def generated(folder: Path, **settings) -> Path:
    """``folder`` holding the ``handheld_config(**settings)`` sequence."""
    generate(handheld_config(**settings), folder, progress=False)
    return folder
