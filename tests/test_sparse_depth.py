"""Depth sources: ground truth at tracked pixels, and triangulation from VIO-like poses."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.sim.frames import invert_pose, make_pose
from visynth.sim.sparse.depth import (
    DEPTH_SOURCES,
    DepthContext,
    GtDepthParams,
    TriangulatedDepth,
    TriangulationParams,
    Triangulator,
    make_depth_source,
    sample_depth,
    vio_like_poses,
)
from visynth.sim.sparse.trackers import TrackedFrame

W, H = 320, 240
K = np.array([[250.0, 0.0, 159.5], [0.0, 250.0, 119.5], [0.0, 0.0, 1.0]])
NOISE_FREE = dict(
    pixel_noise_px=0.0, position_noise_m=0.0, rotation_noise_rad=0.0, position_drift_m=0.0, yaw_drift_rad=0.0
)


def point_scene(seed, n_points=400, n_frames=12, depth_range=(2.0, 30.0), step_m=0.08, rotate=True):
    """Known 3-D points seen by a moving camera: poses, and per frame the tracks (ids = point index, exact
    projections, ages) and the true planar depth of each tracked point."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(*depth_range, n_points)
    X = np.column_stack([rng.uniform(-0.6, 0.6, n_points) * z, rng.uniform(-0.45, 0.45, n_points) * z, z])
    k = np.arange(n_frames)
    spin = np.column_stack([0.002 * k, -0.004 * k, 0.001 * k]) if rotate else np.zeros((n_frames, 3))
    poses = make_pose(
        Rotation.from_rotvec(spin).as_matrix(), np.column_stack([step_m * k, 0.125 * step_m * k, 0.25 * step_m * k])
    )
    T_cw = invert_pose(poses)
    ages = np.zeros(n_points, np.int64)
    tracks, truth = [], []
    for i in range(n_frames):
        Xc = X @ T_cw[i, :3, :3].T + T_cw[i, :3, 3]
        q = Xc @ K.T
        uv = q[:, :2] / q[:, 2:]
        seen = (Xc[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H) & (ages >= 0)
        ages = np.where(seen, ages + 1, np.where(ages > 0, -1, ages))  # a lost track never comes back
        tracks.append(TrackedFrame(np.flatnonzero(seen).astype(np.int64), uv[seen], ages[seen]))
        truth.append(Xc[seen, 2])
    return poses, tracks, truth


def run_source(poses, tracks, truth, params, seed=0):
    source = TriangulatedDepth(DepthContext(K, poses, seed), TriangulationParams(**params))
    depth, true_depth, dropped = [], [], []
    for i, (tracked, z) in enumerate(zip(tracks, truth)):
        out = source.depths(i, tracked, None)
        depth.append(out.depth[out.kept])
        true_depth.append(z[out.kept])
        dropped.append(out.dropped)
    return np.concatenate(depth), np.concatenate(true_depth), dropped


def test_noise_free_triangulation_reproduces_true_depth():
    poses, tracks, truth = point_scene(0)
    depth, true_depth, dropped = run_source(poses, tracks, truth, NOISE_FREE)
    assert len(depth) > 2000
    np.testing.assert_array_less(np.abs(depth - true_depth) / true_depth, 0.005)
    # Tracks are too young for the first min_age - 1 frames, and nothing is triangulated there.
    assert all(d.get("young", 0) == len(t) for d, t in zip(dropped[:4], tracks[:4]))


def test_noise_free_triangulation_without_refinement_is_still_exact():
    poses, tracks, truth = point_scene(1, n_points=300)
    depth, true_depth, _ = run_source(poses, tracks, truth, dict(NOISE_FREE, refine=False))
    np.testing.assert_array_less(np.abs(depth - true_depth) / true_depth, 0.005)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_noise_depth_error_grows_with_depth(seed):
    poses, tracks, truth = point_scene(seed)
    depth, true_depth, _ = run_source(poses, tracks, truth, {}, seed=seed)  # the default VIO-like noise
    error = np.abs(depth - true_depth)
    edges = np.quantile(true_depth, np.linspace(0, 1, 6))
    which = np.digitize(true_depth, edges[1:-1])
    median_error = [np.median(error[which == b]) for b in range(5)]
    assert np.all(np.diff(median_error) > 0), median_error
    assert median_error[0] > 0


def test_error_falls_with_parallax():
    def median_rel_error(step_m):
        poses, tracks, truth = point_scene(4, n_points=300, step_m=step_m, depth_range=(4.0, 12.0))
        depth, true_depth, _ = run_source(poses, tracks, truth, dict(NOISE_FREE, pixel_noise_px=0.5), seed=4)
        return np.median(np.abs(depth - true_depth) / true_depth)

    assert median_rel_error(0.16) < 0.7 * median_rel_error(0.06)


def test_pure_rotation_has_no_parallax_and_is_dropped():
    poses, tracks, truth = point_scene(5, n_points=200, step_m=0.0)
    _, _, dropped = run_source(poses, tracks, truth, NOISE_FREE)
    assert all(set(d) <= {"young", "parallax"} for d in dropped)
    assert sum(d.get("parallax", 0) for d in dropped) > 0


def test_outliers_are_persistent_per_track_at_the_requested_rate():
    poses, tracks, truth = point_scene(6, n_points=600, depth_range=(3.0, 10.0))
    params = TriangulationParams(**NOISE_FREE, outlier_rate=0.3, outlier_min_factor=1.25, outlier_max_factor=2.0)
    source = TriangulatedDepth(DepthContext(K, poses, 6), params)
    ratio_by_track: dict[int, set[float]] = {}
    for i, (tracked, z) in enumerate(zip(tracks, truth)):
        out = source.depths(i, tracked, None)
        for track_id, d, zz in zip(tracked.ids[out.kept], out.depth[out.kept], z[out.kept]):
            ratio_by_track.setdefault(int(track_id), set()).add(round(float(d / zz), 4))
    assert all(len(r) == 1 for r in ratio_by_track.values())  # the same factor every frame
    ratios = np.array([r.pop() for r in ratio_by_track.values()])
    bad = np.abs(np.log(ratios)) > np.log(1.2)
    assert abs(bad.mean() - 0.3) < 0.06
    assert np.all((ratios[bad] >= 1 / 2.0001) & (ratios[bad] <= 2.0001))
    assert np.all(np.abs(ratios[~bad] - 1) < 0.005)


def test_vio_like_poses_drift_as_a_random_walk_from_the_first_frame():
    n, runs, step = 50, 300, 0.01
    poses = make_pose(
        np.repeat(np.eye(3)[None], n, 0), np.column_stack([np.linspace(0, 5, n), np.zeros(n), np.ones(n)])
    )
    params = TriangulationParams(position_noise_m=0.0, rotation_noise_rad=0.0, position_drift_m=step, yaw_drift_rad=0.0)
    errors = np.stack(
        [vio_like_poses(poses, params, np.random.default_rng(s))[:, :3, 3] - poses[:, :3, 3] for s in range(runs)]
    )
    np.testing.assert_allclose(errors[:, 0], 0.0)
    std = errors.std(axis=(0, 2))
    np.testing.assert_allclose(std[1:], step * np.sqrt(np.arange(1, n)), rtol=0.15)
    # Yaw drift turns the estimate about world z through the first camera centre only.
    yaw_only = TriangulationParams(
        position_noise_m=0.0, rotation_noise_rad=0.0, position_drift_m=0.0, yaw_drift_rad=0.01
    )
    est = vio_like_poses(poses, yaw_only, np.random.default_rng(0))
    np.testing.assert_allclose(est[0], poses[0], atol=1e-12)
    rel = Rotation.from_matrix(est[:, :3, :3] @ np.swapaxes(poses[:, :3, :3], 1, 2)).as_rotvec()
    np.testing.assert_allclose(rel[:, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(est[:, 2, 3], poses[:, 2, 3], atol=1e-12)  # heights unchanged
    assert np.abs(rel[:, 2]).max() > 0.02


def test_gt_nearest_and_bilinear_with_care_at_depth_edges():
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    ramp = (2.0 + 0.01 * u + 0.02 * v).astype(np.float32)
    pixels = np.array([[10.25, 20.75], [100.5, 50.5], [300.0, 200.0]])
    nearest, ok = sample_depth(ramp, pixels, GtDepthParams())
    assert ok.all()
    np.testing.assert_allclose(nearest, ramp[np.rint(pixels[:, 1]).astype(int), np.rint(pixels[:, 0]).astype(int)])
    bilinear, _ = sample_depth(ramp, pixels, GtDepthParams(interpolation="bilinear"))
    np.testing.assert_allclose(bilinear, 2.0 + 0.01 * pixels[:, 0] + 0.02 * pixels[:, 1], rtol=1e-6)
    # A step edge between x = 159 (1 m) and x = 160 (5 m): no blended "flying" depth, only real surfaces.
    step = np.where(u < 160, 1.0, 5.0).astype(np.float32)
    step[50, 50] = 0.0  # an invalid pixel
    at_edge = np.array([[159.4, 80.0], [159.6, 80.0], [50.2, 50.2], [49.6, 49.6]])
    d, ok = sample_depth(step, at_edge, GtDepthParams(interpolation="bilinear"))
    np.testing.assert_allclose(d[:2], [1.0, 5.0])
    assert not ok[2] and d[2] == 0.0  # the nearest pixel is invalid
    assert not ok[3]  # (50, 50) is the nearest pixel of (49.6, 49.6) too


def spread_triangulator(**kw):
    settings = dict(min_age=3, max_views=4, min_parallax_deg=0.5, max_reprojection_px=1.0, spread=True)
    return Triangulator(K, **{**settings, **kw})


def test_spread_views_span_the_whole_track_and_triangulate_exactly_from_exact_poses():
    poses, tracks, truth = point_scene(7, n_points=200, n_frames=20)
    tri = spread_triangulator()
    T_cw = invert_pose(poses)
    rel = []
    for i, (tracked, z) in enumerate(zip(tracks, truth)):
        tri.observe(i, tracked.ids, tracked.pixels, poses[i])
        for track_id, zz in zip(tracked.ids.tolist(), z):
            X, why = tri.point(track_id)
            if X is not None:
                rel.append(abs(T_cw[i, 2, :3] @ X + T_cw[i, 2, 3] - zz) / zz)
    assert len(rel) > 1000 and max(rel) < 1e-6
    # A track seen in all 20 frames keeps every observation; 4 views spread over them: the first and the newest.
    oldest = int(tracks[-1].ids[np.argmax(tracks[-1].ages)])
    history = tri._history[oldest]
    assert len(history) == tracks[-1].ages.max() == 20
    frames = [f for f, _, _ in tri._views(history)]
    assert frames[0] == 0 and frames[-1] == 19 and len(frames) == 4


def test_a_kept_fit_is_refitted_only_once_the_history_has_grown():
    poses, tracks, _ = point_scene(8, n_points=50, n_frames=12)
    tri = spread_triangulator(refit_growth=0.5)
    fits = []  # the track's history length at each fit
    original = tri.triangulate
    track = int(tracks[0].ids[0])
    tri.triangulate = lambda obs: (fits.append(len(tri._history[track])), original(obs))[1]
    for i, tracked in enumerate(tracks):
        tri.observe(i, tracked.ids, tracked.pixels, poses[i])
        if track in tracked.ids:
            tri.point(track)
    # Young (1, 2 views: no point) is tried again at +12.5 %, i.e. every frame; a point is kept until the
    # history is 1.5x what it was at its fit.
    assert fits == [1, 2, 3, 5, 8, 12], fits
    never = spread_triangulator(refit_growth=0.5, min_parallax_deg=90.0)  # no track has this much parallax
    tries = []
    never.triangulate = lambda obs: (tries.append(len(never._history[track])), Triangulator.triangulate(never, obs))[1]
    for i, tracked in enumerate(tracks):
        never.observe(i, tracked.ids, tracked.pixels, poses[i])
        if track in tracked.ids:
            never.point(track)
    assert tries == [1, 2, 3, 4, 5, 6, 7, 8, 9, 11], tries  # a failed fit is tried again at +12.5 %


def test_source_registry_and_settings_are_validated():
    assert set(DEPTH_SOURCES) >= {"gt", "triangulated"}
    with pytest.raises(InputError, match="unknown depth source"):
        make_depth_source("lidar", DepthContext(K, None, 0))
    with pytest.raises(InputError, match="needs camera poses"):
        make_depth_source("triangulated", DepthContext(K, None, 0))
    with pytest.raises(InputError, match="outlier_rate"):
        TriangulationParams(outlier_rate=1.5)
    with pytest.raises(InputError, match="min_age"):
        TriangulationParams(min_age=12, max_views=10)
    poses, tracks, truth = point_scene(0, n_points=50, n_frames=3)
    source = make_depth_source("triangulated", DepthContext(K, poses, 0))
    source.depths(1, tracks[1], None)
    with pytest.raises(InputError, match="in order"):
        source.depths(0, tracks[0], None)
