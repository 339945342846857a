import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.scenes.description import Light
from visynth.scenes.lighting import blackbody_rgb, illuminant_rgb
from visynth.sim.realism import (
    AWB_STRENGTH,
    LUMA_REC709,
    DepthArtefactReport,
    RealismSettings,
    StereoDepthSettings,
    apply,
    band_of_row,
    capture,
    depth_edges,
    encode,
    linear_to_srgb,
    linear_to_srgb_uint8,
    sample_times,
    sensor_signal,
    srgb_to_linear,
    stereo_depth_artefacts,
    white_balance_gains,
)
from visynth.sim.render.base import RenderedFrame

H, W = 48, 64


def frame(value=0.5, depth=1.0):
    rgb = np.full((H, W, 3), linear_to_srgb_uint8(np.array(value)), np.uint8)
    return RenderedFrame(rgb, np.full((H, W), depth, np.float32), np.ones((H, W), np.int32))


def test_srgb_known_values_and_round_trip():
    assert linear_to_srgb_uint8(np.array([0.0, 0.5, 1.0])).tolist() == [0, 188, 255]  # 0.5 -> 0.7354
    assert np.isclose(linear_to_srgb(0.0031308), 0.04045, atol=1e-6)  # the curve's two pieces meet
    codes = np.arange(256, dtype=np.uint8)
    assert np.array_equal(linear_to_srgb_uint8(srgb_to_linear(codes)), codes)
    assert np.allclose(srgb_to_linear(codes / 255.0), srgb_to_linear(codes))
    # 8-bit linear codes take the table: the very bytes of the float path
    assert np.array_equal(linear_to_srgb_uint8(codes), linear_to_srgb_uint8(codes / 255.0))
    assert linear_to_srgb_uint8(np.array([[0, 128]], np.uint8)).tolist() == [[0, 188]]  # 128/255 -> 0.7372


def test_defaults_change_nothing():
    f = frame()
    out, report = apply(f, RealismSettings())
    assert report is None
    assert (
        np.array_equal(out.rgb, f.rgb)
        and np.array_equal(out.depth, f.depth)
        and np.array_equal(out.instance, f.instance)
    )
    calls = []
    out2, _ = capture(lambda T: calls.append(T) or f, lambda t: np.eye(4), 0.3, RealismSettings())
    assert len(calls) == 1 and np.array_equal(out2.rgb, f.rgb)


def test_exposure_and_gamma():
    rng = np.random.default_rng(0)
    lin = np.full((4, 4, 3), 0.2)
    doubled = sensor_signal(lin, RealismSettings(exposure_ev=1.0), rng)
    assert np.allclose(doubled, 0.4)
    assert np.array_equal(encode(np.full(3, 2.0)), [255, 255, 255])  # saturation
    g = encode(np.full(3, 0.2), gamma=2.0)
    assert np.all(np.abs(g / 255.0 - linear_to_srgb(0.2) ** 0.5) <= 0.5 / 255)


def test_white_balance_takes_out_its_share_of_the_lights_colour():
    """White (D65) light needs no gains; under a 2700 K lamp a grey surface keeps 1 - AWB_STRENGTH of its
    cast (in log chromaticity, from D65) and its luminance; the scene's light mixes its lamps by intensity
    with the white ambient."""
    d65 = np.array(blackbody_rgb(6500.0))

    def log_chroma(rgb):
        rgb = np.asarray(rgb) / d65
        return np.log(rgb[[0, 2]] / rgb[1])

    assert np.allclose(white_balance_gains(d65), 1.0)
    lamp = np.array(blackbody_rgb(2700.0))
    seen = 0.3 * lamp * white_balance_gains(lamp)
    assert np.allclose(log_chroma(seen), (1.0 - AWB_STRENGTH) * log_chroma(lamp))
    assert np.isclose(seen @ LUMA_REC709, 0.3 * lamp @ LUMA_REC709)
    warm = Light("area", color=tuple(lamp), intensity=0.8)
    assert np.allclose(illuminant_rgb([warm], 0.0), lamp)
    assert np.allclose(illuminant_rgb([], 0.4), 1.0)
    mixed = illuminant_rgb([warm], 0.4)
    assert np.allclose(mixed, (0.8 * lamp + 0.4) / (0.8 * lamp + 0.4).max())


@pytest.mark.parametrize("level", [0.05, 0.4])
def test_shot_noise_is_poisson_and_read_noise_is_constant(level):
    lin = np.full((200, 200, 3), level)
    n = 500.0
    shot = sensor_signal(lin, RealismSettings(photons_at_white=n), np.random.default_rng(1))
    assert abs(shot.mean() - level) < 3 * np.sqrt(level / n / shot.size)
    assert np.isclose(shot.var(), level / n, rtol=0.03)  # Poisson: variance = mean photo-electrons
    read = sensor_signal(lin, RealismSettings(read_noise=0.01), np.random.default_rng(2))
    assert np.isclose(read.std(), 0.01, rtol=0.02)


def test_noise_is_seeded_per_frame_and_independent_of_depth_settings():
    f = frame(0.3)
    s = RealismSettings(seed=4, photons_at_white=200.0, read_noise=0.01)
    a, _ = apply(f, s, key=7)
    b, _ = apply(f, s, key=7)
    c, _ = apply(f, s, key=8)
    d, _ = apply(f, RealismSettings(seed=5, photons_at_white=200.0, read_noise=0.01), key=7)
    e, _ = apply(
        f, RealismSettings(seed=4, photons_at_white=200.0, read_noise=0.01, depth=StereoDepthSettings()), key=7
    )
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.rgb, e.rgb)
    assert not np.array_equal(a.rgb, c.rgb) and not np.array_equal(a.rgb, d.rgb)


class BarWorld:
    """A fake renderer: black image with a white column at x = pose translation (pixels); depth = 2."""

    def __init__(self):
        self.calls = []

    def render(self, T):
        self.calls.append(T[0, 3])
        rgb = np.zeros((H, W, 3), np.uint8)
        rgb[:, int(round(T[0, 3]))] = 255
        return RenderedFrame(rgb, np.full((H, W), 2.0, np.float32), np.full((H, W), 1, np.int32))


def pose_moving(speed_px_per_s, x0=10.0):
    def pose_at(t):
        T = np.eye(4)
        T[0, 3] = x0 + speed_px_per_s * t
        return T

    return pose_at


def test_motion_blur_averages_sub_frame_renders_in_linear_light():
    world = BarWorld()
    s = RealismSettings(exposure_time_s=0.05, motion_blur_samples=5)
    out, _ = capture(world.render, pose_moving(200.0), 0.1, s)  # 200 px/s over 50 ms: the bar moves 10 px
    assert len(world.calls) == 5  # the middle sample is the frame time itself: rendered once
    assert np.allclose(sorted(world.calls), 30.0 + 200.0 * 0.05 * (np.arange(5) + 0.5 - 2.5) / 5)
    cols = np.nonzero(out.rgb[0, :, 0])[0]
    assert cols.tolist() == [26, 28, 30, 32, 34]
    # Each column was white for 1/5 of the exposure: linear 0.2, not 255 / 5 in sRGB codes.
    assert np.all(out.rgb[:, cols, 0] == linear_to_srgb_uint8(np.array(0.2)))
    assert np.all(out.depth == 2.0)


def test_rolling_shutter_exposes_row_bands_at_their_own_times():
    def render(T):
        v = np.full((H, W, 3), T[0, 3], np.float64)  # linear brightness = the pose's time
        return RenderedFrame(linear_to_srgb_uint8(v), np.ones((H, W), np.float32), np.ones((H, W), np.int32))

    def pose_at(t):
        T = np.eye(4)
        T[0, 3] = t
        return T

    s = RealismSettings(rolling_shutter_s=0.4, rolling_shutter_bands=4)
    out, _ = capture(render, pose_at, 0.5, s)
    rows = srgb_to_linear(out.rgb[:, 0, 0])
    expected = 0.5 + 0.4 * ((band_of_row(H, 4) + 0.5) / 4 - 0.5)  # 0.35, 0.45, 0.55, 0.65 top to bottom
    assert np.allclose(rows, expected, atol=0.004)
    assert band_of_row(H, 4).tolist() == [0] * 12 + [1] * 12 + [2] * 12 + [3] * 12
    times = sample_times(
        0.5,
        RealismSettings(rolling_shutter_s=0.4, rolling_shutter_bands=4, exposure_time_s=0.02, motion_blur_samples=2),
    )
    assert times.shape == (4, 2) and np.allclose(times[:, 1] - times[:, 0], 0.01)


def test_depth_artefacts_remove_far_near_dark_and_edge_pixels():
    depth = np.full((H, W), 1.0)
    depth[20:30, 20:40] = 0.6  # a box in front of the wall: edges around it
    depth[:, :4] = 6.0  # beyond range
    depth[40:, 50:] = 0.1  # too close
    lin = np.full((H, W, 3), 0.5)
    lin[2:6, 44:60] = 0.005  # a dark patch
    rgb = linear_to_srgb_uint8(lin)
    s = StereoDepthSettings(min_m=0.2, max_m=5.0, far_dropout_start_m=5.0, dark_threshold=0.02, edge_px=2)
    out, report = stereo_depth_artefacts(depth, rgb, s, np.random.default_rng(0))
    assert out.dtype == np.float32
    assert np.all(out[:, :4] == 0) and np.all(out[40:, 50:] == 0) and np.all(out[2:6, 44:60] == 0)
    assert np.all(out[22:28, 23:37] == np.float32(0.6))  # box interior survives
    assert np.all(out[19:21, 20:40] == 0) and np.all(
        out[29:31, 20:40] == 0
    )  # 2 px either side of its top / bottom edges
    assert np.all(out[24, 17] == 1.0) and out[24, 18] == 0  # 2 px band: columns 18,19 | 20,21
    assert report.far == H * 4 and report.dark == 4 * 16 and report.near == 8 * 14
    assert report.valid_before == H * W and report.valid_after == int((out > 0).sum())
    assert isinstance(report, DepthArtefactReport)


def test_far_dropout_ramp_and_depth_noise_grow_with_depth():
    depth = np.full((400, 400), 4.0)  # halfway up the 3..5 m ramp
    lin = np.full((400, 400, 3), 0.5)
    s = StereoDepthSettings(dark_threshold=0.0, edge_px=0)
    out, report = stereo_depth_artefacts(depth, linear_to_srgb_uint8(lin), s, np.random.default_rng(3))
    assert abs(report.far / depth.size - 0.5) < 0.01
    noisy, _ = stereo_depth_artefacts(
        np.full((300, 300), 2.0),
        linear_to_srgb_uint8(np.full((300, 300, 3), 0.5)),
        StereoDepthSettings(dark_threshold=0.0, edge_px=0, noise_at_1m_m=0.005),
        np.random.default_rng(4),
    )
    assert np.isclose(noisy.std(), 0.005 * 4.0, rtol=0.03)  # sigma(z) = sigma(1 m) * z^2


def test_depth_edges_mark_both_sides_and_sky():
    d = np.ones((5, 6))
    d[:, 3:] = 2.0
    d[0, 0] = 0.0
    e = depth_edges(d, 0.05)
    assert e[2].tolist() == [False, False, True, True, False, False]
    assert e[0, 1] and e[1, 0] and not e[0, 0]  # neighbours of a pixel without depth; the empty pixel itself has none


def test_settings_validation_and_dict_round_trip():
    for bad in (
        dict(gamma=0),
        dict(photons_at_white=-1.0),
        dict(read_noise=-0.1),
        dict(motion_blur_samples=0),
        dict(motion_blur_samples=3),
        dict(rolling_shutter_bands=0),
        dict(seed=-1),
        dict(exposure_ev=float("nan")),
    ):
        with pytest.raises(InputError, match="realism"):
            RealismSettings(**bad)
    with pytest.raises(InputError, match="max_m"):
        StereoDepthSettings(min_m=3.0, max_m=2.0)
    with pytest.raises(InputError, match=r"realism settings: unknown key\(s\) \['blur'\]"):
        RealismSettings.from_dict({"blur": 3})
    with pytest.raises(InputError, match=r"realism depth: unknown key\(s\) \['range'\]"):
        RealismSettings.from_dict({"depth": {"range": 3}})
    s = RealismSettings(seed=2, photons_at_white=100.0, depth=StereoDepthSettings(edge_px=3))
    assert RealismSettings.from_dict(s.to_dict()) == s
    with pytest.raises(InputError, match="capture"):
        apply(frame(), RealismSettings(exposure_time_s=0.01, motion_blur_samples=2))
