import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.scenes.description import Material, Primitive, Scene
from visynth.scenes.families import make_scene
from visynth.scenes.geometry import object_corners, signed_distance
from visynth.sim.formats.tum import read_tum, write_tum
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.motion import MotionSettings, _line_of_sight, _look_at_targets, _steer, generate_trajectory
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.trajectory import SplineTrajectory, fit_spline


def random_spline(n=14, seed=0, dt=0.4):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 3))
    Q = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.5, size=(n, 3)), axis=0)).as_quat()
    return SplineTrajectory(0.0, dt, P, Q)


def rate_from_R(R, Rdot):
    W = np.einsum("nji,njk->nik", R, Rdot)  # R^T Rdot = [w]x
    return np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)


def test_analytic_derivatives_match_finite_differences():
    s = random_spline()
    t = np.linspace(s.t_start + 1e-3, s.t_end - 1e-3, 97)
    h = 1e-6
    e, ep, em = s.evaluate(t), s.evaluate(t + h), s.evaluate(t - h)
    assert np.abs((ep.p_world - em.p_world) / (2 * h) - e.v_world).max() < 1e-6
    assert np.abs((ep.v_world - em.v_world) / (2 * h) - e.a_world).max() < 1e-5
    w_fd = rate_from_R(e.R_world_body, (ep.R_world_body - em.R_world_body) / (2 * h))
    assert np.abs(w_fd - e.omega_body).max() < 1e-6
    assert np.abs((ep.omega_body - em.omega_body) / (2 * h) - e.alpha_body).max() < 1e-5
    # and the rotations stay orthonormal
    assert np.allclose(np.einsum("nji,njk->nik", e.R_world_body, e.R_world_body), np.eye(3), atol=1e-12)


def test_c2_at_knots():
    s = random_spline()
    for k in s.knot_times()[1:-1]:
        a, b = s.evaluate([k - 1e-10]), s.evaluate([k + 1e-10])
        for name in ("p_world", "v_world", "a_world", "omega_body", "alpha_body"):
            assert np.abs(getattr(a, name) - getattr(b, name)).max() < 1e-6, name
        assert np.abs(a.R_world_body - b.R_world_body).max() < 1e-8
    # the acceleration is NOT smooth (third derivative jumps) at knots, so the test above is not vacuous:
    jerk_l = (s.evaluate([k - 1e-4]).a_world - s.evaluate([k - 2e-4]).a_world) / 1e-4
    jerk_r = (s.evaluate([k + 2e-4]).a_world - s.evaluate([k + 1e-4]).a_world) / 1e-4
    assert np.abs(jerk_l - jerk_r).max() > 1e-3


def test_domain_and_serialisation(tmp_path):
    s = random_spline()
    with pytest.raises(ValueError):
        s.evaluate([s.t_end + 0.1])
    s.save(tmp_path / "t.json")
    s2 = SplineTrajectory.load(tmp_path / "t.json")
    t = np.linspace(s.t_start, s.t_end, 33)
    assert np.array_equal(s.poses(t), s2.poses(t))


def test_fit_reproduces_input_poses():
    s = random_spline(n=20, dt=0.3, seed=3)
    t = np.linspace(s.t_start, s.t_end, 150)
    T = s.poses(t)
    fit = fit_spline(t, T, dt=0.3)
    T2 = fit.poses(np.clip(t, fit.t_start, fit.t_end))
    assert np.abs(T2[:, :3, 3] - T[:, :3, 3]).max() < 1e-3
    ang = (Rotation.from_matrix(T2[:, :3, :3]).inv() * Rotation.from_matrix(T[:, :3, :3])).magnitude()
    assert ang.max() < 1e-3


@pytest.mark.parametrize("family", ["indoor", "outdoor"])
@pytest.mark.parametrize("kind", ["handheld", "drone", "orbit"])
def test_generated_paths_stay_clear(family, kind):
    scene = make_scene(family, 5)
    settings = MotionSettings(kind, 8.0)
    traj = generate_trajectory(scene, settings, 5)
    e = traj.evaluate(np.linspace(0.0, 8.0, 800))
    clearance = signed_distance(scene, e.p_world)
    assert clearance.min() > settings.clearance_m * 0.999
    speed = np.linalg.norm(e.v_world, axis=1)
    if kind == "handheld":
        assert 0.25 < np.median(speed) < 1.25
        assert np.median(np.degrees(np.linalg.norm(e.omega_body, axis=1))) < 90  # head-like
    if kind == "drone" and family == "outdoor":
        assert np.median(speed) > 2.0


def test_generation_is_deterministic():
    scene = make_scene("indoor", 2)
    a = generate_trajectory(scene, MotionSettings("handheld", 5.0), 2)
    b = generate_trajectory(scene, MotionSettings("handheld", 5.0), 2)
    c = generate_trajectory(scene, MotionSettings("handheld", 5.0), 3)
    assert np.array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)


def test_the_walker_turns_one_way_from_a_heading_straight_behind():
    """When the clearest heading is straight behind, every heading turns the same way by the bounded rate: the turn
    is the chosen offset, not the angle recomputed from two headings, whose sign at -pi is a sine's last bit (it
    turned 49 of these 1000 headings the other way, and one demo scene's walk differed between CPUs)."""
    headings = np.random.default_rng(0).uniform(-np.pi, np.pi, 1000)
    turns = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    behind = np.where(turns == -np.pi, 1.0, 0.0)
    turned = np.array([_steer(h, turns, behind, 0.2) for h in headings]) - headings
    np.testing.assert_allclose(turned, -0.2, atol=1e-12)
    small = np.where(np.isclose(turns, np.pi / 12), 1.0, 0.0)  # a turn under the rate is taken whole
    np.testing.assert_allclose(_steer(1.0, turns, small, 0.3) - 1.0, np.pi / 12, atol=1e-12)


def test_tum_round_trip_and_import_into_generate(tmp_path):
    scene_traj = generate_trajectory(make_scene("indoor-basic", 1), MotionSettings("handheld", 3.0), 1)
    t = np.arange(0.0, 3.0, 1 / 30)
    T = scene_traj.poses(t)
    write_tum(tmp_path / "in.tum", t + 1000.0, T)  # absolute stamps, as real files have
    t2, T2 = read_tum(tmp_path / "in.tum")
    assert np.array_equal(t2, t + 1000.0) and np.allclose(T2, T, atol=1e-12)
    cfg = GenerateConfig(
        preset="indoor-basic",
        frames=20,
        fps=10.0,
        width=32,
        height=24,
        quality="fast",
        seed=1,
        trajectory_file=str(tmp_path / "in.tum"),
    )
    generate(cfg, tmp_path / "seq", progress=False)
    seq = load_sequence(tmp_path / "seq")
    k = np.searchsorted(t, seq.times)
    assert np.abs(seq.poses[:, :3, 3] - T[k, :3, 3]).max() < 2e-3
    ang = (Rotation.from_matrix(seq.poses[:, :3, :3]).inv() * Rotation.from_matrix(T[k, :3, :3])).magnitude()
    assert ang.max() < 2e-3


def test_tum_errors(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("0 1 2 3\n")
    with pytest.raises(InputError, match="bad.txt:1"):
        read_tum(bad)
    with pytest.raises(InputError, match="not found"):
        read_tum(tmp_path / "none.txt")


def _gaze_forward(seed: int, camera: np.ndarray, frames: int, targets: np.ndarray, clear=None) -> np.ndarray:
    """The hand-held gaze from a camera standing at ``camera`` (10 Hz, 4 degrees of jitter, 3 of roll):
    the optical axis (OpenCV +z) of every frame, in the world."""
    quats = _look_at_targets(
        np.random.default_rng(seed),
        np.zeros((frames, 3)) + camera,
        targets,
        0.1,
        np.radians(4),
        np.radians(3),
        6.0,
        clear=clear,
    )
    return Rotation.from_quat(quats).apply([0.0, 0.0, 1.0])


def test_handheld_gaze_dwells_where_things_are_gathered():
    """Targets are chosen in proportion to the things within 1 m of them: nine objects on one shelf draw the
    gaze 81 times as often as a lone picture across the room (a uniform choice: 1 in 10)."""

    shelf = np.array([[3.0, 0.1 * k - 0.4, 1.2] for k in range(9)])
    picture = np.array([[-3.0, 0.0, 1.5]])
    targets = np.concatenate([shelf, picture])
    n = 4000  # 400 s at 10 Hz: about 130 fixations
    forward = _gaze_forward(0, np.array([0.0, 0.0, 1.4]), n, targets)
    at_picture = np.mean(forward[:, 0] < -0.9)
    assert at_picture < 0.04
    assert np.mean(forward[:, 0] > 0.9) > 0.9


def test_handheld_gaze_fixates_only_what_is_in_plain_view():
    """A picture behind a lamp shade is not filmed through it: the line-of-sight test sees the shade between
    the camera and the picture (but not the picture's own frame), and a gaze given that test never fixates
    the hidden target, however many things surround it."""
    camera = np.array([0.0, 0.0, 1.4])
    hidden, seen = np.array([3.0, 0.0, 1.4]), np.array([0.0, 3.0, 1.4])
    scene = Scene(
        "s",
        (
            Primitive("lamp_0.shade", "cylinder", (0.2, 0.15), (1.5, 0.0, 1.4)),
            Primitive("picture_1.art", "box", (0.02, 0.4, 0.3), tuple(hidden)),
            Primitive("picture_1.frame", "box", (0.03, 0.45, 0.35), tuple(hidden + [0.01, 0, 0])),
            Primitive("picture_2.art", "box", (0.4, 0.02, 0.3), tuple(seen)),
        ),
        (Material("default"),),
        (),
        ((-4, -4, 0), (4, 4, 3)),
    )
    corners = [object_corners(o) for o in scene.objects]
    clear = _line_of_sight(scene, corners, np.stack([hidden, seen]), ["picture_1", "picture_2"])
    assert not clear(camera, 0) and clear(camera, 1)
    assert clear(camera + [0.0, 1.0, 0.0], 0)  # from a step aside the shade is out of the way

    crowd = np.concatenate([hidden + np.outer(np.linspace(-0.4, 0.4, 9), [0, 1, 0]), [seen]])  # 9 hidden, 1 seen
    forward = _gaze_forward(0, camera, 2000, crowd, clear=lambda p, k: k == 9)
    assert np.mean(forward[:, 1] > 0.9) > 0.95 and not np.any(forward[:, 0] > 0.9)


def test_handheld_gaze_too_close_turns_to_the_farthest_target_in_plain_view():
    """Within 0.8 m of every target it might fixate, the gaze turns away to the farthest target it can see:
    here the farthest (6 m off, +x) is hidden, so it turns to the one at 4 m (+y), never to the hidden one."""

    camera = np.array([0.0, 0.0, 1.4])
    targets = np.array([[0.5, 0.0, 1.4], [6.0, 0.0, 1.4], [0.0, 4.0, 1.4]])  # near, far but hidden, far in view
    forward = _gaze_forward(1, camera, 600, targets, clear=lambda p, k: k != 1)
    assert not np.any(forward[:, 0] > 0.9)
    assert np.mean(forward[:, 1] > 0.9) > 0.9
