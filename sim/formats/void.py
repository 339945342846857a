"""VOID's on-disk encoding (docs/design.md §5), written and read in this one place.

Depth (sparse or ground truth): 16-bit PNG, value = metres x 256, 0 = no value.
Validity map: 16-bit PNG with values {0, 256}.
Pillow 13 refuses to write 32-bit "I" PNGs, so arrays go to PNG as uint16 (OpenCV writes them losslessly).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.sim.sequence.codec import read_image_file, write_png

DEPTH_SCALE = 256.0  # PNG value per metre
VALID_VALUE = 256  # validity map value for a valid pixel
MAX_DEPTH_M = np.iinfo(np.uint16).max / DEPTH_SCALE  # 255.996 m: beyond this the encoding saturates


def encode_depth(depth_m: np.ndarray) -> np.ndarray:
    """float metres (0 = no value) -> uint16 VOID depth values (rounded to the nearest 1/256 m)."""
    depth_m = np.asarray(depth_m, dtype=np.float64)
    if depth_m.ndim != 2:
        raise InputError(f"a VOID depth map is 2-D (H x W), got shape {depth_m.shape}")
    if not np.all(np.isfinite(depth_m)) or np.any(depth_m < 0):
        raise InputError("VOID depth must be finite and non-negative (0 = no value)")
    return np.clip(np.rint(depth_m * DEPTH_SCALE), 0, np.iinfo(np.uint16).max).astype(np.uint16)


def decode_depth(values: np.ndarray) -> np.ndarray:
    """uint16 VOID depth values -> float32 metres (0 = no value)."""
    return (np.asarray(values).astype(np.float32) / np.float32(DEPTH_SCALE)).astype(np.float32)


def _read_png16(path: Path) -> np.ndarray:
    image = read_image_file(path, "a 16-bit VOID PNG")
    if image.ndim != 2 or image.dtype != np.uint16:
        raise InputError(f"{path}: expected a single-channel 16-bit PNG, got {image.dtype} with shape {image.shape}")
    return image


def write_depth_png(path: str | os.PathLike, depth_m: np.ndarray) -> None:
    write_png(Path(path), encode_depth(depth_m))


def read_depth_png(path: str | os.PathLike) -> np.ndarray:
    return decode_depth(_read_png16(Path(path)))


def write_validity_png(path: str | os.PathLike, valid: np.ndarray) -> None:
    valid = np.asarray(valid, dtype=bool)
    write_png(Path(path), np.where(valid, VALID_VALUE, 0).astype(np.uint16))


def read_validity_png(path: str | os.PathLike) -> np.ndarray:
    values = _read_png16(Path(path))
    if not np.all(np.isin(values, (0, VALID_VALUE))):
        raise InputError(f"{path}: a VOID validity map holds only 0 and {VALID_VALUE}")
    return values == VALID_VALUE
