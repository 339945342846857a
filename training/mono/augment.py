"""train-mono's photometric augmentation of a training crop: exposure, saturation, sensor noise (sim.realism, in
linear light) and blur, every draw from the sample's own seeded stream."""

from __future__ import annotations

import cv2
import numpy as np

from visynth.sim.realism import RealismSettings, expose, srgb_to_linear
from visynth.training.mono.config import AugmentConfig


def augment_rgb(rgb: np.ndarray, aug: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Exposure, saturation, sensor noise (sim.realism, in linear light) and blur."""
    photons = float(rng.uniform(*aug.photons_at_white)) if aug.photons_at_white else None
    settings = RealismSettings(
        exposure_ev=float(rng.uniform(-aug.exposure_ev, aug.exposure_ev)),
        photons_at_white=photons,
        read_noise=float(rng.uniform(0, aug.read_noise)),
    )
    linear = srgb_to_linear(rgb)
    if aug.saturation > 0:
        gray = linear.mean(axis=2, keepdims=True)
        linear = gray + (linear - gray) * (1.0 + rng.uniform(-aug.saturation, aug.saturation))
    out = expose(np.clip(linear, 0, None), settings, rng)
    if aug.blur_sigma > 0 and rng.random() < 0.5:
        sigma = rng.uniform(0.3, aug.blur_sigma) if aug.blur_sigma > 0.3 else aug.blur_sigma
        out = cv2.GaussianBlur(out, (0, 0), float(sigma))
    return out
