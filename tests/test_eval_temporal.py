"""Temporal metrics (eval.temporal) on scenes whose depth is known in closed form: fronto-parallel rectangles
ray-cast from posed pinhole cameras."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import H, K, W, pose

from visynth.base.errors import InputError
from visynth.eval import temporal as T


def render(T_world_cam: np.ndarray, rects) -> np.ndarray:
    """Planar depth of world rectangles z = c, x in [x0, x1], y in [y0, y1] (None: unbounded), nearest wins."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays @ T_world_cam[:3, :3].T
    origin = T_world_cam[:3, 3]
    depth = np.full((H, W), np.inf)
    for c, bounds in rects:
        lam = (c - origin[2]) / d[..., 2]
        p = origin + lam[..., None] * d
        hit = lam > 0
        if bounds is not None:
            x0, x1, y0, y1 = bounds
            hit &= (p[..., 0] >= x0) & (p[..., 0] <= x1) & (p[..., 1] >= y0) & (p[..., 1] <= y1)
        depth = np.where(hit & (lam < depth), lam, depth)  # planar depth: the ray has z = 1 in the camera
    return np.where(np.isfinite(depth), depth, 0.0)


def test_ground_truth_as_prediction_scores_about_zero():
    scene = [(6.0, None), (2.0, (-0.5, 0.3, -0.4, 0.4))]
    pa, pb = pose(), pose((1.0, 2.0, 0.5), (0.1, -0.03, 0.05))
    ga, gb = render(pa, scene), render(pb, scene)
    out = T.pair_tae(ga, gb, ga, gb, pa, pb, K)
    assert out["pixels"] > H * W  # most of both images, both directions
    assert out["tae"] < 0.3  # bilinear interpolation of the (smooth) planes only
    assert out["itae"] < 1.0  # 1/km, against inverse depths of 167..500 1/km


@pytest.mark.parametrize("s_a, s_b", [(1.0, 1.1), (1.3, 0.8)])
def test_a_known_scale_jitter_gives_its_value(s_a, s_b):
    # A wall at D and a sideways step: the carried depth keeps its z, so TAE and iTAE follow from the scales alone.
    D = 3.0
    pa, pb = pose(), pose(translation=(0.2, 0.0, 0.0))
    ga, gb = render(pa, [(D, None)]), render(pb, [(D, None)])
    out = T.pair_tae(s_a * ga, s_b * gb, ga, gb, pa, pb, K)
    expected = 50.0 * (abs(s_b - s_a) / s_b + abs(s_a - s_b) / s_a)
    assert out["tae"] == pytest.approx(expected, rel=1e-6)
    assert out["itae"] == pytest.approx(1000.0 * abs(1 / (s_b * D) - 1 / (s_a * D)), rel=1e-6)


def test_occluded_pixels_are_left_out():
    # A static camera; a near box crosses the view between the frames. Where it was and where it is, the ground
    # truth disagrees with itself, so those pixels drop out, and the ground truth still scores zero.
    p = pose()
    ga = render(p, [(5.0, None), (2.0, (-1.0, -0.6, -0.3, 0.3))])
    gb = render(p, [(5.0, None), (2.0, (0.4, 0.8, -0.3, 0.3))])
    moved = (ga != gb).sum()
    assert moved > 150
    corr = T.correspondences(ga, gb, p, p, K)
    assert corr.count == H * W - moved
    assert not np.any((ga != gb).reshape(-1)[corr.source])
    assert T.pair_tae(ga, gb, ga, gb, p, p, K)["tae"] == pytest.approx(0.0, abs=1e-9)
    # without the occlusion test the same frames would score the crossing box
    loose = T.correspondences(ga, gb, p, p, K, occlusion_rtol=np.inf)
    assert T.pair_errors(ga, gb, K, loose)["tae"] > 5.0


def test_parallax_occlusion_behind_a_box():
    # The camera steps sideways past a near box: the wall it uncovers has no source in the first frame.
    scene = [(6.0, None), (1.5, (-0.2, 0.2, -0.2, 0.2))]
    pa, pb = pose(), pose(translation=(0.25, 0.0, 0.0))
    ga, gb = render(pa, scene), render(pb, scene)
    corr = T.correspondences(ga, gb, pa, pb, K)
    landed = np.zeros((H, W), bool)
    landed[np.round(corr.v).astype(int), np.round(corr.u).astype(int)] = True
    box_b = gb < 3.0
    wall_rows = np.flatnonzero(box_b.any(axis=1))
    # right of the box in b, a strip of wall f * t * (1/1.5 - 1/6) = 5 px wide was hidden in a: no
    # correspondence lands there (a pixel of slack at each side)
    cols = np.flatnonzero(box_b[wall_rows[len(wall_rows) // 2]])
    hidden = slice(cols[-1] + 2, cols[-1] + 5)
    assert not landed[wall_rows[2:-2], hidden].any()
    assert T.pair_tae(ga, gb, ga, gb, pa, pb, K)["tae"] < 0.3


def test_ga_jitter_is_the_sd_of_the_log_scale_rate():
    a, dt = 0.05, 0.1
    scales = np.exp(a * np.array([1, -1, 1, -1, 1]))
    assert T.rate_jitter(np.log(scales), dt * np.arange(5)) == pytest.approx(2 * a / dt)
    # a constant drift is not jitter
    assert T.rate_jitter(0.3 * np.arange(6), np.arange(6) * 0.5) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(InputError, match="increase"):
        T.rate_jitter([1, 2, 3], [0, 0, 1])


def test_accumulator_pairs_only_consecutive_frames_of_one_sequence():
    D = 3.0
    frames = []
    for seq, index, scale in (
        ("s1", 0, 1.0),
        ("s1", 1, 1.1),
        (None, 2, 0),
        ("s1", 3, 0.9),
        ("s2", 4, 1.0),
        ("s2", 6, 1.2),
    ):
        if seq is None:  # a degenerate frame
            frames.append(None)
            continue
        p = pose(translation=(0.05 * index, 0, 0))
        g = render(p, [(D, None)]).astype(np.float32)
        frames.append(T.TemporalFrame(seq, index, 0.1 * index, p, K, g, g > 0, {"GA only": scale * g}, scale, 0.0))
    acc = T.TemporalAccumulator(["GA only"])
    for f in frames:
        acc.skip() if f is None else acc.add(f)
    overall = acc.overall()
    assert overall["GA only"]["pairs"] == 2  # (s1 0,1) and (s2 4,6: every other frame kept); 1 -> 3 is broken
    tae = lambda a, b: 50.0 * (abs(b - a) / b + abs(a - b) / a)  # noqa: E731
    assert overall["GA only"]["tae"] == pytest.approx((tae(1.0, 1.1) + tae(1.0, 1.2)) / 2, rel=1e-5)
    assert overall["sequences"] == 2


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    from tests.helpers import generated

    return generated(tmp_path_factory.mktemp("temporal") / "data" / "seq", frames=5, width=64, height=48)


def test_rendered_ground_truth_scores_about_zero(rendered):
    # the renderer's depth, poses and K agree with the metric's geometry (pixel centres, camera axes, T_world_cam)
    from visynth.training.sources import frame_groups

    samples = [f.sample for f in frame_groups("visynth", rendered.parent)[0].frames()]
    for a, b in zip(samples, samples[1:]):
        out = T.pair_tae(a.depth_gt_m, b.depth_gt_m, a.depth_gt_m, b.depth_gt_m, a.pose, b.pose, a.K)
        assert out["pixels"] > 0.5 * 2 * H * W
        assert out["tae"] < 0.5


def test_eval_temporal_writes_its_table_and_json(rendered, tmp_path, capsys):
    import json

    from tests.helpers import run_in_process

    for ga in ("none", "filter:0.5", "kalman:0.05"):
        out = tmp_path / ga.replace(":", "_")
        args = ["eval", "--checkpoint", "none", "--dataset", f"visynth:{rendered.parent}", "--sparse", "uniform:40"]
        flags = ["--temporal", "--temporal-ga", ga, "--figures", "0", "--quiet", "--out", out]
        done = run_in_process(capsys, *args, *flags)
        assert done.returncode == 0, done.stderr
        result = json.loads((out / "results.json").read_text())
        overall = result["temporal"]["overall"]
        assert overall["GA only"]["pairs"] == 4
        assert overall["GA only"]["tae"] > 0
        assert result["config"]["temporal_ga"]["mode"] == ga.split(":")[0]
        assert "Temporal consistency" in (out / "results.md").read_text()
        assert all(row["ga_scale"] > 0 for row in result["frames"])
    bad = run_in_process(capsys, *args, "--temporal-ga", "ema", "--out", tmp_path / "bad")
    assert bad.returncode == 2 and "--temporal-ga" in bad.stderr


# ------------------------------------------------------------------------------------------- temporal GA


def _fit(scale, shift, n=20, status=0):
    from visynth.training.align import GlobalAlignment

    return GlobalAlignment(*(np.asarray(x) for x in (float(scale), float(shift), n, np.int8(status))))


def test_exponential_filter_steps_by_its_gain():
    from visynth.training.temporal import ExponentialFilter

    f = ExponentialFilter(0.5)
    assert float(f.update("s", 0.0, _fit(2.0, 0.1)).scale) == pytest.approx(2.0)
    out = f.update("s", 0.1, _fit(4.0, 0.3))
    gain = 1 - np.exp(-0.1 / 0.5)
    assert float(out.scale) == pytest.approx(np.exp(np.log(2.0) + gain * np.log(2.0)))
    assert float(out.shift) == pytest.approx(0.1 + gain * 0.2)
    # a degenerate fit passes as it is and leaves the state; a new sequence starts from its own fit
    assert float(f.update("s", 0.2, _fit(1.0, 0.0, n=1, status=1)).scale) == 1.0
    assert float(f.update("r", 0.0, _fit(5.0, 0.0)).scale) == pytest.approx(5.0)


def test_kalman_filter_is_causal_and_steadier_than_per_frame_fits():
    from visynth.training.align import fit_global_alignment
    from visynth.training.temporal import KalmanFilter

    rng = np.random.default_rng(0)
    truth = (2.0, 0.05)
    per_frame, filtered = [], []
    f = KalmanFilter(0.05)
    frames = []
    for i in range(40):
        z = rng.uniform(0.1, 1.0, 12)
        v = truth[0] * z + truth[1] + rng.normal(0, 0.05, z.size)
        frames.append((z, v))
        fit = fit_global_alignment(z[None], v[None], np.ones((1, z.size), bool))
        per_frame.append(float(fit.scale))
        out = f.update("s", 0.1 * i, fit, z, v)
        filtered.append(float(out.scale))
    assert np.std(np.diff(filtered)) < 0.5 * np.std(np.diff(per_frame))
    assert abs(np.mean(filtered[10:]) - truth[0]) < 0.1
    # causal: the first 20 outputs do not depend on what comes after
    g = KalmanFilter(0.05)
    prefix = []
    for i, (z, v) in enumerate(frames[:20]):
        fit = fit_global_alignment(z[None], v[None], np.ones((1, z.size), bool))
        prefix.append(float(g.update("s", 0.1 * i, fit, z, v).scale))
    np.testing.assert_array_equal(prefix, filtered[:20])


@pytest.mark.parametrize("text, message", [("kalman:x", "number"), ("filter:-1", "> 0"), ("ema", "expected")])
def test_temporal_ga_grammar(text, message):
    from visynth.training.temporal import TemporalGA

    assert TemporalGA.parse("kalman").text == "kalman:0.05"
    assert TemporalGA.parse(None).enabled is False
    with pytest.raises(InputError, match=message):
        TemporalGA.parse(text)


def test_an_inverted_fit_is_counted_and_held():
    from visynth.training.temporal import ExponentialFilter, KalmanFilter

    seq = T.SequenceTemporal("s", scales=[1.0, 1.1, -0.2, 1.0, 1.1], shifts=[0.0] * 5, times=[0, 0.1, 0.2, 0.3, 0.4])
    summary = seq.summary()
    assert summary["ga_inverted_frames"] == 1
    assert summary["ga_log_scale_jitter"] == pytest.approx(
        np.std(np.diff(np.log([1.0, 1.1, 1.0, 1.1])) / [0.1, 0.2, 0.1])
    )
    f = ExponentialFilter(0.5)
    f.update("s", 0.0, _fit(2.0, 0.1))
    assert float(f.update("s", 0.1, _fit(-1.0, 0.1)).scale) == pytest.approx(2.0)
    k = KalmanFilter(0.05)
    z = np.linspace(0.2, 1.0, 10)
    k.update("s", 0.0, _fit(2.0, 0.0), z, 2.0 * z)
    assert float(k.update("s", 0.1, _fit(-1.0, 0.0), z, -1.0 * z).scale) > 0
    assert float(KalmanFilter(0.05).update("r", 0.0, _fit(-1.0, 0.0), z, -z).scale) == -1.0  # nothing to hold
