"""`visynth generate --assets DIR`: a folder of meshes placed on floors, surfaces and walls, never overlapping."""

import numpy as np
import pytest
import trimesh
import yaml

from visynth.base.errors import InputError
from visynth.scenes.families import make_scene
from visynth.scenes.geometry import object_corners, signed_distance
from visynth.scenes.user_assets import read_asset_dir, scatter


def _folder(tmp_path, table):
    trimesh.creation.box(extents=(0.4, 0.9, 0.5)).export(tmp_path / "crate.glb")  # y up: 0.9 m tall
    trimesh.creation.cylinder(radius=0.04, height=0.1).export(tmp_path / "mug.obj")  # z up
    (tmp_path / "assets.yaml").write_text(yaml.safe_dump(table))
    return tmp_path


def test_assets_are_placed_where_asked_and_clear(tmp_path):
    d = _folder(
        tmp_path,
        {
            "crate.glb": {"category": "crate", "count": 3},
            "mug.obj": {"placement": "surface", "up": "z", "count": 2, "material": "ceramic"},
        },
    )
    base = make_scene("indoor", 3)
    scene, placed, skipped = scatter(base, d, 3)
    assert placed + skipped == 5 and placed >= 4
    new = scene.objects[len(base.objects) :]
    for o in new:
        c = object_corners(o)
        if o.name.startswith("crate"):
            assert np.isclose(np.ptp(c[:, 2]), 0.9) and np.isclose(c[:, 2].min(), 0.0)  # y-up file stood upright
        else:
            assert 0.35 <= c[:, 2].min() <= 1.3  # on a table / cabinet / desk top
        inner = c.mean(axis=0) + (c - c.mean(axis=0)) * 0.9
        assert np.all(signed_distance(base, inner) > 0)  # clear of the room's solids
    assert scatter(base, d, 3)[0] == scene  # seeded


def test_bad_asset_folders_name_the_problem(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_asset_dir(tmp_path / "nope")
    with pytest.raises(InputError, match="no mesh files"):
        read_asset_dir(tmp_path)
    d = _folder(tmp_path, {"chair.glb": {}})
    with pytest.raises(InputError, match="chair.glb"):
        read_asset_dir(d)
    _folder(tmp_path, {"mug.obj": {"placement": "ceiling"}})
    with pytest.raises(InputError, match="placement"):
        read_asset_dir(d)
