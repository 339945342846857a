"""The temporally coherent stand-in (training.mono.coherent): errors anchored to the world and a slow drift."""

from __future__ import annotations

import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.training.mono.coherent import FrameView
from visynth.training.mono.simulated import SimulatedEstimator
from visynth.training.mono.spec import MonoChoice

H, W = 40, 60
K = np.array([[40.0, 0, 29.5], [0, 40.0, 19.5], [0, 0, 1]])
RGB = np.zeros((H, W, 3), np.uint8)


def wall(depth=4.0) -> np.ndarray:
    return np.full((H, W), depth, np.float32)


def at(x=0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[0, 3] = x
    return pose


def no_affine(**errors) -> SimulatedEstimator:
    # no shift and no noise, so the output is a per-frame constant times inverse depth times the error factors
    errors = {"noise": 0.0, "frame_noise": 0.0, **errors}
    return SimulatedEstimator(seed=3, affine_shift=(0.0, 0.0), edge_blur_px=0.0, **errors)


def test_the_scale_field_moves_with_the_world():
    # A sideways step of f * t / D = 40 * 0.5 / 4 = 5 px: pixel (r, c) of b sees what (r, c + 5) of a saw.
    est = no_affine(scale_field=0.3, world_length_m=0.5, drift=0.0)
    a = est.predict(RGB, name="s_000000", depth=wall(), view=FrameView("s", 0.0, at(0.0), K))
    b = est.predict(RGB, name="s_000001", depth=wall(), view=FrameView("s", 0.1, at(0.5), K))
    ratio = a[:, 5:] / b[:, :-5]
    assert np.ptp(np.log(ratio)) < 1e-5  # one constant: the same world point, the same error
    assert np.ptp(np.log(a)) > 0.2  # the field is there
    # the per-frame stand-in draws a new field each frame
    flicker = SimulatedEstimator(seed=3, affine_shift=(0.0, 0.0), noise=0.0, edge_blur_px=0.0, per_frame=1)
    fa = flicker.predict(RGB, name="s_000000", depth=wall(), view=FrameView("s", 0.0, at(0.0), K))
    fb = flicker.predict(RGB, name="s_000001", depth=wall(), view=FrameView("s", 0.1, at(0.5), K))
    assert np.ptp(np.log(fa[:, 5:] / fb[:, :-5])) > 0.05


def test_object_pushes_hold_for_a_sequence_and_differ_between_sequences():
    est = no_affine(scale_field=0.0, object_push=0.3, drift=0.0)
    ids = np.zeros((H, W), np.int32)
    ids[:, W // 2 :] = 7
    view = lambda seq, t: FrameView(seq, t, at(), K)  # noqa: E731
    outs = [
        est.predict(RGB, name=f"{s}_{t}", depth=wall(), instances=ids, view=view(s, t))
        for s, t in (("s", 0.0), ("s", 3.0), ("r", 0.0))
    ]
    contrast = [float(np.log(o[0, -1] / o[0, 0])) for o in outs]
    assert contrast[0] == pytest.approx(contrast[1], abs=1e-6)
    assert abs(contrast[0] - contrast[2]) > 1e-3


def test_the_global_drift_is_slow():
    est = no_affine(scale_field=0.0, object_push=0.0, drift=0.2, drift_period_s=10.0)
    scale = [
        float(est.predict(RGB, name=f"s_{i}", depth=wall(), view=FrameView("s", 0.1 * i, at(), K))[0, 0])
        for i in range(60)
    ]
    steps = np.abs(np.diff(np.log(scale)))
    # |d log s / dt| <= drift * sqrt(2 / 4) * sum of 4 frequencies (periods >= 5 s) -> <= 0.2 * 0.71 * 5.03 / s
    assert steps.max() <= 0.2 * np.sqrt(0.5) * 4 * 2 * np.pi / 5.0 * 0.1 + 1e-9
    assert np.ptp(np.log(scale)) > 0.01  # it does drift


def test_frame_noise_is_drawn_per_frame_on_a_sequence_only():
    # A wall, no field, pushes or drift: the output is c * (1 + hypot(noise, frame_noise) * n), n ~ N(0, 1) per pixel.
    est = no_affine(scale_field=0.0, object_push=0.0, drift=0.0, noise=0.03, frame_noise=0.04)
    a = est.predict(RGB, name="s_000000", depth=wall(), view=FrameView("s", 0.0, at(), K))
    b = est.predict(RGB, name="s_000001", depth=wall(), view=FrameView("s", 0.1, at(), K))
    for out in (a, b):
        relative = out / np.mean(out) - 1.0
        # sd 0.05 = hypot(0.03, 0.04); the sd of 2400 samples' sd is 0.05 / sqrt(2 * 2400) = 0.0007
        assert np.std(relative) == pytest.approx(0.05, abs=0.004)
    assert np.corrcoef(a.ravel(), b.ravel())[0, 1] < 0.1  # drawn anew each frame
    # the per-frame stand-in (and a single image) ignores frame_noise: it is the stand-in before issue 25
    kw = dict(seed=3, affine_shift=(0.0, 0.0), edge_blur_px=0.0, per_frame=1)
    view = FrameView("s", 0.0, at(), K)
    np.testing.assert_array_equal(
        SimulatedEstimator(frame_noise=0.5, **kw).predict(RGB, name="x", depth=wall(), view=view),
        SimulatedEstimator(frame_noise=0.0, **kw).predict(RGB, name="x", depth=wall(), view=view),
    )


def test_without_a_view_it_is_the_per_frame_stand_in():
    est = SimulatedEstimator(seed=1)
    plain = SimulatedEstimator(seed=1, per_frame=1)
    depth = wall() + np.linspace(0, 1, W, dtype=np.float32)
    np.testing.assert_array_equal(est.predict(RGB, name="x", depth=depth), plain.predict(RGB, name="x", depth=depth))


def test_settings_are_checked_and_parsed():
    assert MonoChoice.parse("simulated:0:per_frame=1").build().errors.per_frame == 1
    with pytest.raises(InputError, match="per_frame"):
        MonoChoice.parse("simulated:0:per_frame=2")
    with pytest.raises(InputError, match="world_length_m"):
        SimulatedEstimator(world_length_m=0)
    with pytest.raises(InputError, match="frame_noise"):
        SimulatedEstimator(frame_noise=-0.1)
