"""The import contract (scripts/contract.py, pyproject.toml's [tool.importlinter]): the repository keeps it, and
it breaks on an upward import, on an import between independent siblings and on a cycle between files, the
imports inside functions included."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "scripts" / "contract.py"


def run_contract(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--root", str(root)], capture_output=True, text=True)


def copy_of_repo(dest: Path) -> Path:
    """The files the contract reads: setup.py, pyproject.toml and every package's Python files."""
    for name in ("setup.py", "pyproject.toml"):
        shutil.copyfile(REPO / name, dest / name)
    for folder in ("visynth", "base", "scenes", "sim", "imu_synth", "vio", "training", "eval", "demo"):
        for path in (REPO / folder).rglob("*.py"):
            target = dest / path.relative_to(REPO)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
    return dest


def test_the_repository_keeps_the_contract():
    r = run_contract(REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 kept, 0 broken" in r.stdout and "no import cycle between files" in r.stdout


@pytest.mark.parametrize(
    "folder, module, imported",
    [
        ("base", "upward", "visynth.eval.metrics"),  # base at the bottom imports from near the top
        ("sim", "upward", "visynth.training.losses"),  # sim must not know about training
        ("scenes", "sideways", "visynth.imu_synth.params"),  # independent siblings
        ("vio", "sideways", "visynth.training.align"),
    ],
)
def test_an_import_against_the_layers_breaks_the_contract(tmp_path, folder, module, imported):
    root = copy_of_repo(tmp_path)
    # Inside a function, where the import used to hide from a reader (issue 24: 350 imports sat in functions).
    (root / folder / f"{module}.py").write_text(f"def late():\n    import {imported}\n\n    return {imported}\n")
    r = run_contract(root)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "BROKEN" in r.stdout and f"visynth.{folder}.{module} -> {imported}" in r.stdout


def test_a_cycle_between_files_breaks_the_contract(tmp_path):
    root = copy_of_repo(tmp_path)
    (root / "base" / "cycle_a.py").write_text("import visynth.base.cycle_b\n")
    late = "def late():\n    from visynth.base import cycle_a\n\n    return cycle_a\n"
    (root / "base" / "cycle_b.py").write_text(late)
    r = run_contract(root)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 kept, 0 broken" in r.stdout  # within one layer: only the cycle check sees it
    cycle = "visynth.base.cycle_a -> visynth.base.cycle_b -> visynth.base.cycle_a"
    assert f"import cycle between files: {cycle}" in r.stdout


def test_sparse_depth_imports_gtsam_only_to_triangulate():
    # gtsam (~0.6 s) is the triangulated source's alone: reading recipes and sampling patterns never load it
    code = (
        "import sys, numpy as np\n"
        "from visynth.sim.sparse.sparsify import SparsifySpec, is_recipe\n"
        "from visynth.sim.sparse.depth import Triangulator\n"
        "import visynth.training.sources\n"
        "SparsifySpec('uniform', 10); assert is_recipe('vins:150:triangulated')\n"
        "assert 'gtsam' not in sys.modules\n"
        "Triangulator(np.eye(3), min_age=2, max_views=3, min_parallax_deg=1.0, max_reprojection_px=None)\n"
        "assert 'gtsam' in sys.modules\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_command_starts_without_the_heavy_imports():
    # Imports sit at the top of their modules, so only cli.py's registration keeps `visynth --help` light: each
    # subcommand's module is imported when it runs.
    heavy = ("torch", "lightning", "matplotlib", "mujoco", "bpy", "ray", "transformers", "gtsam")
    code = f"import sys, visynth.cli; visynth.cli.build_parser(); print([m for m in {heavy!r} if m in sys.modules])"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


def test_evaluation_reads_checkpoints_without_importing_lightning(tmp_path):
    # Only training needs Lightning (about 3 s of imports: torchmetrics, torchvision's models); a checkpoint names
    # its version from the installed distribution's metadata instead.
    code = (
        "import importlib.metadata, sys, torch, visynth.eval.run, visynth.training.infer\n"
        "from visynth.training.sml import ScaleMapLearner, read_checkpoint, save_checkpoint\n"
        "model = ScaleMapLearner(encoder_weights=None)\n"
        "path = save_checkpoint(model, sys.argv[1])\n"
        "assert read_checkpoint(path)['pytorch-lightning_version'] == importlib.metadata.version('lightning')\n"
        "print('lightning' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "m.ckpt")], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stdout + r.stderr
