"""Seeded procedural scene families. ``make_scene("indoor", seed)`` is a pure function of its arguments.

* ``indoor``: furnished rooms of real types and sizes (``scenes.rooms``);
* ``outdoor``: streets with buildings, street furniture, cars and trees (``scenes.streets``);
* ``indoor-basic``: the first primitive family: VOID-like rooms of 3-8 m with furniture-like clutter, posters and
  textured surfaces that give corner trackers something to follow, plus deliberately plain (untextured) walls and
  ceiling.
* ``outdoor-basic``: TartanAir-like town blocks over ~200 m: buildings, terrain mounds and a ground plane, so
  depths reach well beyond 50 m.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes import rooms, streets
from visynth.scenes.description import Light, Material, Primitive, Scene, Texture

FAMILIES = ("indoor", "outdoor", "indoor-basic", "outdoor-basic")


def _colour(rng: np.random.Generator, lo: float = 0.1, hi: float = 0.9) -> tuple[float, float, float]:
    return tuple(float(x) for x in rng.uniform(lo, hi, 3))


def _textured(rng: np.random.Generator, name: str, kinds: tuple[str, ...], period: tuple[float, float]) -> Material:
    kind = str(rng.choice(kinds))
    a = _colour(rng, 0.45, 0.95)
    b = _colour(rng, 0.02, 0.4)
    tex = Texture(kind, a, b, float(rng.uniform(*period)), int(rng.integers(0, 2**31)), 256)
    return Material(name, tex, roughness=float(rng.uniform(0.3, 0.9)), specular=float(rng.uniform(0.05, 0.4)))


def _plain(rng: np.random.Generator, name: str) -> Material:
    c = _colour(rng, 0.7, 0.95)
    return Material(name, Texture("flat", c, c), roughness=0.9, specular=0.05)


def _yaw(angle: float) -> tuple[float, float, float, float]:
    return tuple(float(x) for x in Rotation.from_euler("z", angle).as_quat())


def indoor_basic(seed: int) -> Scene:
    rng = stream(seed, "scene", "indoor")
    W, D = (float(x) for x in rng.uniform(3.0, 8.0, 2))
    H = float(rng.uniform(2.4, 3.2))
    t = 0.1  # wall thickness
    materials = [
        _textured(rng, "floor", ("noise", "checker", "bricks", "speckle"), (0.3, 0.8)),
        _plain(rng, "plain_wall"),
        _plain(rng, "ceiling"),
        _textured(rng, "wall_a", ("bricks", "noise", "speckle"), (0.4, 1.0)),
        _textured(rng, "wall_b", ("noise", "speckle", "checker", "stripes"), (0.4, 1.0)),
    ]
    objects: list[Primitive] = [
        Primitive("floor", "box", (W / 2 + t, D / 2 + t, t / 2), (0, 0, -t / 2), material="floor"),
        Primitive("ceiling", "box", (W / 2 + t, D / 2 + t, t / 2), (0, 0, H + t / 2), material="ceiling"),
    ]
    # One wall stays plain on purpose: real rooms have blank walls where trackers find nothing.
    plain_wall = int(rng.integers(4))
    walls = [
        ((0, D / 2 + t / 2, H / 2), (W / 2 + t, t / 2, H / 2)),
        ((0, -D / 2 - t / 2, H / 2), (W / 2 + t, t / 2, H / 2)),
        ((W / 2 + t / 2, 0, H / 2), (t / 2, D / 2, H / 2)),
        ((-W / 2 - t / 2, 0, H / 2), (t / 2, D / 2, H / 2)),
    ]
    for i, (pos, half) in enumerate(walls):
        mat = "plain_wall" if i == plain_wall else ("wall_a" if i % 2 == 0 else "wall_b")
        objects.append(Primitive(f"wall_{i}", "box", half, pos, material=mat))
    # Posters on the textured walls.
    for i in range(int(rng.integers(2, 5))):
        wall = int(rng.choice([w for w in range(4) if w != plain_wall]))
        materials.append(_textured(rng, f"poster_{i}", ("speckle", "noise", "checker"), (0.3, 0.8)))
        w, h = float(rng.uniform(0.4, 1.0)), float(rng.uniform(0.4, 0.9))
        z = float(rng.uniform(1.0, H - 0.6))
        if wall < 2:
            sign = 1 if wall == 0 else -1
            x = float(rng.uniform(-W / 2 + w, W / 2 - w))
            objects.append(
                Primitive(
                    f"poster_{i}", "box", (w / 2, 0.01, h / 2), (x, sign * (D / 2 - 0.01), z), material=f"poster_{i}"
                )
            )
        else:
            sign = 1 if wall == 2 else -1
            y = float(rng.uniform(-D / 2 + w, D / 2 - w))
            objects.append(
                Primitive(
                    f"poster_{i}", "box", (0.01, w / 2, h / 2), (sign * (W / 2 - 0.01), y, z), material=f"poster_{i}"
                )
            )
    # Furniture-like clutter, kept near the walls so the middle of the room stays walkable.
    n_items = int(rng.integers(5, 11))
    for i in range(n_items):
        mname = f"item_{i}"
        materials.append(_textured(rng, mname, ("noise", "speckle", "checker", "stripes", "bricks"), (0.1, 0.4)))
        kind = str(rng.choice(["table", "shelf", "box", "cylinder", "sphere"]))
        side = int(rng.integers(4))
        margin = float(rng.uniform(0.3, 0.7))
        along = float(rng.uniform(-0.4, 0.4))
        if side < 2:
            x, y = along * W, (1 if side == 0 else -1) * (D / 2 - margin)
        else:
            x, y = (1 if side == 2 else -1) * (W / 2 - margin), along * D
        yaw = float(rng.uniform(-np.pi, np.pi))
        if kind == "table":
            hx, hy, top = float(rng.uniform(0.3, 0.6)), float(rng.uniform(0.25, 0.45)), float(rng.uniform(0.45, 0.8))
            objects.append(Primitive(f"{mname}_top", "box", (hx, hy, 0.025), (x, y, top), _yaw(yaw), mname))
            objects.append(Primitive(f"{mname}_base", "cylinder", (0.06, top / 2), (x, y, top / 2), material=mname))
        elif kind == "shelf":
            hx, hy, hz = float(rng.uniform(0.3, 0.6)), float(rng.uniform(0.15, 0.25)), float(rng.uniform(0.6, 1.1))
            objects.append(Primitive(mname, "box", (hx, hy, hz), (x, y, hz), _yaw(yaw), mname))
        elif kind == "box":
            h = float(rng.uniform(0.1, 0.35))
            objects.append(Primitive(mname, "box", (h, h * rng.uniform(0.6, 1.4), h), (x, y, h), _yaw(yaw), mname))
        elif kind == "cylinder":
            r, h = float(rng.uniform(0.1, 0.25)), float(rng.uniform(0.2, 0.6))
            objects.append(Primitive(mname, "cylinder", (r, h), (x, y, h), material=mname))
        else:
            r = float(rng.uniform(0.1, 0.3))
            objects.append(Primitive(mname, "sphere", (r,), (x, y, r), material=mname))
    lights = [
        Light(
            "point",
            (float(rng.uniform(-W / 4, W / 4)), float(rng.uniform(-D / 4, D / 4)), H - 0.3),
            color=(1.0, 0.97, 0.9),
            intensity=0.7,
        ),
        Light(
            "directional",
            (0, 0, H),
            tuple(float(x) for x in rng.normal([0.3, 0.2, -1.0], 0.2)),
            intensity=0.4,
            cast_shadows=False,
        ),
    ]
    free = ((-W / 2 + 0.3, -D / 2 + 0.3, 0.4), (W / 2 - 0.3, D / 2 - 0.3, H - 0.3))
    return Scene(
        f"indoor_basic_{seed:06d}",
        tuple(objects),
        tuple(materials),
        tuple(lights),
        free,
        sky_color=(0.0, 0.0, 0.0),
        ambient=0.45,
        family="indoor-basic",
        seed=seed,
    )


def outdoor_basic(seed: int) -> Scene:
    rng = stream(seed, "scene", "outdoor")
    cell, n = 24.0, 8  # town blocks on an 8 x 8 grid of 24 m cells: ~190 m across
    half_town = cell * n / 2
    materials = [
        _textured(rng, "ground", ("noise",), (2.0, 6.0)),
        _textured(rng, "terrain", ("noise", "speckle"), (3.0, 8.0)),
    ]
    objects: list[Primitive] = [
        Primitive("ground", "box", (half_town + 60, half_town + 60, 0.5), (0, 0, -0.5), material="ground"),
    ]
    for k in range(6):
        materials.append(_textured(rng, f"facade_{k}", ("bricks", "stripes", "checker", "noise"), (1.5, 5.0)))
    for i in range(n):
        for j in range(n):
            cx, cy = -half_town + (i + 0.5) * cell, -half_town + (j + 0.5) * cell
            r = rng.random()
            if r < 0.15:  # an open square with a mound of terrain
                rad = float(rng.uniform(4.0, 9.0))
                objects.append(Primitive(f"mound_{i}_{j}", "sphere", (rad,), (cx, cy, -rad * 0.6), material="terrain"))
            elif r < 0.25:
                continue  # an empty lot: long sight lines
            else:
                hx, hy = float(rng.uniform(4.0, 8.0)), float(rng.uniform(4.0, 8.0))
                hz = float(rng.uniform(4.0, 22.0))
                mat = f"facade_{int(rng.integers(6))}"
                objects.append(
                    Primitive(
                        f"building_{i}_{j}", "box", (hx, hy, hz), (cx, cy, hz), _yaw(float(rng.uniform(-0.2, 0.2))), mat
                    )
                )
    sun = tuple(float(x) for x in rng.normal([0.4, 0.3, -1.0], 0.15))
    lights = [Light("directional", (0, 0, 100), sun, color=(1.0, 0.96, 0.88), intensity=0.9)]
    free = ((-half_town, -half_town, 1.5), (half_town, half_town, 30.0))
    return Scene(
        f"outdoor_basic_{seed:06d}",
        tuple(objects),
        tuple(materials),
        tuple(lights),
        free,
        sky_color=(0.55, 0.7, 0.92),
        ambient=0.4,
        family="outdoor-basic",
        seed=seed,
    )


def make_scene(family: str, seed: int, clutter: float = 1.0) -> Scene:
    """``clutter`` scales the small objects of the ``indoor`` and ``outdoor`` worlds (1 = lived-in)."""
    if family not in FAMILIES:
        raise InputError(f"scene preset {family!r} is unknown; expected one of {', '.join(FAMILIES)}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if family == "indoor":
        return rooms.indoor(int(seed), clutter)
    if family == "outdoor":
        return streets.outdoor(int(seed), clutter)
    return {"indoor-basic": indoor_basic, "outdoor-basic": outdoor_basic}[family](int(seed))
