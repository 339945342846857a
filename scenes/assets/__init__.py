"""The asset library: one seeded, parameterised factory per kind of object, each built from solid parts.

An ``Asset`` is one object in its own frame: the origin on the floor at the centre of its footprint, +y
its front (a wardrobe's doors, a sofa's seat), +z up. Its parts are ``Primitive`` solids (boxes, cylinders,
spheres), so the clearance check has exact distances and both renderers draw the same triangles.
``place`` puts an asset into a world: each part becomes a scene object named ``"<asset>.<part>"``, so
instance ids are per part (a chair's legs, seat and back each have their own), and the whole is the name
before the dot (``scenes.assets.whole``) — ids per whole are ``{whole(name) for each object}``.

Sizes follow real furniture and street dimensions; each factory names its source. ``Palette`` hands out
the scene's materials (scenes.materials) a few variants per class, so a room has one or two woods, not
forty, and textures stay few.

Factories: ``furniture`` (tables, chairs, sofas, beds, bookcases filled with books, cabinets with
drawers, desks with monitors and keyboards, kitchen counters), ``fixtures`` (doors with frames, windows
with frames, radiators, lamps, rugs, curtains, picture frames), ``small`` (plants, cups, bottles, boxes,
bins, book stacks), ``street`` (buildings with window grids, doors, balconies and roof edges; poles,
signs, benches, cars, trees, bushes).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.scenes.description import Material, Primitive
from visynth.scenes.materials import draw_material


def whole(object_name: str) -> str:
    """The asset an object belongs to: ``"chair_3.leg_0"`` -> ``"chair_3"``; a name without a dot is its own."""
    return object_name.split(".", 1)[0]


def category(name: str) -> str:
    """What kind of thing a scene object or a material is, from its name: the kind without the number the world
    gave it (``"chair_3.leg_0"`` -> ``"chair"``, ``"wood_floor_0"`` -> ``"wood_floor"``); the room's walls
    (``"wall_south"``, ``"wall_shared_a"``) are all ``"wall"``."""
    base = whole(name)
    kind = re.sub(r"_\d+$", "", base)
    return "wall" if kind == base and kind.startswith("wall_") else kind


@dataclass(frozen=True)
class InstanceGroups:
    """A scene's instance ids grouped two ways, each as an index per id (id 0, the background, is index 0):
    ``kind_of`` into ``kinds`` (an object's category and its material's class, as "sofa: fabric_colour";
    ``category``), and ``object_of``, the whole object a part belongs to (``whole``). The error budget and the
    tracks' lifetimes are reported by these kinds (scripts/error_budget.py, scripts/track_life.py)."""

    kinds: list[str]
    kind_of: np.ndarray
    object_of: np.ndarray

    @classmethod
    def of(cls, scene) -> "InstanceGroups":
        labels = ["background"] + [f"{category(o.name)}: {category(o.material)}" for o in scene.objects]
        kinds, kind_of = np.unique(labels, return_inverse=True)
        object_of = np.unique(["", *(whole(o.name) for o in scene.objects)], return_inverse=True)[1]
        return cls([str(k) for k in kinds], kind_of, object_of)


@dataclass(frozen=True)
class Surface:
    """A horizontal surface small objects may stand on: its centre (asset frame) and half-extents."""

    centre: tuple[float, float, float]
    half: tuple[float, float]


@dataclass(frozen=True)
class Asset:
    kind: str
    parts: tuple[Primitive, ...]  # asset frame, names without the asset prefix
    half: tuple[float, float, float]  # footprint half-extents x, y and the full height z
    surfaces: tuple[Surface, ...] = ()

    @property
    def footprint(self) -> tuple[float, float]:
        return self.half[0], self.half[1]


class Palette:
    """The scene's materials: ``pick(cls)`` gives one of at most ``variants`` materials of a library class."""

    def __init__(self, rng: np.random.Generator, variants: dict[str, int] | None = None, resolution: int = 256):
        self.rng, self.resolution = rng, resolution
        self.variants = variants or {}
        self.by_class: dict[str, list[str]] = {}
        self.materials: list[Material] = []

    def pick(self, cls: str) -> str:
        have = self.by_class.setdefault(cls, [])
        if len(have) < self.variants.get(cls, 2):
            name = f"{cls}_{len(have)}"
            self.materials.append(draw_material(self.rng, name, cls, self.resolution))
            have.append(name)
            return name
        return have[int(self.rng.integers(len(have)))]

    def add(self, material: Material) -> str:
        self.materials.append(material)
        return material.name


def yaw_quat(angle: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a turn by ``angle`` about z."""
    return (0.0, 0.0, float(np.sin(angle / 2)), float(np.cos(angle / 2)))


_AXIS = {
    "z": (0.0, 0.0, 0.0, 1.0),
    "x": tuple(Rotation.from_euler("y", np.pi / 2).as_quat()),
    "y": tuple(Rotation.from_euler("x", np.pi / 2).as_quat()),
}


@dataclass
class Builder:
    """Collects an asset's parts in its own frame: ``box(name, centre, half, material)`` and friends."""

    parts: list[Primitive] = field(default_factory=list)

    def box(self, name: str, centre, half, material: str, yaw: float = 0.0) -> None:
        self.parts.append(Primitive(name, "box", tuple(half), tuple(centre), yaw_quat(yaw), material))

    def cylinder(self, name: str, centre, radius: float, half_height: float, material: str, axis: str = "z") -> None:
        self.parts.append(Primitive(name, "cylinder", (radius, half_height), tuple(centre), _AXIS[axis], material))

    def sphere(self, name: str, centre, radius: float, material: str) -> None:
        self.parts.append(Primitive(name, "sphere", (radius,), tuple(centre), material=material))


def place(asset: Asset, name: str, position, yaw: float = 0.0) -> list[Primitive]:
    """The asset's parts as world objects ``"<name>.<part>"``, its origin at ``position``, turned by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    pos = np.array([p.position for p in asset.parts])
    world = np.stack([c * pos[:, 0] - s * pos[:, 1], s * pos[:, 0] + c * pos[:, 1], pos[:, 2]], axis=1)
    world += np.asarray(position, dtype=np.float64)
    # yaw (0, 0, sz, cz) times each part's q = (x, y, z, w): the Hamilton product, written out.
    sz, cz = np.sin(yaw / 2), np.cos(yaw / 2)
    q = np.array([p.orientation for p in asset.parts])
    x, y, z, w = q.T
    quats = np.stack([cz * x - sz * y, cz * y + sz * x, cz * z + sz * w, cz * w - sz * z], axis=1)
    return [
        Primitive(
            f"{name}.{part.name}", part.shape, part.size, tuple(map(float, p)), tuple(map(float, qq)), part.material
        )
        for part, p, qq in zip(asset.parts, world, quats)
    ]


def surfaces_world(asset: Asset, position, yaw: float) -> list[tuple[np.ndarray, tuple[float, float], float]]:
    """Each surface as (world centre, half-extents, yaw)."""
    R = Rotation.from_euler("z", yaw)
    return [(R.apply(np.asarray(s.centre)) + np.asarray(position, float), s.half, yaw) for s in asset.surfaces]
