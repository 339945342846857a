"""Procedural textures drawn into RGB images, identically for every renderer back-end.

One image is one tile of ``period_m`` metres; renderers repeat it across surfaces in world units.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from base.seeding import stream
from scenes.description import Texture


def _fractal_noise(rng: np.random.Generator, n: int, octaves: int = 5) -> np.ndarray:
    """Tileable value noise in [0, 1]: random grids at doubling frequency, cubic-upsampled with wrap-around."""
    out = np.zeros((n, n))
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = 4 * 2**o
        if cells > n:
            break
        grid = rng.random((cells, cells))
        # Wrap so the tile's edges match: a margin of `pad` cells around the grid. Cubic interpolation reads
        # 2 cells either side, so for a power-of-two tile (cells of 2^k pixels: OpenCV's sample positions are
        # exact) a 2-cell margin gives bit for bit the values of tiling the grid 3 x 3 (pad = cells) at a
        # third of the cost; other sizes keep the full tiling.
        pad = 2 if n & (n - 1) == 0 else cells
        margin, side = pad * n // cells, (cells + 2 * pad) * n // cells
        wrapped = np.pad(grid, pad, mode="wrap")
        up = cv2.resize(wrapped, (side, side), interpolation=cv2.INTER_CUBIC)[margin : margin + n, margin : margin + n]
        out += amp * up
        total += amp
        amp *= 0.55
    out /= total
    return np.clip((out - out.min()) / max(np.ptp(out), 1e-9), 0.0, 1.0)


@lru_cache(maxsize=256)
def draw(texture: Texture) -> np.ndarray:
    """The texture tile as uint8 RGB (resolution x resolution x 3). Cached: textures are immutable."""
    n = texture.resolution
    a = np.asarray(texture.color_a)
    b = np.asarray(texture.color_b)
    rng = stream(texture.seed, "texture", texture.kind)
    u, v = np.meshgrid(np.arange(n) / n, np.arange(n) / n)
    if texture.kind == "flat":
        w = np.zeros((n, n))
    elif texture.kind == "checker":
        w = ((np.floor(u * 2) + np.floor(v * 2)) % 2).astype(np.float64)
    elif texture.kind == "stripes":
        w = (np.floor(u * 4) % 2).astype(np.float64)
    elif texture.kind == "noise":
        # Contrast-stretched fractal noise: mottled like plaster, wood or fabric, with corners at every scale.
        w = np.clip((_fractal_noise(rng, n, octaves=7) - 0.5) * 2.2 + 0.5, 0.0, 1.0)
    elif texture.kind == "speckle":
        # High-contrast blobs: corner trackers love it (like posters and clutter in real rooms).
        w = (_fractal_noise(rng, n, octaves=6) > 0.5).astype(np.float64)
    elif texture.kind == "bricks":
        rows = 4
        row = np.floor(v * rows)
        shifted = (u * 2 + 0.5 * (row % 2)) % 1.0
        mortar = (np.abs((v * rows) % 1.0) < 0.08) | (shifted < 0.04)
        w = np.where(mortar, 1.0, 0.15 * _fractal_noise(rng, n))
    else:  # validated in Texture
        raise AssertionError(texture.kind)
    img = (1.0 - w)[..., None] * a + w[..., None] * b
    out = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    out.setflags(write=False)
    return out
