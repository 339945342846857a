"""The interface every monocular estimator implements: RGB (H x W x 3 uint8) -> relative inverse depth
(H x W float32), and the helpers the estimators that read another model's output share."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from visynth.base.errors import InputError


def check_rgb(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or 0 in rgb.shape:
        raise InputError(f"a monocular depth estimator takes an H x W x 3 uint8 RGB image, got {rgb.dtype} {rgb.shape}")
    return rgb


class MonoEstimator(ABC):
    """RGB -> relative (affine-invariant) inverse depth, H x W float32 at the image's own size."""

    label: str = ""
    is_stand_in: bool = False
    paper_model: str | None = None  # the paper's name of this model (its rows are this model's baseline), if any

    @abstractmethod
    def predict(
        self,
        rgb: np.ndarray,
        *,
        name: str | None = None,
        depth: np.ndarray | None = None,
        instances: np.ndarray | None = None,
    ) -> np.ndarray:
        """`name` is the frame name (precomputed matches files by it; simulated seeds by it); `depth` (metres,
        0 = none) and `instances` are ground truth, used only by the simulated stand-in."""


# What a model outside visynth predicts (hf, precomputed): inverse depth as it is, or depth to invert.
OUTPUT_KINDS = ("inverse_depth", "depth")


def check_output_kind(kind: str, what: str) -> str:
    if kind not in OUTPUT_KINDS:
        raise InputError(f"{what}: kind must be one of {list(OUTPUT_KINDS)}, got {kind!r}")
    return kind


def to_inverse_depth(values: np.ndarray, kind: str) -> np.ndarray:
    if kind == "inverse_depth":
        return values.astype(np.float32)
    # Metric / relative depth -> inverse depth; no value (<= 0) becomes 0, the "infinitely far" of MiDaS.
    out = np.zeros(values.shape, np.float32)
    positive = values > 0
    out[positive] = 1.0 / values[positive]
    return out
