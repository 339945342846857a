"""The sparsify pipeline end to end on small synthetic sequences, and the pictures."""

import json

import cv2
import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.sim.formats.void import read_depth_png, read_validity_png, write_depth_png, write_validity_png
from visynth.sim.sparse import SparsifySpec, count_issues, iter_sparsify, sparsify_frames
from visynth.sim.sparse.report import overlay_figure, statistics_figure, write_report
from visynth.sim.sparse.sparsify import NO_DEPTH, NO_FEATURES, SHORTFALL
from visynth.sim.sparse.synthetic import plane_sequence

NOISE_FREE = dict(
    pixel_noise_px=0.0, position_noise_m=0.0, rotation_noise_rad=0.0, position_drift_m=0.0, yaw_drift_rad=0.0
)


@pytest.fixture(scope="module")
def plane():
    # A fronto-parallel plane 3 m away, camera sliding sideways: exact depth 3 m wherever the plane is seen.
    return plane_sequence(12, step_m=(0.04, 0.01, 0.0), distance=3.0, seed=5)


def check_frame_consistency(frame, depth_gt=None):
    assert frame.depth.dtype == np.float32 and frame.valid.dtype == bool
    np.testing.assert_array_equal(frame.valid, frame.depth > 0)
    assert np.count_nonzero(frame.valid) == len(frame.ids) == frame.stats.points
    np.testing.assert_array_equal(frame.depth[frame.rows, frame.cols], frame.point_depth)
    if depth_gt is not None:
        np.testing.assert_array_equal(frame.point_depth, depth_gt[frame.rows, frame.cols])


@pytest.mark.parametrize("pattern", ["vins", "xivo"])
def test_flat_grey_frames_give_empty_maps_and_counted_warnings(pattern, caplog):
    caplog.set_level("INFO", logger="visynth.sim.sparse.sparsify")  # each issue is logged; the totals are reported
    grey = [np.full((120, 160, 3), 128, np.uint8)] * 5
    depth = [np.full((120, 160), 2.0, np.float32)] * 5
    frames = sparsify_frames(grey, depth, np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]]), pattern=pattern)
    assert len(frames) == 5
    assert all(not f.valid.any() and len(f.ids) == 0 for f in frames)
    assert count_issues(frames) == {NO_FEATURES: 5}
    assert sum("no trackable texture" in r.getMessage() for r in caplog.records) == 5


def test_edges_pattern_on_flat_frames_is_empty_too():
    grey = [np.full((60, 80, 3), 77, np.uint8)] * 2
    frames = sparsify_frames(grey, [np.ones((60, 80), np.float32)] * 2, np.eye(3), pattern="edges", points=50)
    assert count_issues(frames) == {NO_FEATURES: 2} and all(f.shortfall == 50 for f in frames)


def test_vins_with_ground_truth_depth(plane):
    rgb, depth, K, poses, _ = plane
    frames = sparsify_frames(rgb, depth, K, poses, pattern="vins", points=150, source="gt")
    for frame, d in zip(frames, depth):
        check_frame_consistency(frame, d)
        assert len(frame.ids) > 40
        assert frame.stats.abs_error_m == 0.0
        assert frame.stats.clark_evans > 1.2  # the min-distance mask spreads VINS points out
    assert count_issues(frames) == {}


def test_vins_triangulated_without_noise_matches_the_plane(plane):
    rgb, depth, K, poses, _ = plane
    frames = sparsify_frames(rgb, depth, K, poses, pattern="vins", source="triangulated", source_params=NOISE_FREE)
    # The first frames have only young tracks: counted, not a crash.
    assert count_issues(frames) == {NO_DEPTH: 4}
    rel = np.concatenate([np.abs(f.point_depth - 3.0) / 3.0 for f in frames])
    assert len(rel) > 300
    assert np.median(rel) < 0.005 and rel.max() < 0.05  # only LK's sub-pixel error remains
    for f in frames:
        check_frame_consistency(f)
        assert np.all(f.ages[f.point_depth > 0] >= 5)


def test_sampler_shortfall_in_the_pipeline_and_per_frame_seeding(plane):
    rgb, depth, K, poses, _ = plane
    sparse_valid = [
        np.where(np.arange(d.size).reshape(d.shape) % 97 == 0, d, 0.0).astype(np.float32) for d in depth[:3]
    ]
    frames = sparsify_frames(rgb[:3], sparse_valid, K, pattern="uniform", points=1500)
    for frame, d in zip(frames, sparse_valid):
        check_frame_consistency(frame, d)
        assert len(frame.ids) == np.count_nonzero(d) < 1500
        assert frame.shortfall == 1500 - np.count_nonzero(d)
        assert np.all(frame.ids == -1)
    assert count_issues(frames) == {SHORTFALL: 3}
    again = sparsify_frames(rgb[:3], depth[:3], K, pattern="clustered", points=150, seed=4)
    same = sparsify_frames(rgb[:3], depth[:3], K, pattern="clustered", points=150, seed=4)
    other = sparsify_frames(rgb[:3], depth[:3], K, pattern="clustered", points=150, seed=5)
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(again, same))
    assert not np.array_equal(again[0].valid, other[0].valid)
    assert not np.array_equal(again[0].valid, again[1].valid)  # a fresh stream per frame
    assert all(len(f.ids) == 150 for f in again)


def test_sparse_maps_round_trip_through_the_void_encoding(plane, tmp_path):
    rgb, depth, K, poses, _ = plane
    frame = next(iter_sparsify(rgb, depth, K, poses, SparsifySpec(pattern="grid", points=500)))
    write_depth_png(tmp_path / "d.png", frame.depth)
    write_validity_png(tmp_path / "v.png", frame.valid)
    np.testing.assert_allclose(read_depth_png(tmp_path / "d.png"), frame.depth, atol=0.5 / 256)
    np.testing.assert_array_equal(read_validity_png(tmp_path / "v.png"), frame.valid)


def test_spec_settings_round_trip_and_validation():
    spec = SparsifySpec(
        pattern="xivo",
        points=300,
        source="triangulated",
        seed=3,
        pattern_params={"min_track_age": 3},
        source_params={"outlier_rate": 0.1},
    )
    record = json.loads(json.dumps(spec.to_dict()))
    assert record["pattern_params"]["max_features"] == 300 and record["pattern_params"]["min_track_age"] == 3
    assert record["source_params"]["outlier_rate"] == 0.1 and record["source_params"]["min_age"] == 5
    assert SparsifySpec.from_dict(record) == spec
    with pytest.raises(InputError, match="depth source must be 'gt'"):
        SparsifySpec(pattern="grid", source="triangulated")
    with pytest.raises(InputError, match="set points instead"):
        SparsifySpec(pattern="vins", points=150, pattern_params={"max_features": 200})
    with pytest.raises(InputError, match="unknown sparse pattern"):
        SparsifySpec(pattern="orb")
    with pytest.raises(InputError, match="unknown key"):
        SparsifySpec.from_dict({"pattern": "vins", "density": 3})
    with pytest.raises(InputError, match="RGB uint8"):
        sparsify_frames([np.zeros((10, 10), np.float32)], None, np.eye(3), pattern="vins")
    with pytest.raises(InputError, match="differ in size"):
        sparsify_frames([np.zeros((10, 10, 3), np.uint8)], [np.ones((10, 11))], np.eye(3), pattern="uniform")
    with pytest.raises(InputError, match="needs depth maps"):
        sparsify_frames([np.zeros((10, 10, 3), np.uint8)], None, np.eye(3), pattern="uniform")
    with pytest.raises(InputError, match="differ in number"):
        sparsify_frames([np.zeros((10, 10, 3), np.uint8)] * 2, [np.ones((10, 10))], np.eye(3), pattern="uniform")
    with pytest.raises(InputError, match="3x3"):
        sparsify_frames([], None, np.eye(4))


def test_report_pictures(plane, tmp_path):
    rgb, depth, K, poses, _ = plane
    frames = sparsify_frames(rgb[:5], depth[:5], K, poses, pattern="vins")
    fig = overlay_figure(rgb[2], frames[2])
    np.testing.assert_array_equal(
        fig.axes[0].collections[0].get_offsets(), np.column_stack([frames[2].cols, frames[2].rows])
    )
    stats = statistics_figure(frames)
    assert len(stats.axes) == 6
    np.testing.assert_array_equal(stats.axes[0].lines[0].get_ydata(), [f.stats.points for f in frames])
    written = write_report(tmp_path / "report", frames, lambda i: rgb[i], overlay_every=2)
    assert [p.name for p in written] == ["statistics.png", "000000.png", "000002.png", "000004.png"]
    for path in written:
        image = cv2.imread(str(path))
        assert image is not None and image.shape[0] > 100 and image.std() > 1
    assert not list((tmp_path / "report").rglob(".*"))  # no temporary files left behind
