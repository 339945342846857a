"""Small objects that stand on surfaces or the floor. Sizes:

* mug 80-90 mm across, 90-100 mm tall; glass bottle 65-80 mm across, 0.25-0.32 m tall (750 ml wine, 1 l);
* potted plants: pots 0.12-0.35 m across; house plants 0.3-1.5 m tall;
* cardboard boxes 0.15-0.6 m; waste bins 0.25-0.35 m across, 0.3-0.45 m tall (10-30 l);
* books lying in a stack: 0.18-0.30 m x 0.12-0.22 m x 15-50 mm.
"""

from __future__ import annotations

import numpy as np

from visynth.scenes.assets import Asset, Builder, Palette

U = np.random.Generator


def cup(rng: U, pal: Palette) -> Asset:
    r, h = rng.uniform(0.04, 0.045), rng.uniform(0.09, 0.10)
    b = Builder()
    b.cylinder("cup", (0, 0, h / 2), r, h / 2, pal.pick("ceramic"))
    b.box("handle", (r + 0.012, 0, h / 2), (0.012, 0.005, h / 3), pal.pick("ceramic"))
    return Asset("cup", tuple(b.parts), (r + 0.024, r, h))


def bottle(rng: U, pal: Palette) -> Asset:
    r, h = rng.uniform(0.033, 0.04), rng.uniform(0.25, 0.32)
    mat = pal.pick("glass") if rng.random() < 0.6 else pal.pick("plastic_colour")
    b = Builder()
    b.cylinder("body", (0, 0, h * 0.33), r, h * 0.33, mat)
    b.sphere("shoulder", (0, 0, h * 0.66), r * 0.999, mat)
    b.cylinder("neck", (0, 0, h * 0.82), r * 0.35, h * 0.18, mat)
    return Asset("bottle", tuple(b.parts), (r, r, h))


def plant(rng: U, pal: Palette, large: bool = False) -> Asset:
    pot = pal.pick("ceramic" if rng.random() < 0.6 else "plastic_colour")
    leaves = pal.pick("foliage")
    pr = rng.uniform(0.12, 0.18) if large else rng.uniform(0.06, 0.09)
    ph = pr * rng.uniform(1.2, 1.8)
    height = rng.uniform(0.7, 1.5) if large else rng.uniform(0.25, 0.5)
    b = Builder()
    b.cylinder("pot", (0, 0, ph / 2), pr, ph / 2, pot)
    b.cylinder(
        "stem", (0, 0, ph + (height - ph) * 0.35), 0.012 if large else 0.006, (height - ph) * 0.35, pal.pick("bark")
    )
    n = int(rng.integers(3, 7))
    crown = max(pr * 1.4, (height - ph) * 0.3)
    for i in range(n):
        ang = rng.uniform(0, 2 * np.pi)
        rad = rng.uniform(0.3, 0.9) * crown * 0.6
        z = ph + (height - ph) * rng.uniform(0.45, 0.85)
        b.sphere(f"leaves_{i}", (rad * np.cos(ang), rad * np.sin(ang), z), crown * rng.uniform(0.35, 0.6), leaves)
    return Asset("plant", tuple(b.parts), (crown, crown, height))


def box(rng: U, pal: Palette) -> Asset:
    hx, hy, hz = rng.uniform(0.07, 0.3, 3)
    b = Builder()
    b.box("box", (0, 0, hz), (hx, hy, hz), pal.pick("paper" if rng.random() < 0.5 else "plastic"))
    return Asset("box", tuple(b.parts), (hx, hy, 2 * hz))


def bin_(rng: U, pal: Palette) -> Asset:
    r, h = rng.uniform(0.125, 0.175), rng.uniform(0.3, 0.45)
    b = Builder()
    b.cylinder("bin", (0, 0, h / 2), r, h / 2, pal.pick("plastic" if rng.random() < 0.6 else "metal"))
    return Asset("bin", tuple(b.parts), (r, r, h))


def book_stack(rng: U, pal: Palette) -> Asset:
    b = Builder()
    z = 0.0
    hx, hy = 0.0, 0.0
    for i in range(int(rng.integers(1, 5))):
        t = rng.uniform(0.015, 0.05)
        x, y = rng.uniform(0.09, 0.15), rng.uniform(0.06, 0.11)
        b.box(
            f"book_{i}",
            (rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), z + t / 2),
            (x, y, t / 2),
            pal.pick("book_colour" if rng.random() < 0.5 else "book"),
            yaw=float(rng.uniform(-0.2, 0.2)),
        )
        z += t
        hx, hy = max(hx, x + 0.03), max(hy, y + 0.03)
    return Asset("books", tuple(b.parts), (hx, hy, z))


SURFACE_OBJECTS = (cup, bottle, plant, box, book_stack)
