"""The Blender back-end. Tests that render need bpy (optional: pip install bpy==5.0.1) and are skipped
without it; geometry, camera and bad-input tests run everywhere. Images are tiny and Cycles takes 1-4
samples, so the whole file renders in well under a minute on 2 CPU cores."""

import importlib.util
import os
import sys

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.cli import main
from visynth.scenes.description import Light, Material, Primitive, Scene, Texture, TriangleMesh
from visynth.scenes.families import make_scene
from visynth.scenes.lighting import blackbody_rgb
from visynth.sim.camera import PinholeCamera
from visynth.sim.frames import look_at, make_pose
from visynth.sim.motion import MotionSettings, generate_trajectory
from visynth.sim.realism import linear_to_srgb_uint8, srgb_to_linear
from visynth.sim.render import blender_backend as bb
from visynth.sim.render.base import RenderSettings, open_renderer


def have_bpy() -> bool:
    try:
        return importlib.util.find_spec("bpy") is not None  # without importing it: Blender starts on import
    except ValueError:  # sys.modules["bpy"] is None: hidden on purpose
        return False


HAVE_BPY = have_bpy()
needs_bpy = pytest.mark.skipif(
    not HAVE_BPY, reason="bpy is not installed (pip install bpy==5.0.1): the Blender back-end is optional"
)
WALL_X = 3.0
FORWARD = make_pose(look_at(np.zeros(3), [1.0, 0, 0]), np.zeros(3))


def plane_scene(texture=None, light=None, ambient=0.3):
    return Scene(
        "plane",
        (
            Primitive("wall", "box", (0.05, 20, 20), (WALL_X + 0.05, 0, 0), material="m"),
            Primitive("ball", "sphere", (0.05,), (2.0, 0.3, -0.2), material="m2"),
        ),
        (Material("m", texture or Texture("checker", period_m=0.5)), Material("m2")),
        (light or Light("directional"),),
        ((-1, -1, -1), (1, 1, 1)),
        ambient=ambient,
    )


def analytic_plane_depth(camera, T):
    u, v = camera.pixel_grid()
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1)
    return (WALL_X - T[0, 3]) / (rays @ T[:3, :3].T)[..., 0]


def render_once(scene, camera, T, **settings):
    r = open_renderer("blender", scene, camera, RenderSettings(**{"samples": 1, **settings}))
    try:
        return [r.render(t) for t in T] if isinstance(T, list) else r.render(T)
    finally:
        r.close()


# ---------------------------------------------------------------- everywhere (no bpy needed)


@pytest.mark.parametrize("shape,size", [("box", (0.3, 0.2, 0.1)), ("sphere", (0.4,)), ("cylinder", (0.25, 0.5))])
def test_tessellation_lies_on_the_solid_faces_outward_uvs_in_metres(shape, size):
    obj = Primitive("o", shape, size)
    m = bb.surface_mesh(obj)
    v = m.vertices
    if shape == "box":
        assert np.allclose(np.abs(v).max(axis=0), size) and np.all(np.isclose(np.abs(v), size).any(axis=1))
    elif shape == "sphere":
        assert np.allclose(np.linalg.norm(v, axis=1), size[0])
    else:
        r, h = size
        on_side = np.isclose(np.linalg.norm(v[:, :2], axis=1), r)
        assert np.all(on_side | np.isclose(np.abs(v[:, 2]), h))
    tri = v[m.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = tri.mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", n, centre) > 0)  # counter-clockwise seen from outside
    area3d = 0.5 * np.linalg.norm(n, axis=1).sum()
    if shape == "box":
        exact = 8 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2])
    elif shape == "sphere":
        exact = 4 * np.pi * size[0] ** 2
    else:
        exact = 2 * np.pi * size[0] * 2 * size[1] + 2 * np.pi * size[0] ** 2
    assert np.isclose(area3d, exact, rtol=0.01)
    # UVs are surface metres: flat faces map isometrically (same edge lengths in UV and in 3-D).
    flat = ~m.smooth
    e3 = np.linalg.norm(np.diff(tri[flat], axis=1, append=tri[flat][:, :1]), axis=2)
    e2 = np.linalg.norm(np.diff(m.uv_m[flat], axis=1, append=m.uv_m[flat][:, :1]), axis=2)
    assert np.allclose(e2, e3)
    if shape == "sphere":  # along the equator one lap is 2 pi r metres of texture
        uv = m.uv_m[:, :, 0]
        assert np.isclose(uv.max() - uv.min(), 2 * np.pi * size[0])


def test_imported_mesh_is_box_mapped_in_metres():
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0], [0, 0, 1.0]])
    mesh = TriangleMesh("t", v, np.array([[0, 2, 1], [0, 1, 3]]))
    m = bb.surface_mesh(mesh)
    assert np.allclose(m.uv_m[0], v[[0, 2, 1]][:, :2]) and np.allclose(m.uv_m[1], v[[0, 1, 3]][:, [0, 2]])


def test_camera_parameters_from_K():
    centred = bb.camera_params(PinholeCamera(50.0, 50.0, 31.5, 23.5, 64, 48))
    assert centred.shift_x == 0 and centred.shift_y == 0 and np.isclose(centred.lens_mm, 50.0 * 36.0 / 64)
    p = bb.camera_params(PinholeCamera(60.0, 40.0, 20.0, 30.0, 64, 48))
    assert np.isclose(p.shift_x, (31.5 - 20.0) / 64) and np.isclose(p.shift_y, (30.0 - 23.5) * 1.5 / 64)
    assert (
        np.isclose(p.pixel_aspect_y / p.pixel_aspect_x, 60.0 / 40.0) and min(p.pixel_aspect_x, p.pixel_aspect_y) == 1.0
    )


def test_bpy_missing_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "bpy", None)  # makes `import bpy` fail as if it were not installed
    with pytest.raises(InputError, match=r"pip install bpy==5\.0\.1"):
        open_renderer("blender", plane_scene(), PinholeCamera(40.0, 40.0, 32.0, 24.0, 64, 48))


def test_cli_without_bpy_exits_2_with_the_install_command(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "bpy", None)
    argv = [
        "generate",
        "--renderer",
        "blender",
        "--frames",
        "1",
        "--width",
        "32",
        "--height",
        "24",
        "--out",
        str(tmp_path / "seq"),
        "--quiet",
    ]
    assert main(argv) == 2
    assert "pip install bpy==5.0.1" in capsys.readouterr().err


def test_unknown_engine_is_one_clear_input_error():
    with pytest.raises(InputError, match=r"engine 'povray' is unknown; expected one of cycles, eevee, workbench"):
        open_renderer(
            "blender", plane_scene(), PinholeCamera(40.0, 40.0, 32.0, 24.0, 64, 48), RenderSettings(engine="povray")
        )


# ---------------------------------------------------------------- rendering (bpy)


@needs_bpy
def test_depth_is_metric_on_a_plane_head_on_and_oblique():
    camera = PinholeCamera(90.0, 90.0, 41.3, 27.8, 80, 60)
    scene = plane_scene()
    poses = []
    for yaw, pitch in ((0.0, 0.0), (35.0, 12.0), (-50.0, -20.0)):
        R = Rotation.from_euler("zy", [yaw, -pitch], degrees=True).as_matrix() @ look_at(np.zeros(3), [1.0, 0, 0])
        poses.append(make_pose(R, np.array([0.1, -0.2, 0.05])))
    frames = render_once(scene, camera, poses)
    for T, frame in zip(poses, frames):
        wall = frame.instance == scene.instance_id("wall")
        assert wall.sum() > 0.8 * wall.size
        err = np.abs(frame.depth[wall] - analytic_plane_depth(camera, T)[wall])
        assert err.max() < 1e-3
        assert frame.depth.dtype == np.float32 and frame.instance.dtype == np.int32
        assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (60, 80, 3)


@needs_bpy
@pytest.mark.parametrize(
    "fx,fy,cx,cy,W,H",
    [(100.0, 100.0, 70.3, 41.7, 128, 96), (100.0, 100.0, 50.1, 60.2, 128, 96), (90.0, 120.0, 30.2, 70.9, 64, 112)],
)
def test_a_small_sphere_lands_at_its_projected_pixel(fx, fy, cx, cy, W, H):
    scene = plane_scene()
    camera = PinholeCamera(fx, fy, cx, cy, W, H)
    frame = render_once(scene, camera, FORWARD)
    vv, uu = np.nonzero(frame.instance == scene.instance_id("ball"))
    (u, v), _ = camera.project(FORWARD[:3, :3].T @ np.array([2.0, 0.3, -0.2]))
    assert len(uu) > 12  # a 2.5 px radius disc
    assert abs(uu.mean() - u) < 0.35 and abs(vv.mean() - v) < 0.35
    wall = frame.instance == scene.instance_id("wall")  # fx != fy and portrait images are exact too
    assert np.abs(frame.depth[wall] - analytic_plane_depth(camera, FORWARD)[wall]).max() < 1e-3


@pytest.fixture(scope="module")
def room_renders():
    """The same room, poses and K rendered by MuJoCo and by Cycles: (mujoco frames, cycles frames)."""
    scene = make_scene("indoor", 3)
    traj = generate_trajectory(scene, MotionSettings("handheld", 3.0), 3)
    poses = list(traj.poses(np.linspace(traj.t_start, traj.t_end, 3)))
    camera = PinholeCamera(34.0, 34.0, 30.6, 25.1, 64, 48)
    blender = render_once(scene, camera, poses, samples=2)
    r = open_renderer("mujoco", scene, camera, RenderSettings("fast"))
    try:
        mujoco = [r.render(T) for T in poses]
    finally:
        r.close()
    return mujoco, blender


def mean_luminance(rgb: np.ndarray) -> float:
    """Mean Rec. 709 luma of an 8-bit sRGB image, in [0, 1] (docs/design.md §7: real rooms about 0.42)."""
    return float((rgb.astype(np.float64) / 255.0 @ [0.2126, 0.7152, 0.0722]).mean())


@needs_bpy
def test_cycles_exposure_is_near_mujocos(room_renders):
    """Not washed out: the Cycles frame's mean luminance within a factor 1.5 of MuJoCo's, the same lights.
    (Before issue 14's metered exposure: MuJoCo 0.24-0.25, Cycles 0.62-0.63 with 15% of pixels clipped.)"""
    for a, b in zip(*room_renders):
        assert mean_luminance(a.rgb) / 1.5 < mean_luminance(b.rgb) < mean_luminance(a.rgb) * 1.5


@needs_bpy
def test_parity_with_mujoco_on_a_room(room_renders):
    """Same scene, poses and K: depth within 2 mm (median, away from edges), the same valid pixels."""
    for a, b in zip(*room_renders):
        edge = np.zeros(a.depth.shape, bool)
        for f in (a, b):
            edge |= ndimage.maximum_filter(f.instance, 3) != ndimage.minimum_filter(f.instance, 3)
            edge |= ndimage.maximum_filter(f.depth, 3) - ndimage.minimum_filter(f.depth, 3) > 0.05 * f.depth
        inner = ~edge
        assert inner.mean() > 0.1
        assert np.array_equal(a.depth[inner] > 0, b.depth[inner] > 0)
        assert np.array_equal(a.instance[inner], b.instance[inner])
        both = inner & (a.depth > 0)
        assert np.median(np.abs(a.depth - b.depth)[both]) < 2e-3
        assert not np.array_equal(a.rgb, b.rgb)


@needs_bpy
def test_texture_repeats_every_period_in_world_metres_like_mujoco():
    """A checker floor seen from 3 m above with fx = 60: one tile of 0.4 m spans 8 pixels in both renderers."""
    floor = Primitive("floor", "box", (20, 20, 0.05), (0, 0, -0.05), material="s")
    tex = Texture("checker", (0.9, 0.9, 0.9), (0.1, 0.1, 0.1), period_m=0.4)
    scene = Scene(
        "t",
        (floor,),
        (Material("s", tex),),
        (Light("directional", intensity=0.5),),
        ((-1, -1, -1), (1, 1, 1)),
        ambient=0.2,
    )
    camera = PinholeCamera(60.0, 60.0, 63.5, 63.5, 128, 128)
    down = make_pose(look_at(np.zeros(3), [0, 0, -1.0], up=(0, 1, 0)), np.array([0, 0, 3.0]))

    def tile_px(rgb):
        g = rgb[..., 0].astype(float)
        F = np.abs(np.fft.fft2(g - g.mean()))
        ky, kx = np.unravel_index(np.argmax(F), F.shape)
        return 128 / min(kx, 128 - kx), 128 / min(ky, 128 - ky)

    blender = render_once(scene, camera, down, samples=4)
    r = open_renderer("mujoco", scene, camera, RenderSettings("fast"))
    try:
        mujoco = r.render(down)
    finally:
        r.close()
    assert tile_px(blender.rgb) == (8.0, 8.0) == tile_px(mujoco.rgb)
    # Walls too: the x = 3 m wall's tiles span 0.4 m = 8 px as well, in both renderers (the same box UVs).
    wall_scene = plane_scene(tex)
    wall = render_once(wall_scene, camera, FORWARD, samples=4)
    r = open_renderer("mujoco", wall_scene, camera, RenderSettings("fast"))
    try:
        mujoco_wall = r.render(FORWARD)
    finally:
        r.close()
    assert tile_px(wall.rgb) == (8.0, 8.0) == tile_px(mujoco_wall.rgb)
    # And in phase: an asymmetric texture (bricks) lands on the same pixels in both (up to path-tracing noise).
    bricks = Scene(
        "b",
        (floor,),
        (Material("s", Texture("bricks", (0.9, 0.9, 0.9), (0.1, 0.1, 0.1), period_m=0.8)),),
        scene.lights,
        scene.free_space,
        ambient=0.2,
    )
    shifted = make_pose(down[:3, :3], np.array([0.1, 0.2, 3.0]))
    b = render_once(bricks, camera, shifted, samples=4).rgb[..., 0]
    r = open_renderer("mujoco", bricks, camera, RenderSettings("fast"))
    try:
        m = r.render(shifted).rgb[..., 0]
    finally:
        r.close()
    same = (b > np.median(b)) == (m > np.median(m))
    assert same.mean() > 0.75 and (np.flipud(b > np.median(b)) == (m > np.median(m))).mean() < 0.6


@needs_bpy
def test_sky_background_and_lighting_levels():
    """Camera rays that miss see sky_color exactly; a head-on sun of intensity 1 lights albedo 0.5 to 0.5."""
    grey = Texture("flat", (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
    camera = PinholeCamera(20.0, 20.0, 15.5, 11.5, 32, 24)
    up = make_pose(look_at(np.zeros(3), [0.0, 0, 1.0], up=(1.0, 0, 0)), np.array([-10.0, 0, 0]))
    sun = Light("directional", direction=(1.0, 0, 0), intensity=1.0, cast_shadows=False)
    scene = plane_scene(grey, sun, ambient=0.0)
    sky, wall = render_once(scene, camera, [up, FORWARD], samples=16)
    assert np.all(sky.instance == 0) and np.all(sky.depth == 0)
    assert np.all(sky.rgb == linear_to_srgb_uint8(np.array(scene.sky_color)))
    lit = srgb_to_linear(wall.rgb[wall.instance == 1]).mean()
    assert abs(lit - 0.5) < 0.03
    point = plane_scene(grey, Light("point", position=(0.0, 0, 0), intensity=1.0), ambient=0.0)
    ref = bb.point_light_reference_m(point, point.lights[0])
    assert np.isclose(ref, np.median([3.0, np.linalg.norm([2.0, 0.3, -0.2]) - 0.05]))  # to the wall and the ball
    near = render_once(point, camera, FORWARD, samples=16)
    # The wall's centre is 3 m away: irradiance (ref / 3)^2 of the reference's (inverse square).
    centre = srgb_to_linear(near.rgb[10:14, 14:18]).mean()
    assert abs(centre - 0.5 * (ref / 3.0) ** 2) < 0.03


@needs_bpy
def test_engines_share_ground_truth_and_seed_denoise_quality_act():
    scene = plane_scene(light=Light("directional", direction=(1.0, 0.0, -0.1)))  # the ball's shadow falls on the wall
    camera = PinholeCamera(40.0, 40.0, 32.0, 24.0, 64, 48)
    base = render_once(scene, camera, FORWARD, samples=2, seed=1)
    again = render_once(scene, camera, FORWARD, samples=2, seed=1)
    other_seed = render_once(scene, camera, FORWARD, samples=2, seed=2)
    denoised = render_once(scene, camera, FORWARD, samples=2, seed=1, denoise=True)
    fast = render_once(scene, camera, FORWARD, samples=2, seed=1, quality="fast")
    workbench = render_once(scene, camera, FORWARD, engine="workbench")
    assert np.array_equal(base.rgb, again.rgb)
    assert not np.array_equal(base.rgb, other_seed.rgb)
    for f in (other_seed, denoised, fast, workbench):
        assert np.array_equal(f.depth, base.depth) and np.array_equal(f.instance, base.instance)
        assert not np.array_equal(f.rgb, base.rgb)
    # Denoising smooths path-tracing noise: neighbouring pixels of one checker square agree better.
    square = (slice(2, 12), slice(2, 12))
    assert (
        np.abs(np.diff(denoised.rgb[square].astype(float), axis=1)).mean()
        < np.abs(np.diff(base.rgb[square].astype(float), axis=1)).mean()
    )


@needs_bpy
def test_a_sequence_reuses_one_blender_scene_and_one_renderer_per_process():
    import bpy

    scene = make_scene("indoor", 1)
    traj = generate_trajectory(scene, MotionSettings("handheld", 2.0), 1)
    poses = traj.poses(np.linspace(traj.t_start, traj.t_end, 6))
    camera = PinholeCamera(16.0, 16.0, 16.0, 12.0, 32, 24)
    r = open_renderer("blender", scene, camera, RenderSettings(samples=1))
    try:
        with pytest.raises(InputError, match="already open"):
            open_renderer("blender", scene, camera, RenderSettings(samples=1))
        r.render(poses[0])
        counts = [
            len(c) for c in (bpy.data.objects, bpy.data.meshes, bpy.data.images, bpy.data.materials, bpy.data.scenes)
        ]
        tmp = r._tmp
        for T in poses[1:]:
            frame = r.render(T)
        assert [
            len(c) for c in (bpy.data.objects, bpy.data.meshes, bpy.data.images, bpy.data.materials, bpy.data.scenes)
        ] == counts
        assert counts[0] == len(scene.objects) + len(scene.lights) + 1  # + the camera
        assert sorted(p.name for p in tmp.iterdir()) == ["blender.log"]  # frames are read and deleted
        assert set(np.unique(frame.instance)) <= set(range(len(scene.objects) + 1))
    finally:
        r.close()
    assert len(bpy.data.objects) == 0 and not tmp.exists()
    open_renderer("blender", scene, camera, RenderSettings(samples=1)).close()  # the slot is free again


@needs_bpy
@pytest.mark.skipif(
    not os.environ.get("VISYNTH_TEST_EEVEE"),
    reason="EEVEE compiles its shaders for minutes on software OpenGL; set VISYNTH_TEST_EEVEE=1 to run it",
)
def test_eevee_renders_the_same_ground_truth():
    scene = plane_scene()
    camera = PinholeCamera(40.0, 40.0, 32.0, 24.0, 64, 48)
    cycles = render_once(scene, camera, FORWARD)
    eevee = render_once(scene, camera, FORWARD, engine="eevee")
    assert np.array_equal(eevee.depth, cycles.depth) and eevee.rgb.std() > 0


@needs_bpy
def test_auto_white_balance_takes_out_part_of_a_warm_lamps_cast():
    """A grey wall under a 2700 K light: 'fixed' shows the lamp's orange; 'auto' white-balances half of the
    cast away (sim.realism.AWB_STRENGTH), so the frame is less orange, and still warm."""
    lamp = Light("directional", direction=(1.0, 0.0, 0.0), color=blackbody_rgb(2700.0))
    scene = plane_scene(texture=Texture("flat", color_a=(0.5, 0.5, 0.5)), light=lamp, ambient=0.0)
    camera = PinholeCamera(16.0, 16.0, 16.0, 12.0, 32, 24)
    ratio = {}
    for exposure in ("fixed", "auto"):
        rgb = srgb_to_linear(render_once(scene, camera, FORWARD, exposure=exposure).rgb).reshape(-1, 3).mean(0)
        ratio[exposure] = rgb[0] / rgb[2]
    assert ratio["fixed"] > 4.0  # 2700 K: blue is 0.155 of red
    assert 1.2 < ratio["auto"] < 0.6 * ratio["fixed"]
