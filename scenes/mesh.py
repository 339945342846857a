"""Triangle mesh import (OBJ, GLB/GLTF, PLY, STL, OFF) through trimesh."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from visynth.base.errors import InputError
from visynth.base.io import require_file
from visynth.scenes.description import TriangleMesh

FORMATS = (".obj", ".glb", ".gltf", ".ply", ".stl", ".off")


def load_mesh(
    path: str | os.PathLike,
    name: str | None = None,
    material: str = "default",
    position=(0.0, 0.0, 0.0),
    orientation=(0.0, 0.0, 0.0, 1.0),
    scale: float = 1.0,
) -> TriangleMesh:
    """Read a mesh file into one TriangleMesh (a multi-part scene file is merged into one mesh)."""
    path = Path(path)
    if path.is_dir() or path.suffix.lower() in FORMATS:
        require_file(path, "mesh file")
    if path.suffix.lower() not in FORMATS:
        raise InputError(f"{path}: mesh format {path.suffix!r} not supported; expected one of {', '.join(FORMATS)}")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for a corrupt file
        raise InputError(f"{path}: could not parse the mesh ({type(e).__name__}: {e})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"{path}: the file holds no triangles")
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"mesh scale must be positive, got {scale!r}")
    return TriangleMesh(
        name=name or path.stem,
        vertices=np.asarray(loaded.vertices, dtype=np.float64) * scale,
        faces=np.asarray(loaded.faces, dtype=np.int64),
        position=position,
        orientation=orientation,
        material=material,
        source=str(path),
    )
