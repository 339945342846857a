"""Room fixtures. Wall-mounted ones (doors, windows, radiators, curtains, pictures) have their origin on
the wall's face at floor level, +y pointing into the room. Dimensions and sources:

* doors: leaf 0.8-0.9 x 2.0-2.1 m (DIN 18101; docs/design.md §7), frame (architrave) 50-80 mm wide;
* windows: sill at 0.8-1.0 m, 1.0-1.6 m wide, 1.2-1.5 m tall (Neufert, windows); frame 50-70 mm;
* panel radiators: 0.3-0.9 m tall, 0.6-1.6 m long, 0.1 m deep, 0.1-0.15 m above the floor (EN 442);
* lamps: floor lamps 1.5-1.8 m, shades 0.3-0.5 m across; ceiling pendants 0.3-0.5 m below the ceiling;
* rugs: 1.2 x 1.7 m to 2.0 x 3.0 m (common rug sizes); curtains hang 0.15-0.3 m beyond the window;
* picture frames: 0.3-1.0 m, 20-40 mm deep.
"""

from __future__ import annotations

import numpy as np

from visynth.scenes.assets import Asset, Builder, Palette, Surface

U = np.random.Generator


def door(rng: U, pal: Palette) -> Asset:
    leaf = pal.pick("wood") if rng.random() < 0.5 else pal.pick("paint_tinted")
    frame, metal = pal.pick("plaster"), pal.pick("metal")
    w, h, f = rng.uniform(0.8, 0.9), rng.uniform(2.0, 2.1), rng.uniform(0.05, 0.08)
    b = Builder()
    b.box("leaf", (0, 0.02, h / 2), (w / 2, 0.02, h / 2), leaf)
    for i, sx in enumerate((1, -1)):
        b.box(f"frame_{i}", (sx * (w / 2 + f / 2), 0.015, (h + f) / 2), (f / 2, 0.015, (h + f) / 2), frame)
    b.box("frame_top", (0, 0.015, h + f / 2), (w / 2, 0.015, f / 2), frame)
    side = float(rng.choice([-1, 1]))
    b.box("handle", (side * (w / 2 - 0.07), 0.06, 1.05), (0.06, 0.01, 0.01), metal)
    b.cylinder("handle_rose", (side * (w / 2 - 0.07), 0.045, 1.05), 0.025, 0.005, metal, axis="y")
    return Asset("door", tuple(b.parts), (w / 2 + f, 0.07, h + f))


def window(rng: U, pal: Palette) -> Asset:
    """A window on the wall: a bright pane (sky light, self-lit) behind a frame with mullions and a sill."""
    frame, pane = pal.pick("plaster" if rng.random() < 0.6 else "wood"), pal.pick("sky_window")
    w, h, sill = rng.uniform(1.0, 1.6), rng.uniform(1.2, 1.5), rng.uniform(0.8, 1.0)
    f = rng.uniform(0.05, 0.07)
    b = Builder()
    b.box("pane", (0, 0.004, sill + h / 2), (w / 2, 0.004, h / 2), pane)
    for i, sx in enumerate((1, -1)):
        b.box(f"frame_{i}", (sx * (w / 2 + f / 2), 0.03, sill + h / 2), (f / 2, 0.03, h / 2 + f), frame)
    b.box("frame_top", (0, 0.03, sill + h + f / 2), (w / 2, 0.03, f / 2), frame)
    b.box("frame_bottom", (0, 0.03, sill - f / 2), (w / 2, 0.03, f / 2), frame)
    b.box("mullion", (0, 0.025, sill + h / 2), (0.025, 0.025, h / 2), frame)
    if rng.random() < 0.5:
        b.box("transom", (0, 0.025, sill + h * 0.7), (w / 2, 0.025, 0.025), frame)
    b.box("sill", (0, 0.09, sill - f - 0.02), (w / 2 + f + 0.05, 0.09, 0.02), frame)
    return Asset("window", tuple(b.parts), (w / 2 + f + 0.05, 0.18, sill + h + f))


def radiator(rng: U, pal: Palette) -> Asset:
    paint, metal = pal.pick("ceramic"), pal.pick("metal")
    length, h, z0 = rng.uniform(0.6, 1.6), rng.uniform(0.3, 0.9), rng.uniform(0.1, 0.15)
    b = Builder()
    b.box("panel", (0, 0.06, z0 + h / 2), (length / 2, 0.025, h / 2), paint)
    n = int(length / 0.1)
    for i in range(min(n, 14)):  # convector fins read as vertical ribs (every ~0.1 m)
        x = -length / 2 + (i + 0.5) * length / min(n, 14)
        b.box(f"rib_{i}", (x, 0.09, z0 + h / 2), (0.012, 0.006, h / 2 - 0.01), paint)
    b.cylinder("valve", (length / 2 + 0.03, 0.06, z0 + 0.05), 0.015, 0.05, metal)
    return Asset("radiator", tuple(b.parts), (length / 2 + 0.05, 0.1, z0 + h))


def floor_lamp(rng: U, pal: Palette) -> Asset:
    metal, shade = pal.pick("metal"), pal.pick("lampshade")
    h, r = rng.uniform(1.5, 1.8), rng.uniform(0.15, 0.25)
    b = Builder()
    b.cylinder("base", (0, 0, 0.015), 0.14, 0.015, metal)
    b.cylinder("pole", (0, 0, h / 2), 0.012, h / 2, metal)
    b.cylinder("shade", (0, 0, h - 0.1), r, 0.12, shade)
    return Asset("floor_lamp", tuple(b.parts), (r, r, h + 0.02))


def table_lamp(rng: U, pal: Palette) -> Asset:
    base, shade = pal.pick("ceramic"), pal.pick("lampshade")
    h, r = rng.uniform(0.35, 0.55), rng.uniform(0.1, 0.18)
    b = Builder()
    b.cylinder("base", (0, 0, h * 0.25), rng.uniform(0.05, 0.08), h * 0.25, base)
    b.cylinder("stem", (0, 0, h * 0.6), 0.01, h * 0.15, pal.pick("metal"))
    b.cylinder("shade", (0, 0, h * 0.85), r, h * 0.15, shade)
    return Asset("table_lamp", tuple(b.parts), (r, r, h))


def pendant(rng: U, pal: Palette, drop: float) -> Asset:
    """A ceiling pendant: cord and shade hanging ``drop`` metres from the ceiling (origin at the ceiling)."""
    shade = pal.pick("lampshade")
    r = rng.uniform(0.15, 0.25)
    b = Builder()
    b.cylinder("cord", (0, 0, -drop / 2), 0.005, drop / 2, pal.pick("plastic"))
    b.cylinder("shade", (0, 0, -drop - 0.1), r, 0.1, shade)
    return Asset("pendant", tuple(b.parts), (r, r, drop + 0.2))


def rug(rng: U, pal: Palette) -> Asset:
    size = [(1.2, 1.7), (1.6, 2.3), (2.0, 3.0), (1.4, 2.0)][int(rng.integers(4))]
    b = Builder()
    b.box("rug", (0, 0, 0.006), (size[1] / 2, size[0] / 2, 0.006), pal.pick("rug"))
    return Asset("rug", tuple(b.parts), (size[1] / 2, size[0] / 2, 0.012))


def curtain(rng: U, pal: Palette, width: float, top: float) -> Asset:
    """Two curtains drawn open at the sides of a window ``width`` wide, hanging from ``top`` to the floor,
    in folds (a row of slim boxes of alternating depth), on a rail 0.2 m out (clear of the sill)."""
    fab = pal.pick("fabric_colour" if rng.random() < 0.5 else "fabric")
    b = Builder()
    fold = 0.06
    for side, sx in enumerate((1, -1)):
        panel = rng.uniform(0.25, 0.45)
        n = int(panel / fold)
        for i in range(n):
            x = sx * (width / 2 + 0.2 - panel + (i + 0.5) * fold)
            depth = 0.03 if i % 2 else 0.05
            b.box(
                f"fold_{side}_{i}",
                (x, 0.19 + depth / 2, (top - 0.02) / 2 + 0.01),
                (fold / 2, depth / 2, (top - 0.02) / 2),
                fab,
            )
    b.cylinder("rail", (0, 0.21, top + 0.02), 0.012, width / 2 + 0.3, pal.pick("metal"), axis="x")
    return Asset("curtain", tuple(b.parts), (width / 2 + 0.35, 0.25, top + 0.04))


def picture(rng: U, pal: Palette, art) -> Asset:
    """A framed picture at eye height (centre 1.4-1.7 m); ``art`` is its material name (a texture)."""
    frame = pal.pick("wood" if rng.random() < 0.6 else "metal")
    w, h, f = rng.uniform(0.3, 1.0), rng.uniform(0.3, 0.8), rng.uniform(0.02, 0.05)
    z = rng.uniform(1.4, 1.7)
    d = rng.uniform(0.02, 0.04)
    b = Builder()
    b.box("art", (0, d / 2, z), (w / 2, d / 2, h / 2), art)
    for i, sx in enumerate((1, -1)):
        b.box(f"frame_{i}", (sx * (w / 2 + f / 2), d / 2 + 0.003, z), (f / 2, d / 2 + 0.003, h / 2 + f), frame)
    for i, sz in enumerate((1, -1)):
        b.box(f"frame_{i + 2}", (0, d / 2 + 0.003, z + sz * (h / 2 + f / 2)), (w / 2, d / 2 + 0.003, f / 2), frame)
    return Asset("picture", tuple(b.parts), (w / 2 + f, d + 0.006, z + h / 2 + f))


def wall_shelf(rng: U, pal: Palette) -> Asset:
    """A floating wall shelf 0.6-1.2 m long, 0.2-0.25 m deep, 1.2-1.8 m up, with books and things on it."""
    wood = pal.pick("wood")
    hx, hy, z = rng.uniform(0.3, 0.6), rng.uniform(0.1, 0.125), rng.uniform(1.2, 1.8)
    b = Builder()
    b.box("board", (0, hy, z), (hx, hy, 0.012), wood)
    for i, sx in enumerate((1, -1)):
        b.box(f"bracket_{i}", (sx * (hx - 0.08), 0.06, z - 0.08), (0.01, 0.06, 0.07), pal.pick("metal"))
    x = -hx + 0.02
    j = 0
    while x < hx * rng.uniform(0.0, 0.8):
        t = rng.uniform(0.015, 0.05)
        bh = rng.uniform(0.16, 0.26)
        b.box(
            f"book_{j}",
            (x + t / 2, hy, z + 0.012 + bh / 2),
            (t / 2, min(0.09, hy - 0.01), bh / 2),
            pal.pick("book_colour" if rng.random() < 0.5 else "book"),
        )
        x += t + 0.002
        j += 1
    return Asset(
        "wall_shelf",
        tuple(b.parts),
        (hx, 2 * hy, z + 0.3),
        (Surface((x / 2 + hx / 2, hy, z + 0.012), (max((hx - x) / 2 - 0.02, 0.01), hy - 0.02)),),
    )


def pinboard(rng: U, pal: Palette) -> Asset:
    """A cork pinboard 0.6-1.2 x 0.45-0.9 m (common sizes), centre 1.3-1.6 m up, in a thin frame, with 4-12
    notes, prints and photos pinned on it (A6-A4: 0.1-0.3 m)."""
    cork, frame, paper = pal.pick("cork"), pal.pick("wood"), pal.pick("paper")
    hx, hz, z = rng.uniform(0.3, 0.6), rng.uniform(0.22, 0.45), rng.uniform(1.3, 1.6)
    b = Builder()
    b.box("board", (0, 0.006, z), (hx, 0.006, hz), cork)
    for i, sx in enumerate((1, -1)):
        b.box(f"frame_{i}", (sx * (hx + 0.01), 0.008, z), (0.01, 0.008, hz + 0.02), frame)
        b.box(f"frame_{i + 2}", (0, 0.008, z + sx * (hz + 0.01)), (hx, 0.008, 0.01), frame)
    for i in range(int(rng.integers(4, 13))):
        w, h = rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.15)
        cx, cz = rng.uniform(-hx + w, hx - w), z + rng.uniform(-hz + h, hz - h)
        b.box(f"note_{i}", (cx, 0.0125 + 0.0005 * i, cz), (w, 0.0005, h), paper, yaw=0.0)
    return Asset("pinboard", tuple(b.parts), (hx + 0.02, 0.03, z + hz + 0.02))
