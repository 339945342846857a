"""A folder of the user's own meshes (3D-FRONT, ShapeNet, Objaverse ... as OBJ/GLB/PLY), scattered into a
world: ``visynth generate --assets DIR``.

An optional ``DIR/assets.yaml`` says, per file (or ``default:`` for all), how to place it::

    default: {placement: floor}
    chair.glb: {category: chair, height_m: 0.85, count: 2}
    mug.obj:   {placement: surface, scale: 0.01, up: z, material: ceramic}
    poster.obj: {placement: wall}

* ``placement``: ``floor`` (stands on the floor or ground), ``surface`` (on a table, desk, cabinet or
  shelf top: a level box top 0.35-1.3 m high with room for it), ``wall`` (against a wall, 0.9-1.6 m up);
* ``scale`` (a factor) or ``height_m`` (scale it to this height); ``up``: the file's up axis, ``y``
  (glTF, ShapeNet, 3D-FRONT; the default) or ``z``; ``count``: copies; ``category``: names the objects;
  ``material``: a ``scenes.materials`` class (default ``plastic``).

A spot is kept only if the mesh's bounding box is clear of everything already in the scene, so placed
meshes never overlap furniture or each other; a mesh that finds no spot in 200 tries is skipped and
counted (``scatter`` returns how many were placed and skipped).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import read_yaml_mapping, require_folder
from visynth.base.seeding import stream
from visynth.scenes.assets import yaw_quat
from visynth.scenes.description import Primitive, Scene, TriangleMesh
from visynth.scenes.geometry import object_corners, object_sdf, signed_distance
from visynth.scenes.materials import LIBRARY, draw_material
from visynth.scenes.mesh import FORMATS, load_mesh

PLACEMENTS = ("floor", "surface", "wall")


@dataclass(frozen=True)
class AssetSpec:
    placement: str = "floor"
    scale: float = 1.0
    height_m: float | None = None
    up: str = "y"
    count: int = 1
    category: str = ""
    material: str = "plastic"

    def __post_init__(self) -> None:
        if self.placement not in PLACEMENTS:
            raise InputError(f"placement {self.placement!r} is unknown; expected one of {', '.join(PLACEMENTS)}")
        if self.up not in ("y", "z"):
            raise InputError(f"up must be y or z, got {self.up!r}")
        if not (isinstance(self.scale, (int, float)) and self.scale > 0):
            raise InputError(f"scale must be a positive number, got {self.scale!r}")
        if self.height_m is not None and not (isinstance(self.height_m, (int, float)) and self.height_m > 0):
            raise InputError(f"height_m must be positive metres, got {self.height_m!r}")
        if not (isinstance(self.count, int) and 0 <= self.count <= 100):
            raise InputError(f"count must be an integer 0-100, got {self.count!r}")
        if self.material not in LIBRARY:
            raise InputError(f"material {self.material!r} is unknown; expected one of {', '.join(sorted(LIBRARY))}")


def read_asset_dir(folder: str | Path) -> list[tuple[Path, AssetSpec]]:
    folder = require_folder(folder, "--assets folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in FORMATS)
    if not files:
        raise InputError(f"{folder}: holds no mesh files (expected {', '.join(FORMATS)})")
    yaml_path = folder / "assets.yaml"
    table = read_yaml_mapping(yaml_path, "assets file") if yaml_path.is_file() else {}
    default = table.pop("default", {}) or {}
    names = {p.name for p in files}
    unknown = sorted(set(table) - names)
    if unknown:
        raise InputError(f"{yaml_path}: {unknown} name no mesh file in {folder}; files: {sorted(names)}")
    out = []
    for p in files:
        entry = table.get(p.name) or {}
        if not isinstance(entry, dict) or not isinstance(default, dict):
            raise InputError(f"{yaml_path}: {p.name}: expected a mapping of placement settings")
        out.append((p, dataclass_from_mapping(AssetSpec, {**default, **entry}, f"{yaml_path}: {p.name}")))
    return out


def _prepared(path: Path, spec: AssetSpec, name: str) -> TriangleMesh:
    """The mesh z-up, scaled, its footprint centred on the origin and its bottom at z = 0."""
    m = load_mesh(path, name=name)
    v = m.vertices.copy()
    if spec.up == "y":
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)  # y up -> z up (a quarter turn about x)
    scale = spec.scale if spec.height_m is None else spec.height_m / max(float(np.ptp(v[:, 2])), 1e-9)
    v *= scale
    lo, hi = v.min(axis=0), v.max(axis=0)
    v -= [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    return replace(m, vertices=v)


def _surfaces(scene: Scene) -> list[tuple[np.ndarray, np.ndarray]]:
    """(lo, hi) of level box tops 0.35-1.3 m up: tables, desks, cabinets, shelves."""
    out = []
    for o in scene.objects:
        if isinstance(o, Primitive) and o.shape == "box" and abs(o.orientation[0]) + abs(o.orientation[1]) < 1e-9:
            c = object_corners(o)
            top = float(c[:, 2].max())
            if 0.35 <= top <= 1.3 and np.prod(np.ptp(c[:, :2], axis=0)) > 0.08:
                out.append((np.array([*c[:, :2].min(axis=0), top]), np.array([*c[:, :2].max(axis=0), top])))
    return out


_PAIRS = np.array([(i, j) for i in range(8) for j in range(i + 1, 8)])


def _solid_samples(scene: Scene) -> np.ndarray:
    """Points on and in every solid of the scene: the corners of each one's bounding box, its centre and
    the midpoints of every pair of corners (edges, face and body diagonals); 37 per object."""
    corners = np.stack([object_corners(o) for o in scene.objects])  # (n, 8, 3)
    mids = (corners[:, _PAIRS[:, 0]] + corners[:, _PAIRS[:, 1]]) / 2
    return np.concatenate([corners, mids, corners.mean(axis=1, keepdims=True)], axis=1).reshape(-1, 3)


def _box_clear(
    scene: Scene, samples: np.ndarray, added: list, mesh: TriangleMesh, position: np.ndarray, yaw: float
) -> bool:
    """The placed mesh's bounding box (a grid through it, 5 cm apart) lies outside every solid: the scene's
    and the meshes ``added`` so far; and no solid of the scene reaches into the box (``samples``,
    ``_solid_samples``: a rail or a leg thinner than the grid's spacing would slip between its points)."""
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    # A grid through the box at most 5 cm apart: where two solids overlap by more, a grid point is in both.
    axes = [np.linspace(a, b, max(3, int(np.ceil((b - a) / 0.05)) + 1)) for a, b in zip(lo, hi)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    g[:, 2] = np.maximum(g[:, 2], 0.01)  # a hair above what it stands on
    c, s = np.cos(yaw), np.sin(yaw)
    pts = np.stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1], g[:, 2]], 1) + position
    d = samples - position  # the scene's samples in the box's frame (turned back by yaw)
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1)
    if np.any(np.all((local > lo + 0.005) & (local < hi - 0.005), axis=1)):
        return False
    if not np.all(signed_distance(scene, pts) > 0.005):
        return False
    return all(np.all(object_sdf(o, pts) > 0.005) for o in added)


def scatter(scene: Scene, folder: str | Path, seed: int) -> tuple[Scene, int, int]:
    """The scene with the folder's meshes placed; returns (scene, placed, skipped)."""
    specs = read_asset_dir(folder)
    rng = stream(seed, "user_assets")
    added: list[TriangleMesh] = []
    materials = list(scene.materials)
    lo, hi = np.asarray(scene.free_space[0]), np.asarray(scene.free_space[1])
    surfaces = _surfaces(scene)
    samples = _solid_samples(scene)
    walls = [o for o in scene.objects if o.name.startswith("wall")]
    placed = skipped = 0
    for k, (path, spec) in enumerate(specs):
        mat = f"user_{k}_{path.stem}"
        materials.append(draw_material(rng, mat, spec.material))
        for j in range(spec.count):
            name = f"{spec.category or 'asset'}_{k}_{j}_{path.stem}"
            mesh = replace(_prepared(path, spec, name), material=mat, source=str(path))
            half = (mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)) / 2
            ok = False
            for _ in range(200):
                yaw = float(rng.uniform(-np.pi, np.pi))
                if spec.placement == "floor":
                    pos = np.array([*rng.uniform(lo[:2] - 0.3, hi[:2] + 0.3), 0.0])
                elif spec.placement == "surface":
                    if not surfaces:
                        break
                    a, b = surfaces[int(rng.integers(len(surfaces)))]
                    pos = np.array([*rng.uniform(a[:2], b[:2]), a[2] + 1e-3])
                else:
                    if not walls:
                        break
                    w = walls[int(rng.integers(len(walls)))]
                    # The wall face towards the room's middle, the mesh's back against it (its +y into the room).
                    inward = np.array([0.0, 0.0, 0.0]) - np.asarray(w.position)
                    axis = int(np.argmin(w.size[:2]))
                    n = np.zeros(3)
                    n[axis] = np.sign(inward[axis]) or 1.0
                    pos = np.asarray(w.position) + n * (w.size[axis] + half[1] + 0.01)
                    other = 1 - axis
                    pos[other] += rng.uniform(-1, 1) * max(w.size[other] - half[0], 0.0)
                    pos[2] = rng.uniform(0.9, 1.6) - half[2]
                    yaw = float(np.arctan2(n[1], n[0]) - np.pi / 2)
                if _box_clear(scene, samples, added, mesh, pos, yaw):
                    added.append(replace(mesh, position=tuple(map(float, pos)), orientation=yaw_quat(yaw)))
                    ok = True
                    break
            placed += ok
            skipped += not ok
    return replace(scene, objects=scene.objects + tuple(added), materials=tuple(materials)), placed, skipped
