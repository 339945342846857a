"""Furniture factories. Each ``f(rng, palette) -> Asset``; dimensions in metres with their sources:

* Neufert, *Architects' Data* (4th ed., 2012), furniture chapter: dining table 0.72-0.76 m high, 0.8-0.9 m
  wide per 4 seats and 0.6 m of edge per diner; chair seat 0.43-0.48 m high, 0.40-0.46 m wide and deep,
  back top 0.80-0.95 m; sofa seat 0.40-0.45 m, depth 0.85-1.0 m, back 0.75-0.9 m; bed mattress top
  0.45-0.60 m; kitchen worktop 0.90 m high, 0.60 m deep (also EN 1116), wall units 0.30-0.35 m deep
  with their bottom at 1.4-1.5 m;
* EN 527-1 (office work tables): desk height 0.72-0.76 m (fixed), depth 0.6-0.8 m, width 1.0-1.6 m;
* EN 1725 / docs/design.md §7: beds 0.9-1.8 m wide, 1.9-2.1 m long;
* shelves 0.25-0.40 m deep (docs/design.md §7); IKEA Billy 0.80 x 0.28 x 2.02 m with 0.32-0.38 m shelf spacing;
* books: octavo to quarto, 0.18-0.30 m tall, 0.12-0.22 m deep, 15-60 mm thick;
* 24-inch monitor: panel 0.53 x 0.32 m, 0.1-0.15 m above the desk; keyboard 0.44 x 0.13 x 0.03 m;
* breakfast bar (Neufert, kitchens): a counter 0.9-1.05 m high, 0.3-0.45 m deep, 0.6 m of edge per stool, the
  seat 0.25-0.35 m below the top.
"""

from __future__ import annotations

import numpy as np

from visynth.scenes.assets import Asset, Builder, Palette, Surface

U = np.random.Generator  # rng type


def _legs(b: Builder, hx: float, hy: float, height: float, r: float, mat: str, inset: float, square: bool) -> None:
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        c = (sx * (hx - inset), sy * (hy - inset), height / 2)
        if square:
            b.box(f"leg_{i}", c, (r, r, height / 2), mat)
        else:
            b.cylinder(f"leg_{i}", c, r, height / 2, mat)


def table(rng: U, pal: Palette, coffee: bool = False) -> Asset:
    wood = pal.pick("wood")
    if coffee:  # coffee tables: 0.40-0.45 m high (Neufert)
        h, hx, hy = rng.uniform(0.40, 0.45), rng.uniform(0.45, 0.65), rng.uniform(0.28, 0.4)
    else:
        h, hx, hy = rng.uniform(0.72, 0.76), rng.uniform(0.6, 0.9), rng.uniform(0.4, 0.45)
    t = rng.uniform(0.02, 0.04)
    b = Builder()
    b.box("top", (0, 0, h - t / 2), (hx, hy, t / 2), wood)
    square = bool(rng.random() < 0.5)
    _legs(b, hx, hy, h - t, rng.uniform(0.02, 0.035), wood if rng.random() < 0.7 else pal.pick("metal"), 0.06, square)
    if not coffee and rng.random() < 0.6:  # apron rails under the top
        b.box("apron_0", (0, hy - 0.06, h - t - 0.04), (hx - 0.06, 0.01, 0.04), wood)
        b.box("apron_1", (0, -hy + 0.06, h - t - 0.04), (hx - 0.06, 0.01, 0.04), wood)
    return Asset(
        "coffee_table" if coffee else "table",
        tuple(b.parts),
        (hx, hy, h),
        (Surface((0, 0, h), (hx - 0.05, hy - 0.05)),),
    )


def chair(rng: U, pal: Palette) -> Asset:
    mat = pal.pick("wood") if rng.random() < 0.6 else pal.pick("plastic")
    seat_h, hw, hd = rng.uniform(0.43, 0.48), rng.uniform(0.20, 0.23), rng.uniform(0.20, 0.23)
    top = rng.uniform(0.80, 0.95)
    b = Builder()
    b.box("seat", (0, 0, seat_h - 0.02), (hw, hd, 0.02), mat)
    if rng.random() < 0.4:
        b.box("cushion", (0, 0.01, seat_h + 0.015), (hw - 0.02, hd - 0.03, 0.015), pal.pick("fabric_colour"))
    _legs(b, hw, hd, seat_h - 0.04, 0.015, mat, 0.025, bool(rng.random() < 0.5))
    # The back: two posts and a backrest panel, at the rear (-y).
    for i, sx in enumerate((1, -1)):
        b.box(f"post_{i}", (sx * (hw - 0.02), -hd + 0.015, (seat_h + top) / 2), (0.015, 0.015, (top - seat_h) / 2), mat)
    b.box("back", (0, -hd + 0.015, top - 0.1), (hw - 0.02, 0.01, rng.uniform(0.06, 0.12)), mat)
    return Asset("chair", tuple(b.parts), (hw, hd, top))


def sofa(rng: U, pal: Palette, half_width: float | None = None, kind: str = "sofa") -> Asset:
    """A sofa 1.6-2.4 m wide (2-3 seats), or an armchair (``half_width`` 0.38-0.5, one seat)."""
    fab = (
        pal.pick("fabric")
        if rng.random() < 0.6
        else (pal.pick("leather") if rng.random() < 0.5 else pal.pick("fabric_colour"))
    )
    hx, hy = rng.uniform(0.8, 1.2) if half_width is None else half_width, rng.uniform(0.43, 0.5)
    seat, back, arm = rng.uniform(0.40, 0.45), rng.uniform(0.75, 0.9), rng.uniform(0.55, 0.65)
    aw = rng.uniform(0.08, 0.15)
    b = Builder()
    b.box("base", (0, 0.02, 0.16), (hx - aw, hy - 0.02, 0.12), fab)
    n = 1 if hx < 0.6 else 2 if hx < 1.0 else 3
    cw = (hx - aw) / n
    for i in range(n):
        b.box(
            f"cushion_{i}",
            (-hx + aw + cw * (2 * i + 1), 0.05, (seat + 0.28) / 2),
            (cw - 0.01, hy - 0.08, (seat - 0.28) / 2),
            fab,
        )
        b.box(
            f"back_cushion_{i}",
            (-hx + aw + cw * (2 * i + 1), -hy + 0.14, (seat + back) / 2 - 0.02),
            (cw - 0.01, 0.08, (back - seat) / 2 - 0.02),
            fab,
        )
    b.box("back", (0, -hy + 0.05, back / 2), (hx, 0.05, back / 2), fab)
    for i, sx in enumerate((1, -1)):
        b.box(f"arm_{i}", (sx * (hx - aw / 2), 0.0, arm / 2), (aw / 2, hy, arm / 2), fab)
    feet = pal.pick("wood")
    _legs(b, hx, hy, 0.04, 0.02, feet, 0.05, False)
    return Asset(kind, tuple(b.parts), (hx, hy, back))


def armchair(rng: U, pal: Palette) -> Asset:
    """An armchair: 0.76-1.0 m wide (Neufert: easy chairs 0.7-1.0 m), the sofa's seat and back heights."""
    return sofa(rng, pal, float(rng.uniform(0.38, 0.5)), "armchair")


def side_table(rng: U, pal: Palette) -> Asset:
    """A side table or nightstand-height occasional table: 0.45-0.6 m high, 0.35-0.55 m square, on four legs
    with a lower shelf (common product sizes)."""
    mat = pal.pick("wood")
    h, hx = rng.uniform(0.45, 0.6), rng.uniform(0.175, 0.275)
    b = Builder()
    b.box("top", (0, 0, h - 0.01), (hx, hx, 0.01), mat)
    _legs(b, hx, hx, h - 0.02, 0.015, mat if rng.random() < 0.6 else pal.pick("metal"), 0.025, True)
    if rng.random() < 0.6:
        b.box("shelf", (0, 0, 0.15), (hx - 0.03, hx - 0.03, 0.008), mat)
    return Asset("side_table", tuple(b.parts), (hx, hx, h), (Surface((0, 0, h), (hx - 0.03, hx - 0.03)),))


def stool(rng: U, pal: Palette) -> Asset:
    """A kitchen bar stool (seat 0.6-0.75 m, for a 0.9 m worktop; Neufert) or a low stool (0.45 m): a round
    seat 0.3-0.36 m across on four splayed-free legs with a footrest ring of rails."""
    mat = pal.pick("wood") if rng.random() < 0.5 else pal.pick("metal")
    h = rng.uniform(0.6, 0.75) if rng.random() < 0.7 else 0.45
    r = rng.uniform(0.15, 0.18)
    b = Builder()
    b.cylinder("seat", (0, 0, h - 0.02), r, 0.02, pal.pick("wood") if rng.random() < 0.6 else pal.pick("leather"))
    a = r * 0.6
    _legs(b, a, a, h - 0.04, 0.012, mat, 0.0, False)
    for i, (c, half) in enumerate((((0, a, 0.25), (a, 0.008, 0.008)), ((0, -a, 0.25), (a, 0.008, 0.008)))):
        b.box(f"rail_{i}", c, half, mat)
    return Asset("stool", tuple(b.parts), (r, r, h))


def bed(rng: U, pal: Palette) -> Asset:
    wood, linen = pal.pick("wood"), pal.pick("fabric")
    width = float(rng.choice([0.9, 1.2, 1.4, 1.6, 1.8]))
    hx, hy = width / 2 + 0.03, rng.uniform(1.0, 1.08)
    top = rng.uniform(0.45, 0.6)
    b = Builder()
    b.box("frame", (0, 0, 0.16), (hx, hy, 0.1), wood)
    _legs(b, hx, hy, 0.06, 0.03, wood, 0.05, True)
    b.box("mattress", (0, 0.02, (0.26 + top) / 2), (hx - 0.03, hy - 0.05, (top - 0.26) / 2), linen)
    b.box("duvet", (0, 0.25, top + 0.03), (hx - 0.01, hy - 0.32, 0.03), pal.pick("fabric_colour"))
    for i in range(1 if width < 1.2 else 2):
        px = 0.0 if width < 1.2 else (i - 0.5) * width / 2
        b.box(f"pillow_{i}", (px, -hy + 0.3, top + 0.06), (min(0.3, width / 4 - 0.02), 0.2, 0.06), linen)
    hb = rng.uniform(0.9, 1.1)
    b.box("headboard", (0, -hy - 0.03, hb / 2), (hx, 0.03, hb / 2), wood)
    return Asset("bed", tuple(b.parts), (hx, hy + 0.06, hb))


def bookcase(rng: U, pal: Palette) -> Asset:
    """A bookcase filled with books standing on every shelf, gaps and a leaning book here and there."""
    wood = pal.pick("wood")
    hx, hy, h = rng.uniform(0.3, 0.5), rng.uniform(0.125, 0.2), rng.uniform(1.0, 2.0)
    t = 0.018
    b = Builder()
    for i, sx in enumerate((1, -1)):
        b.box(f"side_{i}", (sx * (hx - t / 2), 0, h / 2), (t / 2, hy, h / 2), wood)
    b.box("back", (0, -hy + 0.004, h / 2), (hx - t, 0.004, h / 2), wood)
    spacing = rng.uniform(0.32, 0.38)
    levels = list(np.arange(0.06, h - 0.05, spacing)) + [h - t / 2]
    for k, z in enumerate(levels):
        b.box(f"shelf_{k}", (0, 0, z), (hx - t, hy, t / 2), wood)
    for k, z in enumerate(levels[:-1]):
        x = -hx + t
        j = 0
        room = levels[k + 1] - z - t
        while True:
            thick = rng.uniform(0.015, 0.06)
            if x + thick > hx - t - 0.01:
                break
            if rng.random() < 0.08:  # a gap
                x += rng.uniform(0.03, 0.12)
                continue
            bh = min(rng.uniform(0.18, 0.30), room - 0.01)
            bd = min(rng.uniform(0.12, 0.22), 2 * hy - 0.02)
            mat = pal.pick("book_colour" if rng.random() < 0.5 else "book")
            b.box(
                f"book_{k}_{j}",
                (x + thick / 2, hy - bd / 2 - 0.005, z + t / 2 + bh / 2),
                (thick / 2, bd / 2, bh / 2),
                mat,
            )
            x += thick + 0.002
            j += 1
    return Asset("bookcase", tuple(b.parts), (hx, hy, h), (Surface((0, 0, h), (hx - 0.04, hy - 0.03)),))


def cabinet(rng: U, pal: Palette) -> Asset:
    """A chest of drawers (fronts 0.15-0.25 m tall with knobs) or a two-door sideboard."""
    wood = pal.pick("wood") if rng.random() < 0.7 else pal.pick("paint_tinted")
    hx, hy, h = rng.uniform(0.2, 0.6), rng.uniform(0.2, 0.3), rng.uniform(0.5, 1.2)
    b = Builder()
    b.box("carcass", (0, -0.01, h / 2 + 0.03), (hx, hy - 0.01, h / 2 - 0.03), wood)
    b.box("plinth", (0, -0.03, 0.015), (hx - 0.02, hy - 0.04, 0.015), wood)
    knob = pal.pick("metal")
    if rng.random() < 0.6:
        n = max(2, int((h - 0.06) / rng.uniform(0.15, 0.25)))
        fh = (h - 0.06) / n
        for i in range(n):
            z = 0.06 + fh * (i + 0.5)
            b.box(f"drawer_{i}", (0, hy - 0.005, z), (hx - 0.01, 0.01, fh / 2 - 0.004), wood)
            b.sphere(f"knob_{i}", (0, hy + 0.015, z), 0.012, knob)
    else:
        for i, sx in enumerate((1, -1)):
            b.box(f"door_{i}", (sx * hx / 2, hy - 0.005, h / 2 + 0.03), (hx / 2 - 0.006, 0.01, h / 2 - 0.035), wood)
            b.box(f"handle_{i}", (sx * 0.04, hy + 0.012, h * 0.6), (0.008, 0.008, 0.06), knob)
    return Asset("cabinet", tuple(b.parts), (hx, hy, h), (Surface((0, 0, h), (hx - 0.03, hy - 0.03)),))


def breakfast_bar(rng: U, pal: Palette) -> Asset:
    """A wall-mounted breakfast bar: a top 1.2-1.8 m long on two or three brackets, its back on the wall (the
    asset's -y side), for the stools placed at it (``scenes.rooms``). Cups, bowls and bottles stand on it."""
    top = pal.pick("marble") if rng.random() < 0.4 else pal.pick("wood")
    metal = pal.pick("metal")
    hx, hy = rng.uniform(0.6, 0.9), rng.uniform(0.15, 0.225)
    h, t = rng.uniform(0.9, 1.05), rng.uniform(0.03, 0.04)
    b = Builder()
    b.box("top", (0, 0, h - t / 2), (hx, hy, t / 2), top)
    n = 2 if hx < 0.75 else 3
    for i in range(n):  # brackets: a 0.25 m arm under the top, on the wall
        x = -hx + 0.1 + i * (2 * hx - 0.2) / (n - 1)
        b.box(f"bracket_{i}", (x, -hy + 0.13, h - t - 0.02), (0.012, 0.12, 0.02), metal)
        b.box(f"bracket_plate_{i}", (x, -hy + 0.006, h - t - 0.12), (0.02, 0.006, 0.1), metal)
    return Asset("breakfast_bar", tuple(b.parts), (hx, hy, h), (Surface((0, 0, h), (hx - 0.05, hy - 0.05)),))


def desk(rng: U, pal: Palette) -> Asset:
    """A desk with a monitor (on a stand), keyboard and mouse; a drawer pedestal on one side."""
    wood, metal = pal.pick("wood"), pal.pick("metal")
    h, hx, hy = rng.uniform(0.72, 0.76), rng.uniform(0.5, 0.8), rng.uniform(0.3, 0.4)
    b = Builder()
    b.box("top", (0, 0, h - 0.0125), (hx, hy, 0.0125), wood)
    _legs(b, hx, hy, h - 0.025, 0.02, metal, 0.04, True)
    if rng.random() < 0.6:
        side = float(rng.choice([-1, 1]))
        b.box("pedestal", (side * (hx - 0.22), 0, (h - 0.025) / 2), (0.2, hy - 0.03, (h - 0.025) / 2 - 0.01), wood)
        for i in range(3):
            b.box(f"drawer_{i}", (side * (hx - 0.22), hy - 0.02, 0.12 + i * 0.2), (0.18, 0.01, 0.09), wood)
    plastic, screen = pal.pick("plastic"), pal.pick("screen")
    mx = rng.uniform(-0.2, 0.2) * hx
    pw, ph = rng.uniform(0.24, 0.3), rng.uniform(0.15, 0.19)  # 21-27 inch panels
    lift = rng.uniform(0.1, 0.15)
    b.box("monitor_stand_base", (mx, -hy + 0.15, h + 0.008), (0.1, 0.08, 0.008), plastic)
    b.box("monitor_stand", (mx, -hy + 0.12, h + lift / 2 + 0.01), (0.025, 0.015, lift / 2), plastic)
    b.box("monitor", (mx, -hy + 0.1, h + lift + ph), (pw, 0.02, ph), plastic)
    b.box("monitor_screen", (mx, -hy + 0.121, h + lift + ph), (pw - 0.01, 0.002, ph - 0.01), screen)
    b.box("keyboard", (mx, 0.05, h + 0.012), (0.22, 0.065, 0.012), plastic)
    b.box("mouse", (mx + 0.3, 0.06, h + 0.015), (0.03, 0.055, 0.015), plastic)
    return Asset(
        "desk", tuple(b.parts), (hx, hy, h + lift + 2 * ph), (Surface((0, 0.2 * hy, h), (hx - 0.35, 0.4 * hy)),)
    )


def kitchen_counter(rng: U, pal: Palette, length: float) -> Asset:
    """Base units along a wall (0.9 m worktop, 0.6 m deep, 0.6 m doors) and wall units above (EN 1116)."""
    front = pal.pick("paint_tinted") if rng.random() < 0.5 else pal.pick("wood")
    worktop = pal.pick("marble") if rng.random() < 0.5 else pal.pick("wood")
    metal = pal.pick("metal")
    hx, hy = length / 2, 0.3
    b = Builder()
    b.box("base", (0, -0.02, 0.47), (hx, hy - 0.02, 0.4), front)
    b.box("plinth", (0, -0.05, 0.035), (hx, hy - 0.05, 0.035), pal.pick("plastic"))
    b.box("worktop", (0, 0.0, 0.885), (hx, hy, 0.02), worktop)
    n = max(1, int(round(length / 0.6)))
    w = length / n
    upper = bool(rng.random() < 0.75)
    for i in range(n):
        x = -hx + w * (i + 0.5)
        b.box(f"door_{i}", (x, hy - 0.01, 0.47), (w / 2 - 0.004, 0.01, 0.38), front)
        b.box(f"handle_{i}", (x + w * 0.35, hy + 0.01, 0.78), (0.05, 0.008, 0.008), metal)
        if upper:
            b.box(f"wall_unit_{i}", (x, -hy + 0.175, 1.8), (w / 2 - 0.004, 0.175, 0.35), front)
    if upper or rng.random() < 0.5:  # a tiled splashback on the wall between the worktop and the wall units
        b.box("splashback", (0, -hy + 0.004, 1.175), (hx, 0.004, 0.27), pal.pick("tiles"))
    if rng.random() < 0.7:  # a sink
        b.box("sink", (rng.uniform(-0.5, 0.5) * (hx - 0.4), 0.0, 0.9), (0.3, 0.22, 0.012), metal)
    return Asset(
        "kitchen_counter",
        tuple(b.parts),
        (hx, hy, 2.15 if upper else 0.905),
        (Surface((0, 0.05, 0.905), (hx - 0.05, hy - 0.1)),),
    )
