import numpy as np
import pytest
import trimesh

from visynth.base.errors import InputError
from visynth.scenes.description import Material, Primitive, Scene, Texture
from visynth.scenes.families import make_scene
from visynth.scenes.geometry import object_sdf, scene_extent, signed_distance
from visynth.scenes.io import load_scene, save_scene, scene_from_dict, scene_to_dict
from visynth.scenes.mesh import load_mesh
from visynth.scenes.textures import draw


@pytest.mark.parametrize("family", ["indoor", "outdoor", "indoor-basic", "outdoor-basic"])
def test_families_round_trip_and_are_seeded(family, tmp_path):
    s = make_scene(family, 7)
    assert scene_from_dict(scene_to_dict(s)) == s
    for ext in ("yaml", "json"):
        save_scene(s, tmp_path / f"s.{ext}")
        assert load_scene(tmp_path / f"s.{ext}") == s
    assert make_scene(family, 7) == s
    assert make_scene(family, 8) != s


def test_indoor_basic_is_void_like():
    for seed in range(5):
        s = make_scene("indoor-basic", seed)
        lo, hi = np.asarray(s.free_space[0]), np.asarray(s.free_space[1])
        room = hi[:2] - lo[:2] + 0.6
        assert np.all(room >= 3.0 - 1e-9) and np.all(room <= 8.0 + 1e-9)
        kinds = {s.material(o.material).texture.kind for o in s.objects}
        assert "flat" in kinds and len(kinds - {"flat"}) >= 2  # plain surfaces and textured ones


@pytest.mark.parametrize("family", ["outdoor", "outdoor-basic"])
def test_outdoor_reaches_beyond_50m(family):
    s = make_scene(family, 0)
    assert scene_extent(s) > 150
    assert any(o.name.startswith("building") for o in s.objects)


def test_sdf_known_values():
    box = Primitive("b", "box", (1.0, 2.0, 3.0), (1.0, 0.0, 0.0))
    assert np.allclose(object_sdf(box, np.array([[3.0, 0, 0], [1.0, 0, 0], [1.0, 5, 0]])), [1.0, -1.0, 3.0])
    sph = Primitive("s", "sphere", (0.5,), (0.0, 0.0, 2.0))
    assert np.allclose(object_sdf(sph, np.array([[0, 0, 0.0]])), [1.5])
    cyl = Primitive("c", "cylinder", (1.0, 1.0))
    assert np.allclose(object_sdf(cyl, np.array([[3.0, 0, 0], [0, 0, 4.0], [0, 0, 0.0]])), [2.0, 3.0, -1.0])


def test_textures_deterministic_and_tile():
    t = Texture("noise", seed=3, resolution=64)
    a = draw(t)
    assert a.shape == (64, 64, 3) and a.dtype == np.uint8
    assert np.array_equal(a, draw(Texture("noise", seed=3, resolution=64)))
    assert not np.array_equal(a, draw(Texture("noise", seed=4, resolution=64)))
    # wrap-around: the first and last columns are close (tileable), unlike two random columns
    edge = np.abs(a[:, 0].astype(int) - a[:, -1].astype(int)).mean()
    mid = np.abs(a[:, 0].astype(int) - a[:, 32].astype(int)).mean()
    assert edge < mid


def test_validation_messages():
    with pytest.raises(InputError, match="shape"):
        Primitive("x", "torus", (1.0,))
    with pytest.raises(InputError, match="undefined material"):
        Scene("s", (Primitive("x", "sphere", (1.0,), material="nope"),), (Material("m"),), (), ((0, 0, 0), (1, 1, 1)))
    with pytest.raises(InputError, match="preset"):
        make_scene("moon", 0)


def test_mesh_import_formats(tmp_path):
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    for ext in ("obj", "ply", "glb"):
        path = tmp_path / f"box.{ext}"
        box.export(path)
        m = load_mesh(path)
        assert np.allclose(m.vertices.max(axis=0) - m.vertices.min(axis=0), [1, 2, 3])
        assert len(m.faces) == 12


def test_mesh_import_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_mesh(tmp_path / "missing.obj")
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat nonsense\n\x00\x01garbage")
    with pytest.raises(InputError, match="bad.ply"):
        load_mesh(bad)
    with pytest.raises(InputError, match="format"):
        load_mesh(tmp_path / "x.fbx")


def test_signed_distance_over_scene():
    s = make_scene("indoor", 1)
    lo, hi = np.asarray(s.free_space[0]), np.asarray(s.free_space[1])
    centre = (lo + hi) / 2
    assert signed_distance(s, centre[None])[0] > 0
    assert signed_distance(s, np.array([[0.0, 0.0, -0.05]]))[0] < 0  # inside the floor slab
