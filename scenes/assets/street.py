"""Street assets. Dimensions and sources:

* buildings: storeys 3.0-3.5 m (Neufert, dwellings), windows 1.2 x 1.5 m at a 2.5-3.5 m pitch, doors
  1.0-1.2 x 2.2-2.4 m, balconies 1.0-1.5 m deep with 1.0-1.1 m railings (building codes: 1.0 m min);
* street lamps 4-8 m (residential streets, EN 13201), sign plates 0.6-0.9 m at 2.1-2.5 m (clearance),
  benches: seat 0.45 m high, 1.5-1.8 m long;
* cars: VW Golf 8 4.28 x 1.79 x 1.46 m, range 3.6-4.9 x 1.6-1.9 x 1.4-1.6 m, wheels 0.6-0.7 m across;
* trees: trunks 0.2-0.5 m, 5-12 m tall, crowns 3-7 m; bushes 0.6-1.5 m.

Buildings have their origin at the middle of their street facade on the pavement, +y towards the street.
"""

from __future__ import annotations

import numpy as np

from visynth.scenes.assets import Asset, Builder, Palette

U = np.random.Generator


def building(rng: U, pal: Palette, width: float) -> Asset:
    facade = pal.pick("brick" if rng.random() < 0.5 else "render")
    trim, glass = pal.pick("concrete"), pal.pick("glass")
    depth = rng.uniform(10.0, 16.0)
    floors = int(rng.integers(2, 7))
    storey = rng.uniform(3.0, 3.5)
    h = floors * storey + rng.uniform(0.3, 1.0)
    b = Builder()
    b.box("walls", (0, -depth / 2, h / 2), (width / 2, depth / 2, h / 2), facade)
    b.box("roof_edge", (0, 0.1, h + 0.15), (width / 2 + 0.1, 0.25, 0.15), trim)  # the cornice
    b.box("plinth", (0, 0.03, 0.3), (width / 2, 0.06, 0.3), trim)
    pitch = rng.uniform(2.5, 3.5)
    n = max(1, int((width - 1.0) / pitch))
    ww, wh = rng.uniform(1.0, 1.4), rng.uniform(1.3, 1.7)
    door_col = int(rng.integers(n))
    frame = pal.pick("plaster")
    balcony_floors = (
        set(rng.choice(np.arange(1, floors), size=min(floors - 1, int(rng.integers(0, 3))), replace=False).tolist())
        if floors > 1
        else set()
    )
    for f in range(floors):
        z = f * storey + (1.0 if f else 0.0)
        for c in range(n):
            x = -width / 2 + (c + 0.5) * width / n
            if f == 0 and c == door_col:
                b.box("door", (x, 0.02, 1.15), (0.55, 0.05, 1.15), pal.pick("wood"))
                b.box("door_canopy", (x, 0.5, 2.5), (0.8, 0.5, 0.06), trim)
                continue
            zc = z + (0.9 if f == 0 else 0.0) + wh / 2 + 0.3
            b.box(f"window_{f}_{c}", (x, 0.01, zc), (ww / 2, 0.03, wh / 2), glass)
            b.box(f"sill_{f}_{c}", (x, 0.08, zc - wh / 2 - 0.04), (ww / 2 + 0.08, 0.08, 0.04), frame)
            b.box(f"lintel_{f}_{c}", (x, 0.04, zc + wh / 2 + 0.08), (ww / 2 + 0.05, 0.04, 0.08), frame)
        if f in balcony_floors:
            bd = rng.uniform(1.0, 1.5)
            for c in range(n):
                if rng.random() < 0.5:
                    x = -width / 2 + (c + 0.5) * width / n
                    b.box(f"balcony_{f}_{c}", (x, bd / 2, z + 0.1), (ww / 2 + 0.5, bd / 2, 0.1), trim)
                    b.box(f"railing_{f}_{c}", (x, bd - 0.03, z + 0.7), (ww / 2 + 0.5, 0.03, 0.5), pal.pick("metal"))
    return Asset("building", tuple(b.parts), (width / 2, depth, h))


def street_lamp(rng: U, pal: Palette) -> Asset:
    metal = pal.pick("metal")
    h = rng.uniform(4.0, 8.0)
    b = Builder()
    b.cylinder("pole", (0, 0, h / 2), 0.07, h / 2, metal)
    b.box("arm", (0, 0.6, h - 0.05), (0.05, 0.6, 0.04), metal)
    b.box("head", (0, 1.15, h - 0.12), (0.15, 0.3, 0.07), pal.pick("lampshade"))
    return Asset("street_lamp", tuple(b.parts), (0.2, 1.5, h))


def sign(rng: U, pal: Palette) -> Asset:
    metal = pal.pick("metal")
    h, s = rng.uniform(2.1, 2.5), rng.uniform(0.3, 0.45)
    b = Builder()
    b.cylinder("pole", (0, 0, (h + s) / 2), 0.03, (h + s) / 2, metal)
    if rng.random() < 0.5:
        b.cylinder("plate", (0, 0.04, h + s), s, 0.01, pal.pick("plastic_colour"), axis="y")
    else:
        b.box("plate", (0, 0.04, h + s), (s, 0.01, s), pal.pick("plastic_colour"))
    return Asset("sign", tuple(b.parts), (s, 0.06, h + 2 * s))


def bench(rng: U, pal: Palette) -> Asset:
    wood, metal = pal.pick("wood"), pal.pick("metal")
    hx = rng.uniform(0.75, 0.9)
    b = Builder()
    for i in range(3):
        b.box(f"slat_{i}", (0, -0.15 + 0.1 * i, 0.45), (hx, 0.04, 0.015), wood)
    b.box("back", (0, -0.22, 0.7), (hx, 0.015, 0.12), wood)
    for i, sx in enumerate((1, -1)):
        b.box(f"leg_{i}", (sx * (hx - 0.1), -0.05, 0.22), (0.03, 0.2, 0.22), metal)
    return Asset("bench", tuple(b.parts), (hx, 0.25, 0.85))


def car(rng: U, pal: Palette) -> Asset:
    """A car-shaped solid: body, cabin with glass, four wheels; along x, origin on the road."""
    paint = pal.pick("car_paint" if rng.random() < 0.6 else "car_paint_colour")
    glass, rubber = pal.pick("glass"), pal.pick("rubber")
    L, Wd, H = rng.uniform(3.6, 4.9), rng.uniform(1.6, 1.9), rng.uniform(1.4, 1.6)
    wr = rng.uniform(0.3, 0.35)
    b = Builder()
    b.box("body", (0, 0, wr + 0.35), (L / 2, Wd / 2, 0.33), paint)
    cab = L * rng.uniform(0.28, 0.36)
    b.box("cabin", (-L * 0.05, 0, (H + wr + 0.68) / 2), (cab, Wd / 2 - 0.08, (H - wr - 0.68) / 2), glass)
    b.box("roof", (-L * 0.05, 0, H - 0.03), (cab - 0.1, Wd / 2 - 0.1, 0.03), paint)
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        b.cylinder(f"wheel_{i}", (sx * (L / 2 - 0.75), sy * (Wd / 2 - 0.1), wr), wr, 0.1, rubber, axis="y")
    b.box("lights_front", (L / 2 + 0.005, 0, wr + 0.5), (0.005, Wd / 2 - 0.15, 0.05), pal.pick("ceramic"))
    return Asset("car", tuple(b.parts), (L / 2, Wd / 2, H))


def tree(rng: U, pal: Palette) -> Asset:
    bark, leaves = pal.pick("bark"), pal.pick("foliage")
    h, r = rng.uniform(5.0, 12.0), rng.uniform(0.1, 0.25)
    crown = rng.uniform(1.5, 3.5)
    b = Builder()
    b.cylinder("trunk", (0, 0, h * 0.35), r, h * 0.35, bark)
    for i in range(int(rng.integers(2, 5))):
        off = rng.uniform(-0.4, 0.4, 2) * crown
        b.sphere(
            f"crown_{i}", (off[0], off[1], h - crown * rng.uniform(0.8, 1.1)), crown * rng.uniform(0.6, 0.9), leaves
        )
    return Asset("tree", tuple(b.parts), (crown * 1.3, crown * 1.3, h))


def bush(rng: U, pal: Palette) -> Asset:
    leaves = pal.pick("foliage")
    b = Builder()
    r = rng.uniform(0.3, 0.75)
    for i in range(int(rng.integers(1, 4))):
        b.sphere(
            f"bush_{i}",
            (rng.uniform(-0.5, 0.5) * r, rng.uniform(-0.5, 0.5) * r, r * 0.6),
            r * rng.uniform(0.7, 1.0),
            leaves,
        )
    return Asset("bush", tuple(b.parts), (r * 1.5, r * 1.5, r * 1.6))
