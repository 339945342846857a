"""``simulated``: an offline stand-in for a monocular network, made from ground truth depth and instance ids
(labelled as a stand-in wherever its output goes)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.training.mono.coherent import world_inverse_depth
from visynth.training.mono.estimator import MonoEstimator, check_rgb


@dataclass(frozen=True)
class SimulatedErrors:
    """How the stand-in departs from the truth; every error is drawn from the frame's own seeded stream.

    scale_field: std of the log of a smooth multiplicative field (cubic over a scale_cells x scale_cells grid).
    object_push: std of the log of one multiplicative factor per instance id (pushes and pulls whole objects).
    edge_blur_px: Gaussian sigma (pixels) blurring depth discontinuities as monocular networks do.
    noise: std of per-pixel multiplicative noise.
    affine_scale: range of the random global scale applied after normalising by the median.
    affine_shift: range of the random global shift.

    On a sequence (the frame's view known: training.mono.coherent) the errors are anchored to the world:
    world_length_m: length scale (m) of the scale field in world coordinates.
    drift: std of the log of the global drift of scale and shift; drift_period_s: its typical period (s).
    frame_noise: std of the multiplicative pixel noise that a sequence's frames add on top of ``noise`` (what of a
    network's error its next frame does not repeat); the per-pixel noise of a sequence's frame has sd
    hypot(noise, frame_noise).
    The sequence defaults (drift 0.6 over ~1 s, frame_noise 0.08) are calibrated against a learned network's
    TAE and GA-scale jitter (docs/results/2026-12-24-stand-in-calibration.md).
    per_frame: 1 draws every error from the frame's own stream even on a sequence (the stand-in before
    issue 25: flicker no network has); 0 (default) anchors them to the world whenever the view is known.
    """

    scale_field: float = 0.08
    scale_cells: int = 3
    object_push: float = 0.08
    edge_blur_px: float = 1.5
    noise: float = 0.01
    affine_scale: tuple[float, float] = (0.5, 2.0)
    affine_shift: tuple[float, float] = (0.0, 0.5)
    world_length_m: float = 1.5
    drift: float = 0.6
    drift_period_s: float = 1.0
    frame_noise: float = 0.08
    per_frame: int = 0

    def __post_init__(self) -> None:
        for name in ("world_length_m", "drift_period_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"simulated estimator: {name} must be a finite number > 0, got {value!r}")
        if self.per_frame not in (0, 1) or isinstance(self.per_frame, bool):
            raise InputError(f"simulated estimator: per_frame must be 0 or 1, got {self.per_frame!r}")
        for name in ("scale_field", "object_push", "edge_blur_px", "noise", "drift", "frame_noise"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"simulated estimator: {name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.scale_cells, int) and self.scale_cells >= 2):
            raise InputError(f"simulated estimator: scale_cells must be an integer >= 2, got {self.scale_cells!r}")
        low, high = self.affine_scale
        if not 0 < low <= high:
            raise InputError(f"simulated estimator: affine_scale must be 0 < low <= high, got {self.affine_scale!r}")
        low, high = self.affine_shift
        if not low <= high:
            raise InputError(f"simulated estimator: affine_shift must be low <= high, got {self.affine_shift!r}")


class SimulatedEstimator(MonoEstimator):
    """An offline stand-in for a monocular network, made from ground truth (no network is run).

    Output = s * E(1/d) / median + t, where E applies, in order: a low-frequency scale field, per-object
    pushes and pulls (instance ids), edge blur and noise; s and t are a random global affine map, so like a
    real monocular network the output is only affine-related to the true inverse depth. Pixels without
    depth (0) are treated as infinitely far (inverse depth 0). Seeded by (seed, frame name); given the
    frame's ``view`` (a training.mono.coherent.FrameView) the errors are anchored to the world instead,
    seeded by (seed, sequence), unless ``per_frame=1``.
    """

    is_stand_in = True
    wants_view = True  # training.sources passes the frame's sequence, time, pose and K

    def __init__(self, seed: int = 0, errors: SimulatedErrors | None = None, **error_options) -> None:
        if errors is not None and error_options:
            raise InputError("simulated estimator: give either errors=SimulatedErrors(...) or its fields, not both")
        try:
            self.errors = errors or SimulatedErrors(**error_options)
        except TypeError as error:
            raise InputError(f"simulated estimator: {error}") from None
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError(f"simulated estimator: seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.label = "simulated stand-in (from ground truth depth; not a monocular network)"

    def predict(self, rgb, *, name=None, depth=None, instances=None, view=None) -> np.ndarray:
        rgb = check_rgb(rgb)
        if depth is None:
            raise InputError("the simulated stand-in needs the ground truth depth of the frame")
        depth = np.asarray(depth, dtype=np.float64)
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"simulated stand-in: depth is {depth.shape}, image is {rgb.shape[:2]}")
        if not np.all(np.isfinite(depth)) or np.any(depth < 0):
            raise InputError("simulated stand-in: ground truth depth must be finite and >= 0 (0 = no value)")
        if instances is not None and np.shape(instances) != depth.shape:
            raise InputError(f"simulated stand-in: instance ids are {np.shape(instances)}, depth is {depth.shape}")
        if not np.any(depth > 0):
            raise InputError("simulated stand-in: the frame has no valid ground truth depth")
        rng = stream(self.seed, "mono", "simulated", name or "")
        if view is not None and not self.errors.per_frame:
            return world_inverse_depth(depth, instances, self.errors, self.seed, view, rng)
        return simulate_inverse_depth(depth, instances, self.errors, rng)


def simulate_inverse_depth(
    depth: np.ndarray, instances: np.ndarray | None, errors: SimulatedErrors, rng: np.random.Generator
) -> np.ndarray:
    height, width = depth.shape
    inverse = np.zeros(depth.shape, np.float64)
    valid = depth > 0
    inverse[valid] = 1.0 / depth[valid]
    # Draw every random quantity in a fixed order, whichever errors are switched off, so one setting never
    # changes the draws of another.
    coarse = rng.standard_normal((errors.scale_cells, errors.scale_cells))
    ids = np.unique(instances) if instances is not None else np.zeros(0, np.int64)
    pushes = rng.standard_normal(len(ids))
    noise = rng.standard_normal(depth.shape)
    scale = rng.uniform(*errors.affine_scale)
    shift = rng.uniform(*errors.affine_shift)

    field = cv2.resize(coarse.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC)
    inverse = inverse * np.exp(errors.scale_field * field.astype(np.float64))
    if instances is not None:
        factor = np.exp(errors.object_push * pushes)
        inverse = inverse * factor[np.searchsorted(ids, instances)]
    if errors.edge_blur_px > 0:
        inverse = cv2.GaussianBlur(inverse, (0, 0), errors.edge_blur_px)
    inverse = inverse * (1.0 + errors.noise * noise)
    inverse = np.maximum(inverse, 0.0)
    return (scale * inverse / np.median(inverse[valid]) + shift).astype(np.float32)
