"""Every writer survives SIGKILL at random points: after the resume, no temporary file is left anywhere and
the result is byte-identical to an uninterrupted run.

The kill lands where it hurts most: at a random one of the process's atomic-write commits (``os.replace``),
either just before it (the temporary file is complete, the final name missing) or just after it (the next
file not started). A ``sitecustomize`` on the child's path counts the commits of every process of the job
(dataset workers included) in one shared file and kills the job's whole process group at the chosen one.
Each writer is killed twice at seeded random points, then run to the end.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest

from visynth.base.io import TEMP_MARK
from visynth.sim.generate import GenerateConfig, generate

ROOT = Path(__file__).resolve().parents[1]
GEN = [
    "generate",
    "--preset",
    "indoor",
    "--frames",
    "5",
    "--width",
    "40",
    "--height",
    "30",
    "--fps",
    "10",
    "--seed",
    "5",
    "--quality",
    "fast",
    "--quiet",
]

KILLER = textwrap.dedent("""
    import os, signal
    _at, _counter, _when = int(os.environ["KILL_AT"]), os.environ["KILL_COUNTER"], os.environ["KILL_WHEN"]
    _replace = os.replace

    def replace(src, dst, *args, **kwargs):
        fd = os.open(_counter, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        try:
            os.write(fd, b".")  # O_APPEND: one byte per commit, atomic across processes
            n = os.fstat(fd).st_size
        finally:
            os.close(fd)
        if n == _at and _when == "before":
            os.killpg(os.getpgrp(), signal.SIGKILL)
        _replace(src, dst, *args, **kwargs)
        if n == _at:
            os.killpg(os.getpgrp(), signal.SIGKILL)

    os.replace = replace
""")


def tree_digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".build.lock"
    }


def temp_files(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob(f"*{TEMP_MARK}*"))


def run(args, hook: Path, kill_at: int = 0, when: str = "after") -> tuple[int, int]:
    """Run ``visynth ARGS`` in its own process group; returns (return code, commits it made)."""
    counter = hook / f"commits-{os.urandom(4).hex()}"
    env = {
        **os.environ,
        "MUJOCO_GL": "egl",
        "PYOPENGL_PLATFORM": "egl",
        "PYTHONPATH": str(hook),  # its sitecustomize.py, the kill hook
        "KILL_AT": str(kill_at),
        "KILL_COUNTER": str(counter),
        "KILL_WHEN": when,
    }
    proc = subprocess.run(
        [sys.executable, "-m", "visynth", *map(str, args)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        start_new_session=True,
    )
    commits = counter.stat().st_size if counter.exists() else 0
    assert proc.returncode in (0, -signal.SIGKILL), proc.stderr
    return proc.returncode, commits


@pytest.fixture(scope="module")
def hook(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("hook")
    (d / "sitecustomize.py").write_text(KILLER)
    return d


@pytest.fixture(scope="module")
def sequence(tmp_path_factory) -> Path:
    """A finished sequence for the writers that add to one (imu synth, sparsify)."""
    out = tmp_path_factory.mktemp("base") / "seq"
    generate(
        GenerateConfig(preset="indoor", frames=5, width=40, height=30, fps=10.0, seed=5, quality="fast"),
        out,
        progress=False,
    )
    return out


def dataset_config(tmp: Path) -> Path:
    path = tmp / "tiny.yaml"
    path.write_text(
        "seed: 1\nframes: 3\nfps: 10\nwidth: 32\nheight: 24\nquality: fast\n"
        "splits: {train: 0.5, test: 0.5}\n"
        "families:\n  - {family: indoor, scenes: 2, imu: [euroc], sparse: ['uniform:20']}\n"
    )
    return path


WRITERS = {
    # name: (args given the target folder, does it write into an existing sequence?)
    "generate": (lambda out: [*GEN, "--imu", "euroc", "--sparse", "uniform:30", "--out", out], False),
    "imu synth": (lambda out: ["imu", "synth", out, "--preset", "d455", "--rate", "200"], True),
    "sparsify": (lambda out: ["sparsify", out, "--pattern", "vins", "--points", "40", "--quiet"], True),
    "dataset build": (
        lambda out: [
            "dataset",
            "build",
            "--config",
            dataset_config(out.parent),
            "--out",
            out,
            "--workers",
            "1",
            "--quiet",
        ],
        False,
    ),
}


@pytest.mark.parametrize("writer", list(WRITERS))
def test_killed_writer_resumes_to_the_identical_result(writer, hook, sequence, tmp_path):
    make_args, into_sequence = WRITERS[writer]
    reference, target = tmp_path / "reference" / "out", tmp_path / "killed" / "out"
    for d in (reference, target):
        d.parent.mkdir()
        if into_sequence:
            shutil.copytree(sequence, d)
    rc, commits = run(make_args(reference), hook)
    assert rc == 0 and commits > 3
    rng = np.random.default_rng(zlib.crc32(writer.encode()))  # seeded: a failure reproduces
    killed = 0
    for _ in range(2):
        rc, _ = run(
            make_args(target),
            hook,
            kill_at=int(rng.integers(1, commits + 1)),
            when=str(rng.choice(["before", "after"])),
        )
        killed += rc == -signal.SIGKILL
    assert killed >= 1, "at least the first run must have been killed"
    rc, _ = run(make_args(target), hook)
    assert rc == 0
    assert temp_files(target.parent) == []
    assert tree_digest(target) == tree_digest(reference)
