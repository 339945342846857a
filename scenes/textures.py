"""Procedural textures drawn into RGB images, identically for every renderer back-end.

One image is one tile of ``period_m`` metres; renderers repeat it across surfaces in world units. Every
kind is a pattern ``w`` in [0, 1] that mixes ``color_a`` (w = 0) and ``color_b`` (w = 1), and a height
field (``height``, in [0, 1], tileable like the image) that Cycles turns into bump: grout and mortar lie
low, wood grain and fabric weave ripple. The material kinds (wood ... foliage) follow Infinigen's recipe:
noise, waves and cells, warped and thresholded; each is the look of the real surface at its usual scale.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache

import cv2
import numpy as np

from visynth.base.seeding import stream
from visynth.scenes.description import Texture


def _fractal_noise(
    rng: np.random.Generator, n: int, octaves: int = 5, base: int = 4, aspect: tuple[int, int] = (1, 1)
) -> np.ndarray:
    """Tileable value noise in [0, 1]: random grids at doubling frequency, cubic-upsampled with wrap-around.
    ``aspect`` (rows, cols) stretches the cells: (1, 8) gives streaks along v (grain, brushed metal)."""
    out = np.zeros((n, n))
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = base * 2**o
        rows, cols = max(1, cells // aspect[0]), max(1, cells // aspect[1])
        if max(rows, cols) > n:
            if o > 0:
                break
            rows, cols = min(rows, n), min(cols, n)  # a tile smaller than the first octave: its pixels' noise
        grid = rng.random((rows, cols))
        # Wrap two cells around the grid (what cubic interpolation reads), upsample, keep the middle tile.
        sy, sx = n / rows, n / cols
        padded = np.pad(grid, 2, mode="wrap")
        big = cv2.resize(
            padded, (int(round((cols + 4) * sx)), int(round((rows + 4) * sy))), interpolation=cv2.INTER_CUBIC
        )
        oy, ox = int(round(2 * sy)), int(round(2 * sx))
        up = big[oy : oy + n, ox : ox + n]
        out += amp * up
        total += amp
        amp *= 0.55
    out /= total
    return np.clip((out - out.min()) / max(np.ptp(out), 1e-9), 0.0, 1.0)


def _stretch(x: np.ndarray, gain: float) -> np.ndarray:
    return np.clip((x - 0.5) * gain + 0.5, 0.0, 1.0)


def _grout(
    u: np.ndarray, v: np.ndarray, cols: int, rows: int, width: float, offset_rows: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Joints of a tile / brick grid: (joint mask, tile index) with joints ``width`` tile-fractions wide."""
    row = np.floor(v * rows)
    uu = u * cols + (0.5 * (row % 2) if offset_rows else 0.0)
    col = np.floor(uu) % cols
    joint = ((v * rows) % 1.0 < width) | (uu % 1.0 < width * cols / rows)  # the same width in metres
    return joint, (row * cols + col).astype(np.int64)


def _flecks(rng: np.random.Generator, n: int, cells: int, share: float) -> np.ndarray:
    """Small spots (0/1) about n / cells texels across covering ``share`` of the tile: the flecks of a tweed
    carpet, the slubs of a woven fabric, the grains of a terrazzo tile. Each is a blob a FAST detector fires
    on when it is a few pixels across in the image."""
    f = _fractal_noise(rng, n, octaves=2, base=cells)
    return (f > np.quantile(f, 1.0 - share)).astype(np.float64)


def _glyphs(rng: np.random.Generator, n: int, lines: int, text_share: float) -> np.ndarray:
    """Printed text (0/1): ``lines`` lines per tile along u, a share ``text_share`` of them set, each a run of
    words (2-8 glyphs, a space between) of glyph-sized ink boxes with letter gaps: book titles, labels, posters.
    Glyphs are 0.6 of the line pitch tall and half as wide; each glyph cell is inked with a random density, so
    letters differ."""
    cols = lines * 2  # glyph columns per tile (a glyph half as wide as it is tall)
    ink = np.zeros((lines, cols))
    for r in np.flatnonzero(rng.random(lines) < text_share):
        c = int(rng.integers(0, 3))
        while c < cols:
            word = int(rng.integers(2, 9))
            ink[r, c : c + word] = rng.uniform(0.6, 1.0, min(word, cols - c))
            c += word + 1
    v_idx = np.arange(n) * lines // n
    u_idx = np.arange(n) * cols // n
    in_line = (np.arange(n) * lines / n) % 1.0 < 0.6  # glyph height within the line pitch
    in_glyph = (np.arange(n) * cols / n) % 1.0 < 0.75  # letter spacing
    # Within a glyph, strokes: a coarse random sub-grid (3 x 2 per glyph), as letters are made of strokes.
    strokes = rng.random((lines * 3, cols * 2)) < 0.6
    st = strokes[(np.arange(n) * lines * 3 // n)[:, None], (np.arange(n) * cols * 2 // n)[None, :]]
    return ink[v_idx][:, u_idx] * (in_line[:, None] & in_glyph[None, :] & st)


def _motif(rng: np.random.Generator, m: int, shapes: int) -> np.ndarray:
    """A printed motif (0/1, m x m): ``shapes`` ellipses mirrored about the middle column, like a damask's or a
    floral print's."""
    mu, mv = np.meshgrid(np.abs(np.arange(m) / m - 0.5), np.arange(m) / m)
    motif = np.zeros((m, m))
    for _ in range(shapes):
        cu, cv_, r = rng.uniform(0, 0.4), rng.uniform(0.1, 0.9), rng.uniform(0.03, 0.12)
        motif = np.maximum(motif, ((mu - cu) ** 2 + ((mv - cv_) * rng.uniform(0.5, 2)) ** 2 < r**2) * 1.0)
    return motif


def _half_drop(motif: np.ndarray, repeats: int) -> np.ndarray:
    """``motif`` repeated ``repeats`` x ``repeats``, every other column dropped by half a motif."""
    m = motif.shape[0]
    tile = np.tile(motif, (repeats, repeats))
    for c in range(1, repeats, 2):
        tile[:, c * m : (c + 1) * m] = np.roll(tile[:, c * m : (c + 1) * m], m // 2, axis=0)
    return tile


def _span(centre: float, radius: float, n: int) -> slice:
    """The pixels k (coordinate k / n) that can lie within ``radius`` of ``centre``, with a pixel to spare."""
    return slice(max(0, int(np.floor((centre - radius) * n)) - 1), min(n, int(np.ceil((centre + radius) * n)) + 2))


def _pattern(texture: Texture) -> tuple[np.ndarray, np.ndarray]:
    """(w, height), both (n, n) in [0, 1]."""
    n = texture.resolution
    rng = stream(texture.seed, "texture", texture.kind)
    u, v = np.meshgrid(np.arange(n) / n, np.arange(n) / n)
    kind = texture.kind
    if kind == "flat":
        w = np.zeros((n, n))
        return w, w
    if kind == "checker":
        w = ((np.floor(u * 2) + np.floor(v * 2)) % 2).astype(np.float64)
        return w, w
    if kind == "stripes":
        w = (np.floor(u * 4) % 2).astype(np.float64)
        return w, w
    if kind == "noise":
        # Contrast-stretched fractal noise: mottled like plaster, wood or fabric, with corners at every scale.
        w = _stretch(_fractal_noise(rng, n, octaves=7), 2.2)
        return w, w
    if kind == "speckle":
        # High-contrast blobs: corner trackers love it (like posters and clutter in real rooms).
        w = (_fractal_noise(rng, n, octaves=6) > 0.5).astype(np.float64)
        return w, w
    if kind == "bricks":
        rows = 4
        row = np.floor(v * rows)
        shifted = (u * 2 + 0.5 * (row % 2)) % 1.0
        mortar = (np.abs((v * rows) % 1.0) < 0.08) | (shifted < 0.04)
        w = np.where(mortar, 1.0, 0.15 * _fractal_noise(rng, n))
        return w, 1.0 - w
    if kind == "brick":
        # Stretcher bond, each brick its own shade (fired clay varies by +-20 %), mortar joints low in the
        # bump (a 0.3 m tile: 4 courses). The face is spotted: dark pits and iron spots of about 1 cm, the
        # corners a tracker finds on a real brick wall (thin mortar lines alone give edges, not corners).
        joint, idx = _grout(u, v, 2, 4, 0.1, True)
        per_brick = rng.random(8)[idx % 8]
        spots = _flecks(rng, n, 24, 0.06)
        face = np.where(spots > 0, 0.0, 0.3 + 0.3 * per_brick + 0.05 * _fractal_noise(rng, n))
        w = np.where(joint, 1.0, face)
        return w, np.where(joint | (spots > 0), 0.0, 0.8 + 0.2 * _fractal_noise(rng, n, base=16))
    if kind == "wood":
        # Boards (4 per tile along u), each its own shade and grain phase, their ends staggered (a joint per
        # board at its own v); fine growth-ring lines warped along v (the grain) with pores between. Real
        # boards differ by 15-25 % in tone, so their seams and ends read as lines and corners.
        boards = 4
        board = np.floor(u * boards).astype(np.int64) % boards
        shade = rng.random(boards)[board]
        phase = rng.random(boards)[board]
        end = rng.random(boards)[board]
        warp = _fractal_noise(rng, n, octaves=4, base=8, aspect=(8, 1))
        rings = 0.5 + 0.5 * np.sin(2 * np.pi * (u * 24 + 4.0 * warp + 7 * phase))
        knots = _flecks(rng, n, 24, 0.02)
        # Open pores and ray flecks: short dark streaks along the grain (oak, ash), a few millimetres long.
        streaks = _fractal_noise(rng, n, octaves=2, base=96, aspect=(6, 1))
        streaks = (streaks > np.quantile(streaks, 0.9)).astype(np.float64)
        lines = np.maximum(np.maximum(rings**4, knots), streaks)  # late-wood lines, pores and knots
        pores = _fractal_noise(rng, n, octaves=3, base=32, aspect=(1, 16))
        seam = ((u * boards) % 1.0 < 0.012) | (np.abs(v - end) < 0.004)
        w = np.where(seam, 1.0, 0.2 * shade + 0.75 * lines + 0.05 * pores)
        return w, np.where(seam, 0.0, 0.6 + 0.2 * rings + 0.2 * pores)
    if kind == "plaster":
        # Painted plaster: a trowel mottle at every scale (what a tracker finds on a lived-in wall: scuffs,
        # patches, uneven paint), and fine roller stipple in the bump.
        mottle = _fractal_noise(rng, n, octaves=7, base=4)
        stipple = _fractal_noise(rng, n, octaves=2, base=32)
        return 0.3 * _stretch(mottle, 1.6) + 0.35 * _stretch(stipple, 1.5), 0.3 * mottle + 0.7 * stipple
    if kind == "fabric":
        # A weave (sub-pixel at room distances) under a heathered mottle with slubs: the yarn's own flecks.
        weave = 0.5 + 0.25 * (np.sin(2 * np.pi * u * 96) + np.sin(2 * np.pi * v * 96))
        mottle = _fractal_noise(rng, n, octaves=4, base=8)
        slubs = _flecks(rng, n, 64, 0.12)
        plain = 0.15 * weave + 0.3 * mottle + 0.55 * slubs
        # Two of three are patterned, as most duvet covers, cushions and throws are: a woven check of 2-7 cm
        # squares (gingham, tartan: warp and weft bands, darkest where they cross) or a printed motif (two per
        # 0.15-0.3 m tile, its shapes 1-4 cm). A plain weave is flat to a camera at 1-3 m; a check or print has
        # a corner at every crossing and shape.
        style = int(rng.integers(3))
        if style == 1:
            repeats = int(rng.integers(4, 9))
            warp = ((u * repeats) % 1.0 < rng.uniform(0.3, 0.6)).astype(np.float64)
            weft = ((v * repeats) % 1.0 < rng.uniform(0.3, 0.6)).astype(np.float64)
            return 0.45 * (warp + weft) + 0.1 * plain, weave
        if style == 2:
            motif = _half_drop(_motif(rng, n // 2, int(rng.integers(4, 9))), 2)
            return 0.9 * motif + 0.1 * plain, weave
        return plain, weave
    if kind == "leather":
        # Creased grain: the ridges of warped noise (cells of |n - 0.5|).
        creases = 1.0 - np.abs(2.0 * _fractal_noise(rng, n, octaves=5, base=16) - 1.0)
        return 0.5 * creases**4 + 0.2 * _fractal_noise(rng, n, octaves=3), creases
    if kind == "carpet":
        # Loop pile of mixed yarn (a tweed or berber carpet): the pile, a mottle and dark flecks of 5-10 mm.
        pile = _fractal_noise(rng, n, octaves=2, base=96)
        mottle = _fractal_noise(rng, n, octaves=4, base=4)
        flecks = _flecks(rng, n, 80, 0.15)
        return 0.1 * pile + 0.15 * mottle + 0.75 * flecks, pile
    if kind == "kilim":
        # A woven rug: a border and a lattice of nested diamonds (3 x 3 per tile), the yarn flecked.
        du = np.abs((u * 3) % 1.0 - 0.5)
        dv = np.abs((v * 3) % 1.0 - 0.5)
        rings = np.floor((du + dv) * 8) % 2
        edge = np.minimum(np.minimum(u, 1 - u), np.minimum(v, 1 - v))
        border = (edge < 0.06) & (np.floor(edge * 100) % 2 == 0)
        flecks = _flecks(rng, n, 96, 0.1)
        w = np.where(border, 0.9, 0.7 * rings) * (1.0 - 0.4 * flecks) + 0.3 * flecks
        return w, 0.5 + 0.5 * _fractal_noise(rng, n, octaves=2, base=96)
    if kind == "print":
        # Printed paper or cloth: text lines (book titles, labels) over a band or two of colour.
        text = _glyphs(rng, n, int(rng.integers(4, 9)), float(rng.uniform(0.3, 0.6)))
        bands = np.zeros(n)
        for _ in range(int(rng.integers(0, 3))):
            a = rng.uniform(0, 1)
            bands[int(a * n) : int(min(1.0, a + rng.uniform(0.03, 0.12)) * n)] = rng.uniform(0.4, 0.8)
        w = np.maximum(text, bands[None, :] * (1 - text)) * 0.9 + 0.1 * _fractal_noise(rng, n, octaves=4, base=8)
        return w, 1.0 - 0.3 * text
    if kind == "wallpaper":
        # A printed wallpaper: a motif (a few shapes, mirrored like a damask) repeated 4 x 4 per tile in a
        # half-drop, over a faint ground.
        tile = _half_drop(_motif(rng, n // 4, int(rng.integers(4, 9))), 4)
        w = 0.9 * tile + 0.1 * _fractal_noise(rng, n, octaves=4, base=8)
        return w, 1.0 - 0.2 * tile
    if kind == "collage":
        # A photograph or painting: overlapping shapes of many tones at every scale, over a soft gradient
        # (the things a picture shows), and fine grain: edges and corners everywhere, as in a real photo.
        w = 0.5 * _fractal_noise(rng, n, octaves=3, base=2)
        # Large shapes first (what the picture shows), then the details a photo is full of: 150-300 of 1-6 %
        # of the picture (a face, a leaf, a window), each a few pixels across at room distances.
        sizes = [rng.uniform(0.02, 0.2) for _ in range(int(rng.integers(25, 60)))]
        sizes += [rng.uniform(0.008, 0.03) for _ in range(int(rng.integers(150, 300)))]
        for r in sizes:
            cu, cv_ = rng.uniform(0, 1), rng.uniform(0, 1)
            box = rng.random() < 0.5
            ry = r * rng.uniform(0.3, 1.5) if box else r
            # Each shape is tested only inside its bounding rows and columns (a tile holds up to 360).
            rows, cols = _span(cv_, ry, n), _span(cu, r, n)
            du, dv = u[rows, cols] - cu, v[rows, cols] - cv_
            shape = (np.abs(du) < r) & (np.abs(dv) < ry) if box else du**2 + dv**2 < r**2
            w[rows, cols][shape] = rng.uniform(0.0, 1.0)
        w = 0.85 * w + 0.15 * _fractal_noise(rng, n, octaves=6, base=8)
        return w, w
    if kind == "tiles":
        # Square tiles (a 0.6 m tile holds 2 x 2 tiles of 300 mm) with 5 mm grout, each tile a slightly
        # different shade, with the speckle of a glazed or terrazzo body.
        joint, idx = _grout(u, v, 2, 2, 0.017, False)
        shade = rng.random(4)[idx % 4]
        speckle = _flecks(rng, n, 96, 0.1)
        w = np.where(joint, 1.0, 0.15 * shade + 0.1 * _fractal_noise(rng, n, octaves=5) + 0.75 * speckle)
        return w, np.where(joint, 0.0, 1.0)
    if kind == "marble":
        turb = _fractal_noise(rng, n, octaves=6, base=4)
        veins = np.abs(np.sin(np.pi * (u + v + 2.5 * turb)))
        w = 0.7 * (1.0 - veins) ** 3 + 0.15 * turb
        return w, np.full((n, n), 1.0) - 0.1 * w
    if kind == "concrete":
        base = _fractal_noise(rng, n, octaves=7, base=4)
        pits = (_fractal_noise(rng, n, octaves=2, base=64) > 0.82).astype(np.float64)
        return 0.45 * base + 0.5 * pits, 0.6 * base - 0.4 * pits + 0.4
    if kind == "metal":
        # Brushed metal: fine streaks along u.
        brushed = _fractal_noise(rng, n, octaves=4, base=64, aspect=(64, 1))
        return 0.35 * brushed + 0.1 * _fractal_noise(rng, n, octaves=3), brushed
    if kind == "glass":
        g = 0.2 * _fractal_noise(rng, n, octaves=3, base=2)
        return g, np.zeros((n, n))
    if kind == "asphalt":
        grains = _fractal_noise(rng, n, octaves=2, base=128)
        stones = (grains > 0.7).astype(np.float64)
        return 0.35 * stones + 0.3 * _fractal_noise(rng, n, octaves=5), grains
    if kind == "grass":
        blades = _fractal_noise(rng, n, octaves=3, base=64, aspect=(1, 8))
        patches = _fractal_noise(rng, n, octaves=4, base=4)
        return 0.5 * _stretch(blades, 2.0) + 0.4 * patches, blades
    if kind == "bark":
        warp = _fractal_noise(rng, n, octaves=4, base=4)
        ridges = 0.5 + 0.5 * np.sin(2 * np.pi * (u * 10 + 1.5 * warp))
        cracks = _fractal_noise(rng, n, octaves=3, base=16, aspect=(8, 1))
        return 0.6 * ridges**2 + 0.3 * cracks, ridges
    if kind == "foliage":
        leaves = _fractal_noise(rng, n, octaves=3, base=32)
        clumps = _fractal_noise(rng, n, octaves=4, base=4)
        w = 0.6 * (leaves > 0.55) + 0.3 * clumps
        return w, leaves
    raise AssertionError(kind)  # validated in Texture


@lru_cache(maxsize=512)
def _drawn(texture: Texture) -> tuple[np.ndarray, np.ndarray]:
    w, h = _pattern(texture)
    # 255 * ((1 - w) a + w b) per channel, rounded and saturated to uint8 by OpenCV in one pass (a scene's
    # ~50 textures are drawn on every sequence's set-up; numpy's float temporaries took 25x longer).
    w32 = np.clip(w, 0.0, 1.0).astype(np.float32)  # in [0, 1] by construction; the clip keeps abs() inert
    rgb = cv2.merge(
        [
            cv2.convertScaleAbs(w32, alpha=255.0 * (cb - ca), beta=255.0 * ca)
            for ca, cb in zip(texture.color_a, texture.color_b)
        ]
    )
    height = np.clip(h, 0.0, 1.0).astype(np.float32)
    rgb.setflags(write=False)
    height.setflags(write=False)
    return rgb, height


def draw(texture: Texture) -> np.ndarray:
    """The texture tile as uint8 RGB (resolution x resolution x 3), linear colours. Cached: textures are immutable."""
    return _drawn(texture)[0]


def height(texture: Texture) -> np.ndarray:
    """The tile's height field (resolution x resolution, float32 in [0, 1]) on the same pixels as ``draw``."""
    return _drawn(texture)[1]


def draw_all(textures: Iterable[Texture]) -> None:
    """Draw every texture into the cache that ``draw`` and ``height`` read, on all cores (numpy and OpenCV
    release the GIL): a furnished room's ~50 textures are the largest part of a renderer's set-up."""
    todo = list(dict.fromkeys(t for t in textures if t.kind != "flat"))
    with ThreadPoolExecutor(min(len(todo), os.cpu_count() or 1) or 1) as pool:
        list(pool.map(_drawn, todo))


def clear_cache() -> None:
    """Forget every drawn texture (benchmarks time a new scene's set-up with it)."""
    _drawn.cache_clear()
