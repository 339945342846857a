"""PFM (Portable Float Map): "PF" (3 channels) or "Pf" (1), then "W H", then a scale whose sign gives the byte
order (negative = little-endian); float32 rows follow from the bottom row up."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_write


def write_pfm(path: str | Path, image: np.ndarray) -> Path:
    image = np.asarray(image, dtype=np.float32)
    if image.ndim == 2:
        header = "Pf"
    elif image.ndim == 3 and image.shape[2] == 3:
        header = "PF"
    else:
        raise InputError(f"{path}: PFM holds H x W or H x W x 3 arrays, got {image.shape}")
    path = Path(path)
    header_bytes = f"{header}\n{image.shape[1]} {image.shape[0]}\n-1.0\n".encode("ascii")
    atomic_write(path, header_bytes + np.ascontiguousarray(np.flipud(image), dtype="<f4").tobytes())
    return path


def read_pfm(path: str | Path) -> np.ndarray:
    path = Path(path)
    with open(path, "rb") as f:
        header = f.readline().strip()
        dims = f.readline().decode("ascii", "replace").split()
        scale_line = f.readline().strip()
        data = f.read()
    if header not in (b"PF", b"Pf") or len(dims) != 2:
        raise InputError(f"{path}: not a PFM file (expected 'PF' or 'Pf' then 'width height')")
    try:
        width, height = int(dims[0]), int(dims[1])
        scale = float(scale_line)
    except ValueError:
        raise InputError(f"{path}: PFM header has a bad size or scale line") from None
    channels = 3 if header == b"PF" else 1
    dtype = "<f4" if scale < 0 else ">f4"
    count = width * height * channels
    if width <= 0 or height <= 0 or len(data) < 4 * count:
        raise InputError(f"{path}: PFM data is shorter than {width}x{height}x{channels} floats")
    image = np.frombuffer(data[: 4 * count], dtype=dtype).reshape(height, width, channels)
    image = np.flipud(image).astype(np.float32)
    return image[:, :, 0] if channels == 1 else image
