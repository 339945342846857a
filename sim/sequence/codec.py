"""The file codecs of a sequence's frames: the one PNG encoder (``encode_png``), atomic PNG and .npy writes, and
the image reader every importer of image files shares."""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import cv2
import deflate
import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_path, atomic_write


def encode_png(image: np.ndarray) -> bytes:
    """uint8 RGB / grey or uint16 grey (H x W [x 3]) -> lossless PNG bytes (PNG spec 1.2: IHDR, one IDAT,
    IEND). Every row takes the SUB filter (each byte minus the byte one pixel left, mod 256: one numpy
    subtract) and the zlib stream comes from libdeflate at level 1, whose output is a pure function of its
    input (the same frame gives the same bytes, so a dataset's checksums repeat; ISA-L's did not on every CPU).
    That is about half of libpng's time at OpenCV's settings, for files 2.5% larger (docs/sequences.md):
    after the render, encoding is most of what a frame costs."""
    a = np.asarray(image)
    if a.dtype not in (np.uint8, np.uint16) or not (
        a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8)
    ):
        raise ValueError(f"encode_png takes uint8 RGB or uint8/uint16 grey images, got {a.dtype} {a.shape}")
    height, width = a.shape[:2]
    bpp = a.itemsize * (3 if a.ndim == 3 else 1)  # bytes per pixel, the SUB filter's offset
    rows = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder(">")).view(np.uint8).reshape(height, width * bpp)
    filtered = np.empty((height, width * bpp + 1), np.uint8)
    filtered[:, 0] = 1  # filter type SUB
    filtered[:, 1 : bpp + 1] = rows[:, :bpp]
    np.subtract(rows[:, bpp:], rows[:, :-bpp], out=filtered[:, bpp + 1 :])
    header = struct.pack(">IIBBBBB", width, height, 8 * a.itemsize, 2 if a.ndim == 3 else 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + b"".join(
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        for kind, data in ((b"IHDR", header), (b"IDAT", deflate.zlib_compress(filtered.data, 1)), (b"IEND", b""))
    )


def write_png(path: Path, image: np.ndarray) -> None:
    """RGB (or single-channel) array -> lossless PNG, atomically (``encode_png``)."""
    atomic_write(path, encode_png(image))


def read_image_file(path: str | os.PathLike, expected: str) -> np.ndarray:
    """An image file as OpenCV decodes it, unchanged (bit depth and channels kept, colour in BGR order);
    ``expected`` ("a 16-bit VOID PNG") ends the message when the file is missing or unreadable."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found (expected {expected})")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not a readable image (expected {expected})")
    return image


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_END = struct.pack(">I", 0) + b"IEND" + struct.pack(">I", zlib.crc32(b"IEND"))  # the last chunk of every PNG


def check_png_file(path: str | os.PathLike, expected: str) -> Path:
    """A PNG file that is whole (its signature first, its IEND chunk last), checked without decoding it: for a
    writer that copies frames as they are (an export), so a truncated frame is refused, not copied."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found (expected {expected})")
    with open(path, "rb") as f:
        head = f.read(len(PNG_SIGNATURE))
        f.seek(max(0, path.stat().st_size - len(PNG_END)))
        tail = f.read()
    if head != PNG_SIGNATURE or tail != PNG_END:
        raise InputError(f"{path}: not a complete PNG (truncated or corrupt; expected {expected})")
    return path


def write_npy(path: Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.save(f, array, allow_pickle=False)
