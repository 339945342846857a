"""The furnished rooms and streets: real dimensions, no overlaps, instance ids per part and whole,
free space clear, determinism, measured albedo ranges."""

import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes.assets import InstanceGroups, Palette, category, furniture, place, whole
from visynth.scenes.description import TEXTURES, Texture
from visynth.scenes.families import make_scene
from visynth.scenes.geometry import object_corners, object_sdf, signed_distance
from visynth.scenes.materials import LIBRARY, draw_material
from visynth.scenes.rooms import ROOM_TYPES, indoor
from visynth.scenes.textures import clear_cache, draw, height
from visynth.sim.generate import GenerateConfig, build_scene, make_trajectory
from visynth.sim.render.base import open_renderer
from visynth.sim.render.mujoco_backend import linear_to_srgb_uint8
from visynth.sim.sparse.trackers import XivoParams, make_tracker


def _top(objs):
    return max(float(object_corners(o)[:, 2].max()) for o in objs)


def test_furniture_has_real_dimensions():
    """Seat, table and desk heights, bed and bookcase sizes in the ranges of Neufert / EN 527 / docs/design.md §7."""
    for seed in range(20):
        rng, pal = stream(seed, "t"), Palette(stream(seed, "p"))
        ch = furniture.chair(rng, pal)
        seat = next(p for p in ch.parts if p.name == "seat")
        assert 0.43 <= seat.position[2] + seat.size[2] <= 0.48 + 1e-9
        t = furniture.table(rng, pal)
        assert 0.72 <= _top(place(t, "t", (0, 0, 0))) <= 0.76 + 1e-9
        d = furniture.desk(rng, pal)
        top = next(p for p in d.parts if p.name == "top")
        assert 0.72 <= top.position[2] + top.size[2] <= 0.76 + 1e-9 and 0.6 <= 2 * top.size[1] <= 0.8
        b = furniture.bed(rng, pal)
        mattress = next(p for p in b.parts if p.name == "mattress")
        assert 0.9 - 1e-9 <= 2 * mattress.size[0] <= 1.8 + 1e-9 and 1.9 - 1e-9 <= 2 * mattress.size[1] <= 2.1 + 1e-9
        bc = furniture.bookcase(rng, pal)
        assert 0.25 <= 2 * bc.half[1] <= 0.4 and sum(p.name.startswith("book_") for p in bc.parts) >= 5
        bar = furniture.breakfast_bar(rng, pal)
        top = next(p for p in bar.parts if p.name == "top")
        assert 0.9 <= top.position[2] + top.size[2] <= 1.05 + 1e-9 and 0.3 - 1e-9 <= 2 * top.size[1] <= 0.45 + 1e-9


def test_kitchen_stools_stand_at_a_breakfast_bar():
    """A kitchen's bar stools stand at a breakfast bar on the wall (0.6 m of edge each), seats below its top,
    not in a row against a bare wall."""
    bars = 0
    for seed in range(16):
        s = indoor(seed, room_type="kitchen")
        tops = [o for o in s.objects if o.name.startswith("breakfast_bar_") and o.name.endswith(".top")]
        seats = [o for o in s.objects if o.name.startswith("stool_") and o.name.endswith(".seat")]
        for top in tops:
            bars += 1
            lo, hi = object_corners(top).min(0), object_corners(top).max(0)
            at = [
                o
                for o in seats
                if np.all(np.asarray(o.position[:2]) > lo[:2] - 0.2)
                and np.all(np.asarray(o.position[:2]) < hi[:2] + 0.2)
            ]
            assert len(at) >= 2 and all(o.position[2] + o.size[1] < lo[2] for o in at), seed
        assert len(seats) <= 3 * len(tops), seed  # every stool is at a bar
    assert bars >= 4


@pytest.mark.parametrize("family", ["indoor", "outdoor"])
def test_worlds_are_seeded_and_clutter_counts(family):
    a, b = make_scene(family, 11), make_scene(family, 11)
    assert a == b and make_scene(family, 12) != a
    assert len(make_scene(family, 11, clutter=3.0).objects) > len(make_scene(family, 11, clutter=0.0).objects)
    with pytest.raises(InputError, match="clutter"):
        make_scene(family, 1, clutter=-1.0)


def test_rooms_have_real_sizes_parts_and_clear_free_space():
    types = set()
    for seed in range(8):
        s = make_scene("indoor", seed)
        lo, hi = np.asarray(s.free_space[0]), np.asarray(s.free_space[1])
        walls = {o.name: o for o in s.objects if o.name.startswith("wall_")}
        W = -2 * (walls["wall_west"].position[0] + walls["wall_west"].size[0])  # the room is centred on x = 0
        D = walls["wall_north"].position[1] - walls["wall_south"].position[1] - 2 * walls["wall_north"].size[1]
        # The camera keeps 0.3-1.0 m from the walls, in the middle of the room.
        assert np.all(lo[:2] >= [-W / 2 + 0.3 - 1e-9, -D / 2 + 0.3 - 1e-9]) and np.all(
            hi[:2] <= [W / 2 - 0.3, D / 2 - 0.3]
        )
        assert np.allclose(lo[:2], -hi[:2]) and np.all(lo[:2] <= [-W / 2 + 1.0, -D / 2 + 1.0])
        assert any(
            rt.width[0] - 1e-9 <= W <= rt.width[1] + 1e-9 and rt.depth[0] - 1e-9 <= D <= rt.depth[1] + 1e-9
            for rt in ROOM_TYPES.values()
        )
        assert 2.4 <= hi[2] + 0.3 <= 3.0 + 1e-9
        wholes = {whole(o.name) for o in s.objects}
        assert len(s.objects) >= 100 and len(wholes) >= 20  # parts and the wholes they belong to
        types |= {w.rsplit("_", 1)[0] for w in wholes}
        # The middle of the room is open: the camera starts there with room to spare.
        centre = (lo + hi) / 2
        centre[2] = 1.4
        grid = np.stack(np.meshgrid(*[np.linspace(-0.3, 0.3, 4)] * 2, [0.0], indexing="ij"), -1).reshape(-1, 3) + centre
        assert np.mean(signed_distance(s, grid) > 0.25) > 0.5
    assert {"bookcase", "cabinet", "door", "window", "plant"} <= types


def test_furniture_does_not_overlap():
    """Things do not interpenetrate: points deep inside each part (a 60 % shrunk copy) lie inside no part
    of another whole."""
    from scipy.spatial.transform import Rotation

    for seed in range(4):
        s = make_scene("indoor", seed)
        parts = [o for o in s.objects if "." in o.name and o.shape == "box" and min(o.size) > 0.02]
        rng = np.random.default_rng(seed)
        pts = np.concatenate(
            [
                Rotation.from_quat(o.orientation).apply(rng.uniform(-0.6, 0.6, (20, 3)) * np.asarray(o.size))
                + np.asarray(o.position)
                for o in parts
            ]
        )
        owner = np.repeat([whole(o.name) for o in parts], 20)
        for other in s.objects:
            if "." not in other.name:
                continue
            inside = (object_sdf(other, pts) < -1e-6) & (owner != whole(other.name))
            assert not inside.any(), (other.name, sorted(set(owner[inside])))


def test_streets_have_real_cross_sections():
    for seed in range(3):
        s = make_scene("outdoor", seed)
        road = next(o for o in s.objects if o.name == "road")
        assert 5.5 <= 2 * road.size[1] <= 7.3 and 160 <= 2 * (road.size[0] - 40) <= 220
        kerb = next(o for o in s.objects if o.name == "kerb_north")
        assert 0.10 <= float(object_corners(kerb)[:, 2].max()) <= 0.15 + 1e-9
        cars = [o for o in s.objects if o.name.startswith("car_") and o.name.endswith(".body")]
        assert cars and all(3.6 <= 2 * o.size[0] <= 4.9 for o in cars)
        assert sum(o.name.startswith("building_") and ".window_" in o.name for o in s.objects) > 50


def test_albedos_in_measured_ranges_and_not_candy():
    """Every library draw stays in its measured range; asphalt stays 0.04-0.12, paint 0.3-0.85, and no
    material is saturated like a candy colour (HSV saturation of the linear albedo < 0.9)."""
    for cls, c in LIBRARY.items():
        lo = np.minimum(c.albedo_lo, c.albedo_hi) - 1e-9
        hi = np.maximum(c.albedo_lo, c.albedo_hi) + 0.06 * 3
        for k in range(10):
            m = draw_material(stream(k, cls), "m", cls, 8)
            a = np.asarray(m.texture.color_a)
            assert np.all(a >= np.maximum(lo - 0.2, 0.005)) and np.all(a <= hi), (cls, a)
            assert 1 - a.min() / a.max() < 0.9, (cls, a)
    for k in range(10):
        assert 0.04 <= max(draw_material(stream(k), "a", "asphalt", 8).texture.color_a) <= 0.13
        assert 0.3 <= max(draw_material(stream(k), "p", "plaster", 8).texture.color_a) <= 0.85


def _fast_corners_per_10k(cls: str, seed: int, distance_m: float = 2.0, fx: float = 514.0) -> float:
    """FAST corners (threshold 20, the xivo tracker's) per 10 000 pixels on a flat patch of library class ``cls``
    as a 640x480 D435i (fx 514 px) sees it from ``distance_m``, sRGB as MuJoCo shows it, lit to 80 %."""
    import cv2

    m = draw_material(stream(seed, "fast", cls), "m", cls, 256)
    grey = cv2.cvtColor(linear_to_srgb_uint8(draw(m.texture) / 255.0), cv2.COLOR_RGB2GRAY).astype(np.float32) * 0.8
    scale = (m.texture.period_m / 256) / (distance_m / fx)  # image pixels per texel
    reps = int(np.ceil(200 / (256 * scale))) + 1
    patch = cv2.resize(np.tile(grey, (reps, reps)), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)[:200, :200]
    return len(cv2.FastFeatureDetector_create(threshold=20).detect(patch.astype(np.uint8))) / patch.size * 1e4


def test_textures_have_detail_at_the_scale_a_corner_detector_sees():
    """Carpet flecks, tile speckle and grout, wallpaper prints, book and box print, a brick's spots and shades,
    a fabric's check or print give a FAST detector corners at room distances (real surfaces have texture at
    every scale); painted plaster stays plain, as real walls."""
    for cls in ("carpet", "tiles", "wallpaper", "paper", "book", "brick"):
        assert np.mean([_fast_corners_per_10k(cls, k) for k in range(8)]) > 20, cls
    for cls in ("plaster", "paint_tinted"):
        assert np.mean([_fast_corners_per_10k(cls, k) for k in range(8)]) < 1, cls
    # Bedding and upholstery: most carry a woven check or a print, which a camera at 2 m sees corners on
    # (dark ones fewer); a plain weave is below a pixel there and shows none.
    fabric = np.array([_fast_corners_per_10k(cls, k) for cls in ("fabric", "fabric_colour") for k in range(12)])
    assert np.mean(fabric > 20) >= 0.25 and np.mean(fabric < 1) >= 0.25


def test_category_names_what_an_object_or_material_is():
    """An object's category is its asset's kind without the world's number, every wall of the room's shell is
    "wall", and a material's category is its library class (or "art", a picture's own)."""
    assert category("chair_3.leg_0") == "chair" and category("wall_shelf_2.board") == "wall_shelf"
    assert category("wall_south") == category("wall_shared_lintel") == category("wall_4") == "wall"
    assert category("floor") == "floor" and category("wood_floor_0") == "wood_floor"
    s = indoor(3)
    assert {category(m.name) for m in s.materials} <= set(LIBRARY) | {"art"}  # (pictures: each its own collage)
    walls = [o for o in s.objects if category(o.name) == "wall"]
    assert {o.name for o in walls} >= {"wall_north", "wall_south", "wall_east", "wall_west"}
    assert all("." not in o.name for o in walls)  # no asset's part is taken for the shell


def test_instance_groups_by_kind_and_by_whole_object():
    """InstanceGroups: instance id k is object k-1; two ids share a kind when category and material class agree,
    and an object index when they are parts of one asset; the background is index 0 of both."""
    scene = indoor(3)
    surfaces = InstanceGroups.of(scene)
    assert len(surfaces.kind_of) == len(surfaces.object_of) == len(scene.objects) + 1
    assert surfaces.kinds[surfaces.kind_of[0]] == "background" and surfaces.object_of[0] == 0
    for k, o in enumerate(scene.objects, start=1):
        assert surfaces.kinds[surfaces.kind_of[k]] == f"{category(o.name)}: {category(o.material)}"
    owners = np.array([whole(o.name) for o in scene.objects])
    same = owners[:, None] == owners[None, :]
    np.testing.assert_array_equal(surfaces.object_of[1:, None] == surfaces.object_of[None, 1:], same)
    assert 0 not in surfaces.object_of[1:] and same.sum() > len(owners)  # some assets have several parts


def test_a_brick_face_reflects_the_measured_brick_albedo():
    """The brick class's base is its pits' colour; the face, which covers most of a tile, is the measured
    brick albedo (physicallybased.info: 0.24, 0.13, 0.08; the library's range 0.16-0.32 in red)."""
    for k in range(8):
        m = draw_material(stream(k, "brick face"), "m", "brick", 256)
        face = np.median(draw(m.texture).reshape(-1, 3) / 255.0, axis=0)
        assert 0.16 - 0.03 <= face[0] <= 0.32 + 0.03 and face[0] > face[1] > face[2], face


def test_furniture_order_is_drawn_and_pictures_hang_above_low_furniture():
    """The room's program after its main piece comes in a drawn order (different rooms of one type start their
    walls differently), and pictures hang over chests and sofas (never lower than 8 cm above what stands there)."""
    seconds, over = set(), 0
    for seed in range(12):
        s = indoor(seed, room_type="living_room")
        shared = [o.position[0] for o in s.objects if o.name == "wall_shared_a"]  # a second room beyond it
        beyond = shared[0] if shared else np.inf
        wholes = list(dict.fromkeys(whole(o.name) for o in s.objects if "." in o.name and o.position[0] < beyond))
        kinds = [w.rsplit("_", 1)[0] for w in wholes]
        # (chairs also stand at the middle table, so they do not tell the program's order)
        program = [k for k in kinds if k in ROOM_TYPES["living_room"].furniture and k != "chair"]
        assert program[0] == "sofa"
        seconds.add(program[1])
        boxes = {}
        for o in s.objects:
            if "." in o.name:
                c = object_corners(o)
                lo, hi = boxes.get(whole(o.name), (c.min(0), c.max(0)))
                boxes[whole(o.name)] = (np.minimum(lo, c.min(0)), np.maximum(hi, c.max(0)))
        for name, (lo, hi) in boxes.items():
            if not name.startswith("picture_"):
                continue
            for other, (lo2, hi2) in boxes.items():
                if other.split("_")[0] in ("cabinet", "sofa", "armchair", "bookcase", "side_table", "plant"):
                    if np.all(lo[:2] < hi2[:2]) and np.all(hi[:2] > lo2[:2]):  # the picture hangs over it
                        assert lo[2] >= hi2[2] + 0.08 - 1e-9, (seed, name, other)
                        over += 1
    assert len(seconds) > 2 and over > 0


@pytest.mark.parametrize("resolution", [16, 64, 256])
def test_every_texture_kind_draws_finite_mixes_of_its_two_colours(resolution):
    """Any tile size, even one below a kind's first noise octave: the image lies between the two colours
    (a mix w in [0, 1] of color_a and color_b, to the rounding of 8 bits) and the height field in [0, 1]."""
    clear_cache()
    a, b = (0.1, 0.5, 0.2), (0.7, 0.3, 0.9)
    for kind in TEXTURES:
        tex = Texture(kind, color_a=a, color_b=b, seed=3, resolution=resolution)
        rgb, h = draw(tex).astype(float), height(tex)
        assert rgb.shape == (resolution, resolution, 3) and np.isfinite(h).all() and 0 <= h.min() <= h.max() <= 1
        lo, hi = 255 * np.minimum(a, b) - 0.5, 255 * np.maximum(a, b) + 0.5
        assert (rgb >= lo).all() and (rgb <= hi).all(), kind


def test_trackers_on_a_furnished_room_reach_void_and_vins_counts():
    """The issue's tracker acceptance on one furnished room (seed 3, the row of bench/realism.py
    --tracker-frames 45: a 1.5 s hand-held clip at 30 Hz, 640x480, the D435i's 63.8 degrees): `xivo`
    reaches VOID's cap of 1500 points once its tracks are old enough to report, and `vins` holds its 150 on
    more than half the frames. A room of plain walls would give neither (the bench measures every seed)."""
    fx = 320.0 / np.tan(np.radians(63.8) / 2)
    cfg = GenerateConfig(
        preset="indoor", trajectory="handheld", frames=45, fps=30.0, width=640, height=480, seed=3, fx=fx
    )
    scene = build_scene(cfg)
    traj = make_trajectory(cfg, scene)
    K = cfg.camera().K
    vins, xivo = make_tracker("vins", {"max_features": 150}, K), make_tracker("xivo", {"max_features": 1500}, K)
    r = open_renderer("mujoco", scene, cfg.camera(), cfg.render_settings())
    counts = []
    try:
        for T in traj.poses(traj.t_start + np.arange(cfg.frames) / cfg.fps):
            rgb = r.render(T).rgb
            counts.append((len(vins.track(rgb)), len(xivo.track(rgb))))
    finally:
        r.close()
    vins_n, xivo_n = np.array(counts).T
    assert np.all(xivo_n[: XivoParams.min_track_age - 1] == 0)  # the warm-up: no track is old enough yet
    assert xivo_n.max() == 1500
    assert np.mean(vins_n >= 150) > 0.5
