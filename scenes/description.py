"""The renderer-agnostic description of a world: one Scene is the truth, back-ends only translate it.

Units are metres, the world frame is z up (docs/design.md §3), colours are linear RGB in [0, 1], orientations
are quaternions (x, y, z, w). Every dataclass validates itself and round-trips through plain dicts
(``to_dict`` / ``from_dict``), hence YAML and JSON (``scenes.io``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from visynth.base.errors import InputError

SHAPES = ("box", "sphere", "cylinder")
TEXTURES = (
    "flat",
    "checker",
    "noise",
    "bricks",
    "stripes",
    "speckle",  # pattern kinds
    "wood",
    "plaster",
    "fabric",
    "leather",
    "carpet",
    "tiles",
    "marble",
    "concrete",
    "brick",  # materials
    "metal",
    "glass",
    "asphalt",
    "grass",
    "bark",
    "foliage",
    "kilim",
    "print",
    "collage",
    "wallpaper",
)
LIGHTS = ("directional", "point", "area")


def _vec(value: Any, n: int, what: str) -> tuple[float, ...]:
    if (
        isinstance(value, (tuple, list))
        and len(value) == n
        and all(type(x) is float and math.isfinite(x) for x in value)
    ):
        return tuple(value)  # the common case, without numpy (scenes hold thousands of parts)
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be {n} numbers, got {value!r}") from None
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be {n} finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


def _colour(value: Any, what: str) -> tuple[float, float, float]:
    c = _vec(value, 3, what)
    if min(c) < 0.0 or max(c) > 1.0:
        raise InputError(f"{what} must be an RGB colour with components in [0, 1], got {value!r}")
    return c  # type: ignore[return-value]


def _unit_quat(value: Any, what: str) -> tuple[float, float, float, float]:
    q = np.asarray(_vec(value, 4, what))
    n = math.sqrt(float(q @ q))
    if n < 1e-9:
        raise InputError(f"{what} must be a non-zero quaternion (x, y, z, w), got {value!r}")
    q = q if abs(n - 1.0) < 1e-12 else q / n  # normalise once, so a round trip is exact
    return tuple(float(x) for x in q)  # type: ignore[return-value]


@dataclass(frozen=True)
class Texture:
    """A procedural texture, drawn into an image by ``scenes.textures.draw`` for every renderer.

    ``period_m`` is the world size of one texture tile (the image repeats every ``period_m`` metres).
    """

    kind: str = "flat"
    color_a: tuple[float, float, float] = (0.7, 0.7, 0.7)
    color_b: tuple[float, float, float] = (0.3, 0.3, 0.3)
    period_m: float = 1.0
    seed: int = 0
    resolution: int = 256

    def __post_init__(self) -> None:
        if self.kind not in TEXTURES:
            raise InputError(f"texture kind {self.kind!r} is unknown; expected one of {', '.join(TEXTURES)}")
        object.__setattr__(self, "color_a", _colour(self.color_a, "texture color_a"))
        object.__setattr__(self, "color_b", _colour(self.color_b, "texture color_b"))
        if not np.isfinite(self.period_m) or self.period_m <= 0:
            raise InputError(f"texture period_m must be positive metres, got {self.period_m!r}")
        if int(self.resolution) < 8 or int(self.resolution) > 4096:
            raise InputError(f"texture resolution must be 8..4096 pixels, got {self.resolution!r}")
        object.__setattr__(self, "period_m", float(self.period_m))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "resolution", int(self.resolution))


@dataclass(frozen=True)
class Material:
    name: str
    texture: Texture = field(default_factory=Texture)
    roughness: float = 0.6
    specular: float = 0.2
    bump_m: float = 0.0  # relief of the texture's height field (scenes.textures.height), metres; Cycles bump
    emission: float = 0.0  # self-lit surfaces (lamp shades, window panes): radiance = emission x albedo

    def __post_init__(self) -> None:
        if not self.name:
            raise InputError("a material needs a name")
        for what in ("roughness", "specular"):
            v = getattr(self, what)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"material {self.name!r}: {what} must be in [0, 1], got {v!r}")
        if not (np.isfinite(self.bump_m) and 0.0 <= self.bump_m <= 0.05):
            raise InputError(f"material {self.name!r}: bump_m must be 0-0.05 m of relief, got {self.bump_m!r}")
        if not (np.isfinite(self.emission) and 0.0 <= self.emission <= 100.0):
            raise InputError(f"material {self.name!r}: emission must be 0-100, got {self.emission!r}")


@dataclass(frozen=True)
class Primitive:
    """An analytic solid. ``size``: half-extents (box), (radius,) (sphere), (radius, half-height) (cylinder)."""

    name: str
    shape: str
    size: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    material: str = "default"

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise InputError(
                f"object {self.name!r}: shape {self.shape!r} is unknown; expected one of {', '.join(SHAPES)}"
            )
        n = {"box": 3, "sphere": 1, "cylinder": 2}[self.shape]
        size = _vec(self.size, n, f"object {self.name!r} size ({self.shape})")
        if min(size) <= 0:
            raise InputError(f"object {self.name!r}: sizes must be positive, got {self.size!r}")
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "position", _vec(self.position, 3, f"object {self.name!r} position"))
        object.__setattr__(self, "orientation", _unit_quat(self.orientation, f"object {self.name!r} orientation"))


@dataclass(frozen=True)
class TriangleMesh:
    """A triangle mesh in its own frame, placed by position/orientation. Vertices (V,3) metres, faces (F,3)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    material: str = "default"
    source: str = ""  # the file it came from, if any (provenance only)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise InputError(f"mesh {self.name!r}: vertices must be a finite (V>=3, 3) array, got shape {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) < 1 or not np.issubdtype(f.dtype, np.integer):
            raise InputError(f"mesh {self.name!r}: faces must be an integer (F>=1, 3) array, got shape {f.shape}")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError(f"mesh {self.name!r}: a face refers to a vertex that does not exist")
        v.setflags(write=False)
        f = f.astype(np.int64)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "position", _vec(self.position, 3, f"mesh {self.name!r} position"))
        object.__setattr__(self, "orientation", _unit_quat(self.orientation, f"mesh {self.name!r} orientation"))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, TriangleMesh):
            return NotImplemented
        return (
            (self.name, self.position, self.orientation, self.material, self.source)
            == (other.name, other.position, other.orientation, other.material, other.source)
            and np.array_equal(self.vertices, other.vertices)
            and np.array_equal(self.faces, other.faces)
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Light:
    """A light. ``intensity``: the irradiance (x pi) it gives a white surface facing it, as MuJoCo shows it:
    a directional light everywhere; a point or area light at ``falloff_m`` metres, falling off with the
    inverse square beyond (``falloff_m`` = 0: no falloff in MuJoCo; Blender matches it at the median
    distance to the scene's surfaces). An area light is a rectangle ``size`` (w, h) metres facing
    ``direction`` (a ceiling panel, a lamp shade's opening): Cycles samples its area, MuJoCo a spot there."""

    kind: str
    position: tuple[float, float, float] = (0.0, 0.0, 3.0)
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    cast_shadows: bool = True
    falloff_m: float = 0.0
    size: tuple[float, float] = (0.5, 0.5)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.falloff_m) and self.falloff_m >= 0):
            raise InputError(f"light falloff_m must be non-negative metres, got {self.falloff_m!r}")
        size = _vec(self.size, 2, "light size")
        if min(size) <= 0:
            raise InputError(f"light size must be positive metres, got {self.size!r}")
        object.__setattr__(self, "size", size)
        if self.kind not in LIGHTS:
            raise InputError(f"light kind {self.kind!r} is unknown; expected one of {', '.join(LIGHTS)}")
        object.__setattr__(self, "position", _vec(self.position, 3, "light position"))
        d = np.asarray(_vec(self.direction, 3, "light direction"))
        if np.linalg.norm(d) < 1e-9:
            raise InputError("light direction must be non-zero")
        n = np.linalg.norm(d)
        d = d if abs(n - 1.0) < 1e-12 else d / n  # normalise once, so a round trip is exact
        object.__setattr__(self, "direction", tuple(float(x) for x in d))
        object.__setattr__(self, "color", _colour(self.color, "light color"))
        if not np.isfinite(self.intensity) or self.intensity < 0:
            raise InputError(f"light intensity must be non-negative, got {self.intensity!r}")


@dataclass(frozen=True)
class Scene:
    """A whole world. ``free_space`` is the axis-aligned box (min, max) where cameras may move."""

    name: str
    objects: tuple[Primitive | TriangleMesh, ...]
    materials: tuple[Material, ...]
    lights: tuple[Light, ...]
    free_space: tuple[tuple[float, float, float], tuple[float, float, float]]
    sky_color: tuple[float, float, float] = (0.6, 0.75, 0.95)
    ambient: float = 0.3
    family: str = "custom"
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "materials", tuple(self.materials))
        object.__setattr__(self, "lights", tuple(self.lights))
        if not self.objects:
            raise InputError(f"scene {self.name!r} has no objects")
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise InputError(f"scene {self.name!r}: object names must be unique, repeated: {', '.join(dup[:5])}")
        mats = {m.name for m in self.materials}
        for o in self.objects:
            if o.material not in mats:
                raise InputError(f"scene {self.name!r}: object {o.name!r} uses undefined material {o.material!r}")
        lo = _vec(self.free_space[0], 3, "free_space min")
        hi = _vec(self.free_space[1], 3, "free_space max")
        if any(a >= b for a, b in zip(lo, hi)):
            raise InputError(f"scene {self.name!r}: free_space min {lo} must be below max {hi} on every axis")
        object.__setattr__(self, "free_space", (lo, hi))
        object.__setattr__(self, "sky_color", _colour(self.sky_color, "sky_color"))

    def material(self, name: str) -> Material:
        for m in self.materials:
            if m.name == name:
                return m
        raise KeyError(name)

    def instance_id(self, object_name: str) -> int:
        """Instance ids are 1-based object indices; 0 means background (sky / nothing)."""
        return [o.name for o in self.objects].index(object_name) + 1
