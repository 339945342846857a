"""The vins and xivo trackers on small synthetic sequences with known motion."""

import cv2
import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.sim.sparse.stats import clark_evans
from visynth.sim.sparse.synthetic import PlaneScene, plane_sequence, random_texture
from visynth.sim.sparse.trackers import (
    VinsParams,
    VinsTracker,
    XivoParams,
    XivoTracker,
    exclusion_mask,
    forward_backward_ok,
    fundamental_inliers,
    greedy_min_distance,
    to_gray,
    track_frames,
)


def pairwise_min_distance(pixels: np.ndarray) -> float:
    d = np.linalg.norm(pixels[:, None] - pixels[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def shifted_frames(shifts, size=(320, 240), seed=1, patch_from=None, patch_at=None):
    """Grey texture moved by sub-pixel shifts (so every point's true motion is the shift); optionally the
    last frame has a rectangle of a different texture (an occluder: an induced tracking error)."""
    w, h = size
    texture = random_texture(600, np.random.default_rng(seed))
    frames = []
    for k, (dx, dy) in enumerate(shifts):
        M = np.float32([[1, 0, -100 + dx], [0, 1, -100 + dy]])
        gray = cv2.warpAffine(texture, M, (w, h))
        if patch_from is not None and k == len(shifts) - 1:
            other = cv2.warpAffine(patch_from, M, (w, h))
            (r0, r1), (c0, c1) = patch_at
            gray[r0:r1, c0:c1] = other[r0:r1, c0:c1]
        frames.append(np.dstack([gray] * 3))
    return frames


@pytest.mark.parametrize("max_features, min_distance", [(150, 30.0), (40, 20.0), (500, 8.0)])
def test_vins_respects_max_features_and_min_distance(max_features, min_distance):
    # Moving away from the plane shrinks the image, pushing tracks together: the mask must drop some.
    frames, _, K, _, _ = plane_sequence(14, step_m=(0.01, 0.005, -0.08), seed=3)
    tracker = VinsTracker(VinsParams(max_features=max_features, min_distance_px=min_distance), K)
    crowded = 0
    for frame in frames:
        out = tracker.track(frame)
        assert 0 < len(out) <= max_features
        assert pairwise_min_distance(out.pixels) >= min_distance
        crowded += tracker.last_drops["min_distance"]
    assert crowded > 0  # the distance rule really acted on moved tracks
    if max_features == 40:
        assert len(out) == 40  # enough texture: it fills up to the cap


def test_vins_tracks_follow_the_true_motion_with_ids_and_ages():
    shifts = [(0.7 * k, 0.3 * k) for k in range(6)]
    frames = shifted_frames(shifts)
    out = track_frames("vins", frames, VinsParams(clahe=False))
    first = {i: p for i, p in zip(out[0].ids, out[0].pixels)}
    assert np.all(out[0].ages == 1)
    for k, frame in enumerate(out):
        assert len(np.unique(frame.ids)) == len(frame.ids)
        survivors = frame.ages == k + 1
        assert survivors.sum() > 30
        for track_id, uv in zip(frame.ids[survivors], frame.pixels[survivors]):
            np.testing.assert_allclose(uv, first[track_id] + shifts[k], atol=0.25)
    for prev, cur in zip(out, out[1:]):  # a track present in both frames aged by exactly one
        prev_age = dict(zip(prev.ids, prev.ages))
        for track_id, age in zip(cur.ids, cur.ages):
            assert age == prev_age.get(track_id, 0) + 1


def test_forward_backward_check_flags_exactly_the_induced_errors():
    frames = shifted_frames([(0.0, 0.0), (3.0, 2.0)])
    prev, cur = to_gray(frames[0]), to_gray(frames[1])
    corners = cv2.goodFeaturesToTrack(prev, 60, 0.01, 15).reshape(-1, 2)
    inside = (corners[:, 0] > 30) & (corners[:, 0] < 290) & (corners[:, 1] > 30) & (corners[:, 1] < 210)
    corners = corners[inside]
    tracked = corners + np.array([3.0, 2.0], np.float32)
    corrupted = np.arange(len(corners)) % 2 == 0
    tracked[corrupted] += np.array([1.5, -1.0], np.float32)  # forward tracking went wrong here
    ok = forward_backward_ok(prev, cur, corners, tracked, VinsParams(forward_backward=True))
    np.testing.assert_array_equal(ok, ~corrupted)


def test_forward_backward_check_removes_tracks_broken_by_an_occluder():
    shifts = [(0.0, 0.0), (1.5, 0.7), (3.0, 1.4)]
    occluder = random_texture(600, np.random.default_rng(7))
    frames = shifted_frames(shifts, patch_from=occluder, patch_at=((60, 180), (100, 220)))

    def wrong_tracks(forward_backward: bool) -> tuple[int, int]:
        tracker = VinsTracker(VinsParams(forward_backward=forward_backward, clahe=False))
        start = tracker.track(frames[0])
        origin = dict(zip(start.ids, start.pixels))
        tracker.track(frames[1])
        last = tracker.track(frames[2])
        old = last.ages == 3
        error = np.linalg.norm(last.pixels[old] - np.array([origin[i] for i in last.ids[old]]) - shifts[2], axis=1)
        return int(np.count_nonzero(error > 1.0)), tracker.last_drops.get("forward_backward", 0)

    wrong_without, _ = wrong_tracks(False)
    wrong_with, dropped = wrong_tracks(True)
    assert wrong_without > 0  # the occluder fools plain LK (and the F-matrix test) somewhere
    assert wrong_with == 0 and dropped >= wrong_without


def test_fundamental_ransac_rejects_mismatched_points():
    rng = np.random.default_rng(0)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    X = np.column_stack([rng.uniform(-2, 2, 80), rng.uniform(-1.5, 1.5, 80), rng.uniform(3, 9, 80)])
    R = cv2.Rodrigues(np.array([0.0, 0.05, 0.01]))[0]
    t = np.array([0.3, 0.05, 0.1])

    def project(P):
        q = P @ K.T
        return q[:, :2] / q[:, 2:]

    a, b = project(X), project(X @ R.T + t)
    bad = np.zeros(80, bool)
    bad[::8] = True
    b[bad] += rng.choice([-1, 1], (bad.sum(), 2)) * rng.uniform(8, 15, (bad.sum(), 2))
    inliers = fundamental_inliers(a, b, K, (240, 320), VinsParams())
    assert not np.any(inliers[bad])
    assert inliers[~bad].mean() > 0.95


def test_exclusion_mask_is_an_exact_disc_and_greedy_prefers_the_given_order():
    rng = np.random.default_rng(0)
    pts = np.vstack(
        [[[50.3, 40.7], [0.0, 0.0], [119.6, 99.2], [60.0, 20.0]], rng.uniform([-5, -5], [125, 105], (20, 2))]
    )
    v, u = np.mgrid[0:100, 0:120]
    for radius in (10.0, 7.3, 0.8):
        mask = exclusion_mask((100, 120), pts, radius)
        inside = np.zeros((100, 120), bool)
        for x, y in pts:
            inside |= (u - x) ** 2 + (v - y) ** 2 < radius**2
        np.testing.assert_array_equal(mask == 0, inside)
    assert exclusion_mask((100, 120), np.array([[60.0, 20.0]]), 10.0)[26, 68] == 255  # exactly 10 px away: not closer
    # Three points in a row 6 px apart, radius 10: visiting the middle first keeps only the middle.
    row = np.array([[0.0, 0.0], [6.0, 0.0], [12.0, 0.0]])
    assert greedy_min_distance(row, [1, 0, 2], 10.0).tolist() == [1]
    assert greedy_min_distance(row, [0, 1, 2], 10.0).tolist() == [0, 2]


def test_xivo_reports_only_mature_tracks_clustered_on_texture():
    frames, _, K, poses, scene = plane_sequence(10, step_m=(0.02, 0.01, 0.0), blobs=True, seed=2)
    params = XivoParams(max_features=120, min_track_age=4)
    xivo = track_frames("xivo", frames, params, K)
    vins = track_frames("vins", frames, VinsParams(), K)
    assert all(len(f) == 0 for f in xivo[:3])
    textured = PlaneScene(np.where(scene.texture != 128, 255, 0).astype(np.uint8), scene.distance, scene.texel_m)
    for k, out in enumerate(xivo[3:], start=3):
        assert 0 < len(out) <= 120 and np.all(out.ages >= 4)
        assert pairwise_min_distance(out.pixels) >= params.min_distance_px
        on_texture = cv2.dilate(textured.render(K, poses[k], (320, 240))[0][..., 0], np.ones((5, 5), np.uint8)) > 0
        assert np.all(on_texture[np.rint(out.pixels[:, 1]).astype(int), np.rint(out.pixels[:, 0]).astype(int)])
        # Clustered (Clark–Evans well below 1) and more clustered than the VINS spread.
        assert clark_evans(out.pixels, (240, 320)) < 0.8
        assert clark_evans(out.pixels, (240, 320)) < clark_evans(vins[k].pixels, (240, 320))


def test_xivo_lists_the_tracks_it_holds_back_so_a_depth_source_can_follow_them_from_birth():
    frames, _, K, _, _ = plane_sequence(8, step_m=(0.02, 0.01, 0.0), blobs=True, seed=2)
    tracker = XivoTracker(XivoParams(max_features=40, min_track_age=4), K)
    for k, frame in enumerate(frames):
        out = tracker.track(frame)
        held, live = out.unreported, out.live()
        assert len(out) + len(held) == tracker.live_tracks == len(live)
        assert not set(out.ids.tolist()) & set(held.ids.tolist())
        assert np.all(held.ages < 4) or len(out) == 40  # young, or mature beyond the reported cap
        assert live.ids[: len(out)].tolist() == out.ids.tolist()  # the reported ones first
        if k < 3:
            assert len(out) == 0 and len(held) > 0  # the warm-up: every track is still young


def test_xivo_fast_floor_fills_plain_texture_only_where_strong_corners_run_out():
    # Blobs on a faint texture: FAST-20 finds corners on the blobs only, a floor of 5 on the faint ground too.
    rng = np.random.default_rng(4)
    faint = (128 + 6 * rng.standard_normal((240, 320))).clip(0, 255).astype(np.uint8)
    faint = cv2.GaussianBlur(faint, (0, 0), 1.0)
    frame = faint.copy()
    frame[60:120, 60:140] = np.where(random_texture(80, rng)[:60, :80] > 128, 255, 0)
    image = np.dstack([frame] * 3)
    strong = XivoTracker(XivoParams(max_features=50, min_track_age=1, fast_min_threshold=None), None)
    floored = XivoTracker(XivoParams(max_features=50, min_track_age=1, fast_min_threshold=5), None)
    a, b = strong.track(image).live(), floored.track(image).live()

    def on_blob(t):
        return (t.pixels[:, 0] >= 55) & (t.pixels[:, 0] < 145) & (t.pixels[:, 1] >= 55) & (t.pixels[:, 1] < 125)

    assert np.all(on_blob(a)) and len(b) > len(a)
    assert set(map(tuple, a.pixels.tolist())) <= set(map(tuple, b.pixels.tolist()))  # the strong pass comes first
    assert np.count_nonzero(~on_blob(b)) > 0
    assert pairwise_min_distance(b.pixels) >= floored.params.min_distance_px
    with pytest.raises(InputError, match="fast_min_threshold"):
        XivoParams(fast_min_threshold=30)


def test_flat_grey_frames_give_no_tracks_without_crashing():
    grey = [np.full((120, 160, 3), 128, np.uint8)] * 4
    for name in ("vins", "xivo"):
        assert all(len(f) == 0 for f in track_frames(name, grey))


def test_tracker_settings_are_validated():
    with pytest.raises(InputError, match="window_px"):
        VinsParams(window_px=20)
    with pytest.raises(InputError, match="max_features"):
        VinsTracker({"max_features": 0})
    with pytest.raises(InputError, match=r"xivo tracker: unknown key\(s\) \[.fast_treshold.\]"):
        XivoTracker({"fast_treshold": 10})
    with pytest.raises(InputError, match="max_tracks"):
        XivoParams(max_features=100, max_tracks=50)
    tracker = VinsTracker()
    tracker.track(np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(InputError, match="changed size"):
        tracker.track(np.zeros((61, 80, 3), np.uint8))
