"""Streets (the ``outdoor`` family): a straight street 160-220 m long between two rows of buildings, with
a cross street, asphalt road, kerbs, pavements, parked cars, street lamps, signs, benches, trees, bushes
and uneven grass at the ends, under sun and sky.

Cross-sections follow the UK *Manual for Streets* (DfT, 2007): lanes 2.75-3.25 m (two-way carriageway
5.5-7.3 m), kerbs 100-150 mm high, footways 2.0-4.0 m. The camera's free space is the street's box above
the road; the clearance check keeps it off every part (buildings, cars, tree crowns, lamp arms).
"""

from __future__ import annotations

import numpy as np

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes.assets import Palette, place, street
from visynth.scenes.description import Light, Primitive, Scene
from visynth.scenes.lighting import blackbody_rgb


def outdoor(seed: int, clutter: float = 1.0) -> Scene:
    if not (np.isfinite(clutter) and 0.0 <= clutter <= 5.0):
        raise InputError(f"clutter must be 0-5 (1 = a usual street), got {clutter!r}")
    rng = stream(seed, "scene", "streets")
    pal = Palette(rng, {"brick": 3, "render": 3, "car_paint": 3, "car_paint_colour": 2})
    L = float(rng.uniform(160.0, 220.0))
    road_hw = float(rng.uniform(2.75, 3.6))  # half the carriageway
    kerb_h = float(rng.uniform(0.10, 0.15))
    walk = float(rng.uniform(2.0, 4.0))
    edge = road_hw + walk  # building line
    objs: list[Primitive] = []
    asphalt, paving, kerb, grass = pal.pick("asphalt"), pal.pick("paving"), pal.pick("concrete"), pal.pick("grass")
    objs.append(Primitive("road", "box", (L / 2 + 40, road_hw, 0.05), (0, 0, -0.05), material=asphalt))
    for side, sy in (("north", 1), ("south", -1)):
        objs.append(
            Primitive(
                f"kerb_{side}",
                "box",
                (L / 2, 0.075, kerb_h / 2 + 0.05),
                (0, sy * (road_hw + 0.075), kerb_h / 2 - 0.05),
                material=kerb,
            )
        )
        objs.append(
            Primitive(
                f"pavement_{side}",
                "box",
                (L / 2, walk / 2 - 0.075, kerb_h / 2 + 0.05),
                (0, sy * (road_hw + 0.15 + walk / 2 - 0.075), kerb_h / 2 - 0.05),
                material=paving,
            )
        )
    objs.append(Primitive("ground", "box", (L / 2 + 80, 120.0, 0.5), (0, 0, -0.56), material=grass))
    # Uneven terrain beyond both ends of the street: grassy mounds.
    for k in range(int(rng.integers(6, 12))):
        end = float(rng.choice([-1, 1]))
        rad = float(rng.uniform(3.0, 10.0))
        objs.append(
            Primitive(
                f"mound_{k}",
                "sphere",
                (rad,),
                (
                    end * float(rng.uniform(L / 2 + 8, L / 2 + 60)),
                    float(rng.uniform(-40, 40)),
                    -rad * float(rng.uniform(0.6, 0.85)),
                ),
                material=grass,
            )
        )
    count = 0

    def put(asset, pos, yaw):
        nonlocal count
        count += 1
        objs.extend(place(asset, f"{asset.kind}_{count}", pos, yaw))

    # Rows of buildings along both sides, a gap for the cross street.
    cross = float(rng.uniform(-0.2, 0.2)) * L
    cross_hw = float(rng.uniform(4.0, 6.0))
    for sy in (1, -1):
        x = -L / 2
        while x < L / 2 - 6:
            w = float(rng.uniform(8.0, 20.0))
            if x < cross + cross_hw + edge and x + w > cross - cross_hw - edge:
                x = cross + cross_hw + edge
                continue
            if x + w > L / 2:
                break
            put(street.building(rng, pal, w), (x + w / 2, sy * edge, 0.0), 0.0 if sy < 0 else np.pi)
            x += w + float(rng.uniform(0.0, 3.0))
    # Far buildings down the cross street, so sight lines end in facades 30-80 m away.
    for sy in (1, -1):
        for k in range(2):
            w = float(rng.uniform(10.0, 18.0))
            put(
                street.building(rng, pal, w),
                (cross, sy * (edge + 20.0 + 25.0 * k), 0.0),
                np.pi / 2 if sy > 0 else -np.pi / 2,
            )
    # Street furniture on the pavements; cars parked along the kerbs; trees in the footway.
    for sy in (1, -1):
        yaw_side = 0.0 if sy < 0 else np.pi
        kerb_y = sy * (road_hw + 0.5)
        x = -L / 2 + float(rng.uniform(5, 20))
        while x < L / 2 - 5:
            if abs(x - cross) > cross_hw + 3:
                put(street.street_lamp(rng, pal), (x, kerb_y, kerb_h), yaw_side + np.pi)
            x += float(rng.uniform(25.0, 35.0))
        for _ in range(int(rng.poisson(6 * clutter))):
            x = float(rng.uniform(-L / 2 + 5, L / 2 - 5))
            if abs(x - cross) < cross_hw + 2:
                continue
            kind = int(rng.integers(4))
            y_in = sy * (road_hw + 0.15 + float(rng.uniform(0.5, walk - 0.8)))
            if kind == 0:
                put(street.sign(rng, pal), (x, kerb_y, kerb_h), yaw_side)
            elif kind == 1:
                put(street.bench(rng, pal), (x, sy * (edge - 0.5), kerb_h), yaw_side)
            elif kind == 2:
                put(street.bush(rng, pal), (x, sy * (edge - 0.8), kerb_h), 0.0)
            else:
                put(street.tree(rng, pal), (x, y_in, kerb_h), 0.0)
        x = -L / 2 + float(rng.uniform(0, 10))
        while x < L / 2 - 5:
            c = street.car(rng, pal)
            if abs(x - cross) > cross_hw + c.half[0] and rng.random() < 0.6 * min(clutter, 1.5):
                put(c, (x, sy * (road_hw - c.half[1] - 0.2), 0.0), 0.0 if rng.random() < 0.8 else np.pi)
            x += 2 * c.half[0] + float(rng.uniform(1.0, 8.0))
    # Sun and sky: the sun 20-60 degrees high, 5000-6000 K; the sky fills the shadows.
    elev, azim = float(rng.uniform(np.radians(20), np.radians(60))), float(rng.uniform(-np.pi, np.pi))
    sun = (-np.cos(elev) * np.cos(azim), -np.cos(elev) * np.sin(azim), -np.sin(elev))
    lights = [
        Light(
            "directional",
            (0, 0, 100),
            sun,
            blackbody_rgb(float(rng.uniform(5000, 6000))),
            intensity=float(rng.uniform(0.7, 0.9)),
        )
    ]
    # The camera moves above the road and its kerbs, between 1.5 m and just above the lowest roofs.
    free = ((-L / 2 + 5, -road_hw - walk / 2, 1.5), (L / 2 - 5, road_hw + walk / 2, 25.0))
    sky = tuple(float(x) for x in np.clip(np.array([0.45, 0.6, 0.85]) + rng.normal(0, 0.04, 3), 0, 1))
    return Scene(
        f"outdoor_{seed:06d}",
        tuple(objs),
        tuple(pal.materials),
        tuple(lights),
        free,
        sky_color=sky,
        ambient=float(rng.uniform(0.42, 0.5)),
        family="outdoor",
        seed=seed,
    )
