"""Scene <-> plain dict <-> YAML / JSON. The dict form is what meta.json and scene files hold."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import atomic_write
from visynth.scenes.description import Light, Material, Primitive, Scene, Texture, TriangleMesh


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _object_to_dict(obj: Primitive | TriangleMesh) -> dict:
    if isinstance(obj, TriangleMesh):
        d = {f.name: getattr(obj, f.name) for f in fields(obj)}
        d["type"] = "mesh"
    else:
        d = asdict(obj)
        d["type"] = "primitive"
    return _plain(d)


def scene_to_dict(scene: Scene) -> dict:
    return {
        "name": scene.name,
        "family": scene.family,
        "seed": scene.seed,
        "free_space": _plain(scene.free_space),
        "sky_color": list(scene.sky_color),
        "ambient": scene.ambient,
        "materials": [_plain(asdict(m)) for m in scene.materials],
        "lights": [_plain(asdict(li)) for li in scene.lights],
        "objects": [_object_to_dict(o) for o in scene.objects],
    }


def scene_from_dict(d: dict) -> Scene:
    if not isinstance(d, dict):
        raise InputError("a scene file holds a mapping with name, objects, materials, lights, free_space")
    d = dict(d)
    try:
        materials = []
        for m in d.pop("materials", []):
            m = dict(m)
            m["texture"] = dataclass_from_mapping(Texture, m.get("texture", {}), f"material {m.get('name')!r} texture")
            materials.append(dataclass_from_mapping(Material, m, "material"))
        lights = [dataclass_from_mapping(Light, li, "light") for li in d.pop("lights", [])]
        objects = []
        for o in d.pop("objects"):
            o = dict(o)
            kind = o.pop("type", "primitive")
            if kind == "mesh":
                o["vertices"] = np.asarray(o["vertices"], dtype=np.float64)
                o["faces"] = np.asarray(o["faces"], dtype=np.int64)
                objects.append(dataclass_from_mapping(TriangleMesh, o, f"mesh {o.get('name')!r}"))
            elif kind == "primitive":
                objects.append(dataclass_from_mapping(Primitive, o, f"object {o.get('name')!r}"))
            else:
                raise InputError(f"object {o.get('name')!r}: type {kind!r} is unknown; expected primitive or mesh")
        fs = d.pop("free_space")
        return dataclass_from_mapping(
            Scene,
            {
                **d,
                "objects": objects,
                "materials": materials,
                "lights": lights,
                "free_space": (tuple(fs[0]), tuple(fs[1])),
            },
            "scene",
        )
    except KeyError as e:
        raise InputError(f"scene description is missing {e.args[0]!r}") from None


def save_scene(scene: Scene, path: str | os.PathLike) -> None:
    path = Path(path)
    d = scene_to_dict(scene)
    atomic_write(path, json.dumps(d, indent=1) if path.suffix == ".json" else yaml.safe_dump(d, sort_keys=False))


def load_scene(path: str | os.PathLike) -> Scene:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: scene file not found")
    try:
        d = json.loads(path.read_text()) if path.suffix == ".json" else yaml.safe_load(path.read_text())
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise InputError(f"{path}: not a valid scene file ({type(e).__name__}: {e})") from None
    try:
        return scene_from_dict(d)
    except InputError as e:
        raise InputError(f"{path}: {e}") from None
