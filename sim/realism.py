"""Sensor realism: seeded post-processing of rendered frames, the same for every renderer back-end.

Every effect is off unless asked for: ``RealismSettings()`` changes nothing. The steps follow a camera:

1. **Light over the exposure** (needs re-rendering, so ``capture`` takes a ``render(pose)`` callable and
   a ``pose_at(t)`` function). Motion blur: the image is the mean, in linear light, of
   ``motion_blur_samples`` renders at evenly spaced times across ``exposure_time_s`` centred on the
   frame time. Rolling shutter: rows are read out top to bottom over ``rolling_shutter_s``; the image is
   composed of ``rolling_shutter_bands`` horizontal bands, each exposed (and blurred) around its own
   time; the frame time is the middle of the read-out.
2. **Exposure**: linear light times ``2 ** exposure_ev``.
3. **Sensor noise**, in linear light where 1.0 is full scale: shot noise (a white pixel collects
   ``photons_at_white`` photo-electrons, Poisson-distributed) plus Gaussian read noise of
   ``read_noise`` (full-scale units); then the sensor saturates at 1.
4. **Encoding**: the sRGB curve, then a display ``gamma`` (v ** (1 / gamma); 1 = plain sRGB), 8 bits.

Ground-truth depth and instance ids come from the render at the frame time (the pose the sequence
records). ``StereoDepthSettings`` optionally turns that depth into what an active-stereo camera like the
RealSense D435i VOID used returns: pixels missing beyond the range (with a ramp of random dropouts
before it), too close, on dark surfaces (too little returned IR pattern) and along depth edges
(occlusion shadows), plus depth noise growing with depth squared. Removed pixels get depth 0 (VOID's
"no value") and are counted per cause in a ``DepthArtefactReport``.

Renders arrive as 8-bit sRGB, so the linear light computed here carries 8-bit quantisation (visible only
in the darkest tones). Random draws come from ``base.seeding.stream(seed, "realism", ..., key)``: one
stream per frame key and per effect, so the image noise never changes the depth artefacts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes.lighting import blackbody_rgb
from visynth.sim.render.base import METER_KEY, RenderedFrame

LUMA_REC709 = np.array([0.2126, 0.7152, 0.0722])


# ---------------------------------------------------------------- sRGB: the one place it is encoded


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """sRGB-encoded values (uint8 0-255, or floats 0-1) -> linear light in [0, 1] (IEC 61966-2-1)."""
    a = np.asarray(rgb)
    x = a / 255.0 if a.dtype == np.uint8 else np.clip(a.astype(np.float64), 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    """Linear light -> sRGB-encoded floats in [0, 1] (clipped: the sensor / display saturates)."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1.0 / 2.4) - 0.055)


def linear_to_srgb_uint8(linear: np.ndarray) -> np.ndarray:
    """Linear light -> 8-bit sRGB: what Blender's 'Standard' view transform writes to a PNG.

    8-bit linear codes (uint8, code / 255 = light) go through a 256-entry table of this same formula: the
    same bytes, ~30x faster on texture images."""
    a = np.asarray(linear)
    if a.dtype == np.uint8:
        return _SRGB_OF_LINEAR_CODE[a]
    return np.rint(linear_to_srgb(a) * 255.0).astype(np.uint8)


_SRGB_OF_LINEAR_CODE = np.rint(linear_to_srgb(np.arange(256) / 255.0) * 255.0).astype(np.uint8)
_LINEAR_OF_SRGB_CODE = srgb_to_linear(np.arange(256, dtype=np.uint8))


# ---------------------------------------------------------------- auto white balance and exposure (the camera)


HIGHLIGHT_HEADROOM = 0.8  # linear; sRGB 0.91: a bright, even sky near the protected share stays off white
# The share of the light's colour cast that the white balance removes, in log gain. Cameras under-correct
# warm light (a room under a 2700 K lamp still looks warm in a photo); docs/worlds.md has the figures.
# Cycles' frames are white-balanced; MuJoCo's carry little cast and are not (docs/worlds.md says why).
AWB_STRENGTH = 0.5
_D65 = np.array(blackbody_rgb(6500.0))  # the table's 6500 K: sRGB's white point, so white light needs no gain


def metered_ev(linear: np.ndarray, limit_ev: float = 10.0) -> float:
    """The exposure (in EV, within +-``limit_ev``) that takes a frame's log-average luminance to middle grey
    (``METER_KEY``, ISO 2720 reflected-light metering), as a camera's auto-exposure meters the whole frame."""
    Y = np.maximum(np.asarray(linear, dtype=np.float64) @ LUMA_REC709, 1e-4)
    return float(np.clip(np.log2(METER_KEY / np.exp(np.mean(np.log(Y)))), -limit_ev, limit_ev))


def white_balance_gains(light_rgb) -> np.ndarray:
    """A camera's auto white balance as per channel gains (3,), for a scene lit by ``light_rgb`` (linear,
    ``scenes.lighting.illuminant_rgb``): ``AWB_STRENGTH`` of the light's cast against white (D65) is divided
    out, in log gain, and a surface's luminance under that light is kept. The light is the scene's own, as
    a camera's estimate would be if it were right: a frame filled by one coloured surface under white light
    keeps its colour (a grey-world estimate would take it for the light's)."""
    light = np.asarray(light_rgb, dtype=np.float64)
    gains = (light / _D65) ** -AWB_STRENGTH
    return gains * (light @ LUMA_REC709) / ((light * gains) @ LUMA_REC709)


def auto_expose_srgb8(rgb: np.ndarray, limit_ev: float, clipped_share: float = 0.05) -> tuple[np.ndarray, float]:
    """An 8-bit sRGB frame re-exposed as a camera's auto-exposure would: (frame, ev). The light is metered
    on every 8th row and column (4,800 of a 640x480 frame's pixels); one gain on linear light is a 256-entry
    map of codes, applied with cv2.LUT. A gain above 1 clips what was near white, as a longer exposure
    would, so it is held down until at most ``clipped_share`` of the pixels exceed ``HIGHLIGHT_HEADROOM`` of
    full scale (a camera's highlight protection: a lamp or a window may burn out, a sky filling a third of
    the frame may not). ``limit_ev`` bounds the gain, since an 8-bit frame has no detail to lift out of
    black."""
    linear = _LINEAR_OF_SRGB_CODE[rgb[::8, ::8]]
    peaks = linear.max(axis=-1).ravel()
    k = min(len(peaks) - 1, int((1.0 - clipped_share) * len(peaks)))
    brightest = float(np.partition(peaks, k)[k])
    protect_ev = np.log2(HIGHLIGHT_HEADROOM / max(brightest, 1e-6))
    ev = min(metered_ev(linear, limit_ev), float(protect_ev))
    codes = np.rint(linear_to_srgb(_LINEAR_OF_SRGB_CODE * 2.0**ev) * 255.0).astype(np.uint8)
    return cv2.LUT(rgb, codes), ev


# ---------------------------------------------------------------- settings


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise InputError(message)


def _finite(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and bool(np.isfinite(v))


@dataclass(frozen=True)
class StereoDepthSettings:
    """Active-stereo depth artefacts. The defaults are illustrative D435i-like values (its minimum range
    is ~0.2 m; VOID keeps ground truth in 0.2-5 m), not a measured model. A zero switches a cause off."""

    min_m: float = 0.2  # closer than this: missing
    max_m: float = 5.0  # farther than this: missing
    far_dropout_start_m: float = 3.0  # missing with a probability rising linearly from here (0) to max_m (1)
    dark_threshold: float = 0.02  # linear luminance of the clean image below which depth is missing
    edge_px: int = 2  # pixels this close to a depth discontinuity are missing
    edge_relative_jump: float = 0.05  # a neighbour step larger than this fraction of the depth is an edge
    noise_at_1m_m: float = 0.0  # depth noise std at 1 m, growing with depth^2 (D435i: <= 2% at 2 m ~ 0.01)

    def __post_init__(self) -> None:
        for name in ("min_m", "max_m", "far_dropout_start_m", "dark_threshold", "edge_relative_jump", "noise_at_1m_m"):
            v = getattr(self, name)
            _check(_finite(v) and v >= 0, f"realism depth {name} must be a non-negative number, got {v!r}")
        _check(self.max_m > self.min_m, f"realism depth max_m ({self.max_m}) must exceed min_m ({self.min_m})")
        _check(
            self.far_dropout_start_m <= self.max_m,
            f"realism depth far_dropout_start_m ({self.far_dropout_start_m}) must not exceed max_m ({self.max_m})",
        )
        _check(
            self.dark_threshold < 1.0,
            f"realism depth dark_threshold must be below 1 (full scale), got {self.dark_threshold!r}",
        )
        _check(
            isinstance(self.edge_px, (int, np.integer)) and not isinstance(self.edge_px, bool) and self.edge_px >= 0,
            f"realism depth edge_px must be a non-negative integer, got {self.edge_px!r}",
        )


@dataclass(frozen=True)
class RealismSettings:
    """What ``capture`` / ``apply`` do; the defaults do nothing (see the module docstring)."""

    seed: int = 0
    exposure_ev: float = 0.0
    gamma: float = 1.0
    photons_at_white: float | None = None  # shot noise off when None
    read_noise: float = 0.0
    exposure_time_s: float = 0.0
    motion_blur_samples: int = 1  # 1 = no motion blur
    rolling_shutter_s: float = 0.0  # 0 = global shutter
    rolling_shutter_bands: int = 16
    depth: StereoDepthSettings | None = None  # no depth artefacts when None

    def __post_init__(self) -> None:
        _check(
            isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool) and self.seed >= 0,
            f"realism seed must be a non-negative integer, got {self.seed!r}",
        )
        _check(_finite(self.exposure_ev), f"realism exposure_ev must be a finite number, got {self.exposure_ev!r}")
        _check(_finite(self.gamma) and self.gamma > 0, f"realism gamma must be positive, got {self.gamma!r}")
        _check(
            self.photons_at_white is None or (_finite(self.photons_at_white) and self.photons_at_white > 0),
            f"realism photons_at_white must be positive (or absent for no shot noise), got {self.photons_at_white!r}",
        )
        for name in ("read_noise", "exposure_time_s", "rolling_shutter_s"):
            v = getattr(self, name)
            _check(_finite(v) and v >= 0, f"realism {name} must be a non-negative number, got {v!r}")
        for name in ("motion_blur_samples", "rolling_shutter_bands"):
            v = getattr(self, name)
            _check(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1,
                f"realism {name} must be a positive integer, got {v!r}",
            )
        _check(
            self.motion_blur_samples == 1 or self.exposure_time_s > 0,
            f"realism motion_blur_samples = {self.motion_blur_samples} needs exposure_time_s > 0",
        )
        if isinstance(self.depth, dict):
            object.__setattr__(self, "depth", dataclass_from_mapping(StereoDepthSettings, self.depth, "realism depth"))
        _check(
            self.depth is None or isinstance(self.depth, StereoDepthSettings),
            f"realism depth must be stereo-depth settings or absent, got {self.depth!r}",
        )

    @property
    def rerenders(self) -> bool:
        """True when the image needs renders at other times than the frame's (motion blur, rolling shutter)."""
        return self.motion_blur_samples > 1 or self.rolling_shutter_s > 0

    @property
    def changes_image(self) -> bool:
        return (
            self.rerenders
            or self.exposure_ev != 0
            or self.gamma != 1
            or self.photons_at_white is not None
            or self.read_noise > 0
        )

    @classmethod
    def from_dict(cls, d: dict, source: str = "realism settings") -> "RealismSettings":
        return dataclass_from_mapping(cls, d, source)

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------- image


def sample_times(t: float, settings: RealismSettings) -> np.ndarray:
    """(bands, samples) exposure times: band b of the rolling shutter is centred at
    t + readout * ((b + 0.5) / B - 0.5); its samples spread evenly over the exposure time around that."""
    B = settings.rolling_shutter_bands if settings.rolling_shutter_s > 0 else 1
    N = settings.motion_blur_samples
    band = settings.rolling_shutter_s * ((np.arange(B) + 0.5) / B - 0.5)
    sub = settings.exposure_time_s * ((np.arange(N) + 0.5) / N - 0.5) if N > 1 else np.zeros(1)
    return float(t) + band[:, None] + sub[None, :]


def band_of_row(height: int, bands: int) -> np.ndarray:
    """Which rolling-shutter band each image row belongs to (rows split evenly, top band first)."""
    return np.minimum(np.arange(height) * bands // height, bands - 1)


def sensor_signal(linear: np.ndarray, settings: RealismSettings, rng: np.random.Generator) -> np.ndarray:
    """Linear light (H, W, 3) -> what the sensor reads, in linear full-scale units: exposure, then shot
    noise (Poisson in photo-electrons) and read noise (Gaussian); not yet saturated."""
    x = np.asarray(linear, dtype=np.float64) * 2.0**settings.exposure_ev
    if settings.photons_at_white is not None:
        n = settings.photons_at_white
        x = rng.poisson(np.maximum(x, 0.0) * n) / n
    if settings.read_noise > 0:
        x = x + rng.normal(0.0, settings.read_noise, size=x.shape)
    return x


def encode(signal: np.ndarray, gamma: float = 1.0) -> np.ndarray:
    """Sensor signal -> 8-bit image: saturate at full scale, sRGB curve, then v ** (1 / gamma)."""
    encoded = linear_to_srgb(signal)
    if gamma != 1.0:
        encoded = encoded ** (1.0 / gamma)
    return np.rint(encoded * 255.0).astype(np.uint8)


def expose(linear: np.ndarray, settings: RealismSettings, rng: np.random.Generator) -> np.ndarray:
    """Linear light (H, W, 3) -> 8-bit sRGB through exposure, shot + read noise, saturation and gamma."""
    return encode(sensor_signal(linear, settings, rng), settings.gamma)


# ---------------------------------------------------------------- depth


@dataclass(frozen=True)
class DepthArtefactReport:
    """Pixels with ground-truth depth that each cause removed (one pixel may have several causes)."""

    valid_before: int
    valid_after: int
    near: int
    far: int
    dark: int
    edge: int

    def to_dict(self) -> dict:
        return asdict(self)


def depth_edges(depth: np.ndarray, relative_jump: float) -> np.ndarray:
    """Pixels on either side of a depth discontinuity: a 4-neighbour step above ``relative_jump`` times
    the nearer depth, or a neighbour without depth."""
    d = np.asarray(depth, dtype=np.float64)
    edge = np.zeros(d.shape, bool)
    for a, b, sl_a, sl_b in (
        (d[:, :-1], d[:, 1:], (slice(None), slice(None, -1)), (slice(None), slice(1, None))),
        (d[:-1, :], d[1:, :], (slice(None, -1), slice(None)), (slice(1, None), slice(None))),
    ):
        step = (np.abs(a - b) > relative_jump * np.minimum(a, b)) | ((a > 0) != (b > 0))
        edge[sl_a] |= step
        edge[sl_b] |= step
    return edge & (d > 0)


def stereo_depth_artefacts(
    depth: np.ndarray, rgb: np.ndarray, settings: StereoDepthSettings, rng: np.random.Generator
) -> tuple[np.ndarray, DepthArtefactReport]:
    """Ground-truth depth (H, W metres, 0 = none) and the clean image -> active-stereo-like depth + counts."""
    d = np.asarray(depth, dtype=np.float64)
    valid = d > 0
    near = valid & (d < settings.min_m)
    far = valid & (d > settings.max_m)
    if settings.far_dropout_start_m < settings.max_m:
        ramp = np.clip((d - settings.far_dropout_start_m) / (settings.max_m - settings.far_dropout_start_m), 0.0, 1.0)
        far |= valid & (rng.random(d.shape) < ramp)
    dark = np.zeros_like(valid)
    if settings.dark_threshold > 0:
        dark = valid & (srgb_to_linear(rgb) @ LUMA_REC709 < settings.dark_threshold)
    edge = np.zeros_like(valid)
    if settings.edge_px > 0:
        edge = depth_edges(d, settings.edge_relative_jump)
        if settings.edge_px > 1:
            k = 2 * settings.edge_px - 1
            edge = cv2.dilate(edge.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
        edge &= valid
    keep = valid & ~(near | far | dark | edge)
    out = d.copy()
    if settings.noise_at_1m_m > 0:
        out = out + rng.normal(0.0, 1.0, size=d.shape) * settings.noise_at_1m_m * d**2
        keep &= out > 0
    out = np.where(keep, out, 0.0).astype(np.float32)
    report = DepthArtefactReport(
        int(valid.sum()), int(keep.sum()), int(near.sum()), int(far.sum()), int(dark.sum()), int(edge.sum())
    )
    return out, report


# ---------------------------------------------------------------- whole frames


def _streams(settings: RealismSettings, key) -> tuple[np.random.Generator, np.random.Generator]:
    return (
        stream(int(settings.seed), "realism", "image", str(key)),
        stream(int(settings.seed), "realism", "depth", str(key)),
    )


def _finish(
    frame: RenderedFrame, linear: np.ndarray | None, settings: RealismSettings, key
) -> tuple[RenderedFrame, DepthArtefactReport | None]:
    image_rng, depth_rng = _streams(settings, key)
    rgb = frame.rgb
    if settings.changes_image:
        rgb = expose(srgb_to_linear(frame.rgb) if linear is None else linear, settings, image_rng)
    depth, report = frame.depth, None
    if settings.depth is not None:
        depth, report = stereo_depth_artefacts(frame.depth, frame.rgb, settings.depth, depth_rng)
    return RenderedFrame(rgb, depth, frame.instance), report


def apply(
    frame: RenderedFrame, settings: RealismSettings, key: int | str = 0
) -> tuple[RenderedFrame, DepthArtefactReport | None]:
    """Exposure, noise, gamma and depth artefacts on one rendered frame (``key``: the frame's index,
    which picks its random streams). Motion blur and rolling shutter need ``capture``."""
    if settings.rerenders:
        raise InputError("realism motion blur and rolling shutter need renders at other times: use capture()")
    return _finish(frame, None, settings, key)


def capture(
    render: Callable[[np.ndarray], RenderedFrame],
    pose_at: Callable[[float], np.ndarray],
    t: float,
    settings: RealismSettings,
    key: int | str = 0,
) -> tuple[RenderedFrame, DepthArtefactReport | None]:
    """One frame at time ``t`` with every effect asked for. ``render(T_world_cam)`` renders a pose;
    ``pose_at(t)`` gives the camera pose at a time (it is asked for times within half the exposure plus
    half the read-out of ``t``). Depth and instance ids are the render at ``t``."""
    cache: dict[float, RenderedFrame] = {}

    def at(time: float) -> RenderedFrame:
        if time not in cache:
            cache[time] = render(np.asarray(pose_at(time), dtype=np.float64).reshape(4, 4))
        return cache[time]

    truth = at(float(t))
    if not settings.rerenders:
        return _finish(truth, None, settings, key)
    times = sample_times(t, settings)
    bands = [np.mean([srgb_to_linear(at(float(s)).rgb) for s in row], axis=0) for row in times]
    linear = np.stack(bands)[band_of_row(truth.rgb.shape[0], len(bands)), np.arange(truth.rgb.shape[0])]
    return _finish(truth, linear, settings, key)
