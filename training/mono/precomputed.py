"""``precomputed``: depth maps another model wrote, one per frame (.npy / .pfm / .png), matched by frame name."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from visynth.base.errors import InputError
from visynth.training.mono.estimator import MonoEstimator, check_output_kind, check_rgb, to_inverse_depth
from visynth.training.mono.pfm import read_pfm

PRECOMPUTED_SUFFIXES = (".npy", ".pfm", ".png")


def read_depth_map(path: str | Path, png_scale: float = 1.0) -> np.ndarray:
    """A single-channel .npy / .pfm / .png (8- or 16-bit; value / png_scale) map as H x W float32."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            values = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as error:
            raise InputError(f"{path}: not a readable .npy array: {error}") from None
    elif suffix == ".pfm":
        values = read_pfm(path)
    elif suffix == ".png":
        values = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if values is None:
            raise InputError(f"{path}: not a readable PNG")
        values = values.astype(np.float32) / np.float32(png_scale)
    else:
        raise InputError(f"{path}: unsupported depth map format (expected one of {list(PRECOMPUTED_SUFFIXES)})")
    values = np.squeeze(np.asarray(values))
    if values.ndim != 2:
        raise InputError(f"{path}: expected a single-channel H x W depth map, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{path}: the depth map holds {int(np.sum(~np.isfinite(values)))} NaN or inf value(s)")
    return values.astype(np.float32)


class PrecomputedEstimator(MonoEstimator):
    """Maps another model wrote, one per frame: `<folder>/<name>.npy|.pfm|.png`.

    kind: 'inverse_depth' (MiDaS / DPT style disparity) or 'depth' (inverted here; <= 0 = no value).
    A map of another size with the same aspect ratio is resized to the image (bicubic).
    """

    def __init__(
        self, folder: str | Path, kind: str = "inverse_depth", png_scale: float = 1.0, label: str | None = None
    ):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(f"{self.folder}: precomputed depth folder not found")
        if not png_scale > 0:
            raise InputError(f"precomputed estimator: png_scale must be > 0, got {png_scale!r}")
        self.kind = check_output_kind(kind, "precomputed estimator")
        self.png_scale = float(png_scale)
        self.label = label or f"precomputed ({self.folder.name})"

    def path_for(self, name: str) -> Path:
        matches = [self.folder / f"{name}{s}" for s in PRECOMPUTED_SUFFIXES if (self.folder / f"{name}{s}").is_file()]
        if len(matches) > 1:
            raise InputError(f"{self.folder}: frame {name!r} has several maps {[m.name for m in matches]}; keep one")
        if not matches:
            present = sorted(p.name for p in self.folder.iterdir() if p.suffix.lower() in PRECOMPUTED_SUFFIXES)[:3]
            raise InputError(
                f"{self.folder}: no {name}.npy / .pfm / .png for frame {name!r} "
                f"(files look like {present or 'nothing'})"
            )
        return matches[0]

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        rgb = check_rgb(rgb)
        if not name:
            raise InputError("the precomputed estimator needs the frame name to find its depth map")
        path = self.path_for(name)
        values = to_inverse_depth(read_depth_map(path, self.png_scale), self.kind)
        height, width = rgb.shape[:2]
        if values.shape != (height, width):
            if abs(values.shape[1] / values.shape[0] - width / height) > 0.01 * width / height:
                raise InputError(f"{path}: map is {values.shape[1]}x{values.shape[0]}, image is {width}x{height}")
            values = cv2.resize(values, (width, height), interpolation=cv2.INTER_CUBIC)
        return values.astype(np.float32)
