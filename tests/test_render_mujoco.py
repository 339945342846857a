import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.scenes.description import Light, Material, Primitive, Scene, Texture
from visynth.sim.camera import PinholeCamera
from visynth.sim.frames import look_at, make_pose
from visynth.sim.realism import HIGHLIGHT_HEADROOM, auto_expose_srgb8, linear_to_srgb, metered_ev, srgb_to_linear
from visynth.sim.render.base import RenderSettings, open_renderer

WALL_X = 3.0


def plane_scene():
    return Scene(
        "plane",
        (
            Primitive("wall", "box", (0.05, 20, 20), (WALL_X + 0.05, 0, 0), material="m"),
            Primitive("ball", "sphere", (0.05,), (2.0, 0.3, -0.2), material="m2"),
        ),
        (Material("m", Texture("checker", period_m=0.5)), Material("m2")),
        (Light("directional"),),
        ((-1, -1, -1), (1, 1, 1)),
    )


def analytic_plane_depth(camera, T):
    """Planar depth of the plane x = WALL_X for every pixel: ray r = K^-1 (u, v, 1) has z = 1."""
    u, v = camera.pixel_grid()
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1)
    d_world = rays @ T[:3, :3].T
    return (WALL_X - T[0, 3]) / d_world[..., 0]


@pytest.mark.parametrize("yaw_pitch", [(0.0, 0.0), (35.0, 12.0), (-50.0, -20.0)])
def test_depth_is_metric_on_a_plane(yaw_pitch):
    camera = PinholeCamera(90.0, 90.0, 41.3, 27.8, 80, 60)
    scene = plane_scene()
    R = Rotation.from_euler("zy", [yaw_pitch[0], -yaw_pitch[1]], degrees=True).as_matrix() @ look_at(
        np.zeros(3), [1.0, 0, 0]
    )
    T = make_pose(R, np.array([0.1, -0.2, 0.05]))
    r = open_renderer("mujoco", scene, camera, RenderSettings("fast"))
    try:
        frame = r.render(T)
    finally:
        r.close()
    wall = frame.instance == scene.instance_id("wall")
    assert wall.sum() > 0.8 * wall.size
    err = np.abs(frame.depth[wall] - analytic_plane_depth(camera, T)[wall])
    assert err.max() < 1e-3
    assert frame.depth.dtype == np.float32 and frame.rgb.dtype == np.uint8 and frame.rgb.shape == (60, 80, 3)


def test_principal_point_off_centre_lands_where_projected():
    scene = plane_scene()
    T = make_pose(look_at(np.zeros(3), [1.0, 0, 0]), np.zeros(3))
    for cx, cy in ((70.3, 41.7), (50.1, 60.2)):
        camera = PinholeCamera(100.0, 100.0, cx, cy, 128, 96)
        r = open_renderer("mujoco", scene, camera, RenderSettings("fast"))
        try:
            frame = r.render(T)
        finally:
            r.close()
        vv, uu = np.nonzero(frame.instance == scene.instance_id("ball"))
        (u, v), z = camera.project(T[:3, :3].T @ np.array([2.0, 0.3, -0.2]))
        assert abs(uu.mean() - u) < 0.35 and abs(vv.mean() - v) < 0.35


def test_instances_background_and_quality_switch():
    scene = plane_scene()
    camera = PinholeCamera(40.0, 40.0, 32.0, 24.0, 64, 48)
    T = make_pose(look_at(np.zeros(3), [1.0, 0, 0]), np.zeros(3))
    up = make_pose(look_at(np.zeros(3), [0.0, 0, 1.0], up=(1.0, 0, 0)), np.array([-10.0, 0, 0]))
    frames = {}
    for q in ("fast", "default"):
        r = open_renderer("mujoco", scene, camera, RenderSettings(q))
        frames[q] = r.render(T)
        sky = r.render(up)
        r.close()
        assert set(np.unique(frames[q].instance)) == {1, 2}
        assert np.all(sky.depth[sky.instance == 0] == 0)
    assert np.array_equal(frames["fast"].instance, frames["default"].instance)
    assert not np.array_equal(frames["fast"].rgb, frames["default"].rgb)  # shadows / anti-aliasing


def test_renderers_sharing_the_threads_gl_context_keep_their_own_frames():
    """Renderers share one GL context per thread (set-up speed): two alive at once, of different scenes and
    sizes, interleaved, each still renders exactly what it renders alone."""
    T = make_pose(look_at(np.zeros(3), [1.0, 0, 0]), np.array([0.2, 0.0, 0.0]))
    cam_a, cam_b = PinholeCamera(60.0, 60.0, 39.5, 29.5, 80, 60), PinholeCamera(50.0, 50.0, 31.5, 23.5, 64, 48)
    p = plane_scene()
    scene_b = Scene("b", p.objects[:1], p.materials, p.lights, p.free_space)
    alone = []
    for scene, cam in ((plane_scene(), cam_a), (scene_b, cam_b)):
        r = open_renderer("mujoco", scene, cam, RenderSettings("fast"))
        alone.append(r.render(T))
        r.close()
    a = open_renderer("mujoco", plane_scene(), cam_a, RenderSettings("fast"))
    b = open_renderer("mujoco", scene_b, cam_b, RenderSettings("fast"))
    try:
        for _ in range(2):
            for r, ref in ((a, alone[0]), (b, alone[1])):
                f = r.render(T)
                assert np.array_equal(f.rgb, ref.rgb) and np.array_equal(f.depth, ref.depth)
                assert np.array_equal(f.instance, ref.instance)
    finally:
        a.close()
        b.close()
    assert (alone[0].instance == 2).any() and not (alone[1].instance == 2).any()  # the ball is only in scene a


def test_instance_ids_of_many_objects_from_any_pose():
    """300 balls on a wall (ids past 255 need the segment colour's second byte): each ball's centre projects
    onto a pixel carrying its own id, and the id table built on the first frame still holds on the next
    pose (the renderer's frames equal a fresh renderer's)."""
    balls = tuple(
        Primitive(
            f"ball_{k}",
            "sphere",
            (0.04,),
            (WALL_X - 0.05, -1.45 + 0.1 * (k % 30), -0.45 + 0.1 * (k // 30)),
            material="m2",
        )
        for k in range(300)
    )
    p = plane_scene()
    scene = Scene("balls", p.objects[:1] + balls, p.materials, p.lights, p.free_space)
    camera = PinholeCamera(200.0, 200.0, 159.5, 119.5, 320, 240)
    poses = [make_pose(look_at(np.zeros(3), [1.0, 0, 0]), np.array([0.0, y, 0.0])) for y in (0.0, 0.3)]
    r = open_renderer("mujoco", scene, camera, RenderSettings("fast"))
    try:
        frames = [r.render(T) for T in poses]
    finally:
        r.close()
    fresh = open_renderer("mujoco", scene, camera, RenderSettings("fast"))
    try:
        again = fresh.render(poses[1])
    finally:
        fresh.close()
    assert np.array_equal(frames[1].instance, again.instance) and np.array_equal(frames[1].depth, again.depth)
    for T, frame in zip(poses, frames):
        seen = 0
        for ball in balls:
            (u, v), z = camera.project(T[:3, :3].T @ (np.asarray(ball.position) - T[:3, 3]))
            if 0 <= u < camera.width - 1 and 0 <= v < camera.height - 1:
                assert frame.instance[int(round(v)), int(round(u))] == scene.instance_id(ball.name)
                seen += 1
        assert seen > 200 and frame.instance.max() > 255


def test_fx_ne_fy_refused_with_reason():
    with pytest.raises(InputError, match="fx != fy"):
        open_renderer("mujoco", plane_scene(), PinholeCamera(100.0, 90.0, 32, 24, 64, 48))


def test_unknown_renderer():
    with pytest.raises(InputError, match="^unknown renderer 'povray'; expected one of mujoco, blender$"):
        open_renderer("povray", plane_scene(), PinholeCamera(100.0, 100.0, 32, 24, 64, 48))


def test_a_process_that_renders_can_then_load_torchvision():
    # Mesa's llvmpipe and Triton each carry an LLVM; Triton's loaded after Mesa's used to kill the process.
    import importlib.util
    import subprocess
    import sys
    from pathlib import Path

    if importlib.util.find_spec("torchvision") is None:
        pytest.skip("torchvision is not installed")
    script = (
        "import numpy as np\n"
        "from test_render_mujoco import plane_scene\n"
        "from visynth.sim.camera import PinholeCamera\n"
        "from visynth.sim.frames import look_at, make_pose\n"
        "from visynth.sim.render.base import RenderSettings, open_renderer\n"
        "r = open_renderer('mujoco', plane_scene(), PinholeCamera(30.0, 30.0, 16.0, 12.0, 32, 24),"
        " RenderSettings('fast'))\n"
        "frame = r.render(make_pose(look_at(np.zeros(3), [1.0, 0, 0]), np.zeros(3)))\n"
        "r.close()\n"
        "import torchvision, timm\n"
        "print('ok', float(frame.depth.max()))\n"
    )
    repo = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-c", script],
        cwd=repo / "tests",  # `python -c` imports from its folder: test_render_mujoco's plane_scene
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0 and done.stdout.startswith("ok"), (done.returncode, done.stderr[-2000:])


def test_auto_exposure_meters_each_frame_to_middle_grey():
    """A camera's auto-exposure: the same view in a light 2.7x dimmer comes out about as bright, each frame
    re-metered lands at middle grey, the map from the fixed frame's codes is one non-decreasing table (one
    gain on linear light, the same for each channel), and depth and instances do not change."""
    camera = PinholeCamera(40.0, 40.0, 32.0, 24.0, 64, 48)
    T = make_pose(look_at(np.zeros(3), [1.0, 0.1, 0]), np.zeros(3))
    means = {}
    for ambient in (0.3, 0.8):  # the wall's only light (the directional light grazes it)
        scene = dataclasses.replace(plane_scene(), ambient=ambient)
        frames = {}
        for exposure in ("fixed", "auto"):
            r = open_renderer("mujoco", scene, camera, RenderSettings("fast", exposure=exposure))
            frames[exposure] = r.render(T)
            r.close()
        fixed, auto = frames["fixed"], frames["auto"]
        assert np.array_equal(fixed.depth, auto.depth) and np.array_equal(fixed.instance, auto.instance)
        assert abs(metered_ev(srgb_to_linear(auto.rgb))) < 0.25
        table = np.full(256, -1)
        table[fixed.rgb.ravel()] = auto.rgb.ravel()
        assert np.array_equal(table[fixed.rgb], auto.rgb)  # one output code per input code, in the same order
        assert np.all(np.diff(table[table >= 0]) >= 0)
        means[ambient] = {k: f.rgb.mean() for k, f in frames.items()}
    assert means[0.8]["fixed"] / means[0.3]["fixed"] > 1.5  # the light matters without auto-exposure
    assert abs(means[0.8]["auto"] / means[0.3]["auto"] - 1.0) < 0.1


def test_metered_ev_takes_the_log_average_to_middle_grey():
    assert metered_ev(np.full((4, 4, 3), 0.18)) == pytest.approx(0.0, abs=1e-9)
    assert metered_ev(np.full((4, 4, 3), 0.045)) == pytest.approx(2.0)
    # log-average, not mean: half the frame at 0.72 and half at 0.045 meter as 0.18 (geometric mean)
    assert metered_ev(np.concatenate([np.full((2, 4, 3), 0.72), np.full((2, 4, 3), 0.045)])) == pytest.approx(0.0)
    assert metered_ev(np.full((4, 4, 3), 1e-6), limit_ev=3.0) == 3.0
    dark = np.full((8, 8, 3), 20, np.uint8)
    lifted, ev = auto_expose_srgb8(dark, 3.0)
    assert ev == 3.0 and lifted.dtype == np.uint8 and np.all(lifted > dark)
    # highlight protection: a bright sky on a fifth of a dark street is kept off white
    street = np.full((40, 40, 3), 30, np.uint8)
    street[:8] = 200
    exposed, ev = auto_expose_srgb8(street, 3.0)
    assert 0 < ev < metered_ev(srgb_to_linear(street), 3.0)
    assert exposed[:8].max() <= np.rint(255 * linear_to_srgb(HIGHLIGHT_HEADROOM)) < 250
