"""Furnished rooms (the ``indoor`` family): real room types and sizes, L-shapes, a second room through a
doorway, furniture against the walls and in groups with clearances, small objects on surfaces, and
ceiling lamps plus window light.

Room sizes (clear floor, metres; Neufert *Architects' Data*, dwellings; NYUv2's rooms): bedroom 3.0-4.5 x
3.0-4.5, office 3.0-6.0 x 3.0-5.0, kitchen 2.5-4.0 x 3.0-5.0, living room 4.0-7.0 x 3.5-6.0, corridor
1.6-2.2 x 5.0-9.0; ceilings 2.4-3.0 m. ``clutter`` scales the number of small objects on surfaces and
on the floor (1 = a lived-in room, 0 = none, 3 = very cluttered).

Layout, in the room's frame (x along the width W, y along the depth D, the floor at z = 0): the walls are
segments with an inward normal and two bands of free stretches (on the floor; hung above 1 m). Doors and
windows reserve their stretch of wall first; the room type's main piece goes on a wall, then a table with
chairs stands in the middle of a room over 9 m², then the rest of the program is packed along the walls
(back to the wall, 5-30 cm apart), groups form (a chair at the desk, nightstands, a coffee table on a rug),
pictures, pinboards and shelves hang above what is low enough, and the centre of the room stays clear for
the camera (``free_space`` keeps 0.3-1.0 m from the walls; the clearance check sees every part).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes.assets import Asset, Palette, fixtures, furniture, place, small, surfaces_world
from visynth.scenes.description import Light, Material, Primitive, Scene, Texture
from visynth.scenes.lighting import blackbody_rgb

WALL_T = 0.12


@dataclass(frozen=True)
class RoomType:
    name: str
    width: tuple[float, float]
    depth: tuple[float, float]
    floor: tuple[str, ...]
    furniture: tuple[str, ...]  # what stands along the walls, drawn in turn (repeats allowed)


ROOM_TYPES = {
    "bedroom": RoomType(
        "bedroom",
        (3.0, 4.5),
        (3.0, 4.5),
        ("wood_floor", "carpet"),
        (
            "bed",
            "cabinet",
            "bookcase",
            "cabinet",
            "desk",
            "plant",
            "floor_lamp",
            "armchair",
            "side_table",
            "chair",
            "bin",
        ),
    ),
    "office": RoomType(
        "office",
        (3.0, 6.0),
        (3.0, 5.0),
        ("carpet", "wood_floor", "tiles"),
        (
            "desk",
            "bookcase",
            "cabinet",
            "desk",
            "bookcase",
            "plant",
            "side_table",
            "armchair",
            "cabinet",
            "chair",
            "bin",
        ),
    ),
    "kitchen": RoomType(
        "kitchen",
        (2.5, 4.0),
        (3.0, 5.0),
        ("tiles", "wood_floor"),
        ("kitchen_counter", "cabinet", "plant", "bin", "breakfast_bar", "side_table"),
    ),
    "living_room": RoomType(
        "living_room",
        (4.0, 7.0),
        (3.5, 6.0),
        ("wood_floor", "carpet"),
        (
            "sofa",
            "bookcase",
            "cabinet",
            "floor_lamp",
            "bookcase",
            "plant",
            "cabinet",
            "armchair",
            "side_table",
            "armchair",
            "chair",
        ),
    ),
    "corridor": RoomType(
        "corridor",
        (1.6, 2.2),
        (5.0, 9.0),
        ("tiles", "wood_floor"),
        ("cabinet", "plant", "bookcase", "side_table", "stool", "chair"),
    ),
}


def _factory(kind: str, rng, pal: Palette, room_len: float) -> Asset:
    if kind == "kitchen_counter":  # as long as the longest free stretch allows, 1.2-3.6 m
        return furniture.kitchen_counter(rng, pal, float(np.clip(room_len - 0.2, 1.2, rng.uniform(1.8, 3.6))))
    if kind == "plant":
        return small.plant(rng, pal, large=True)
    if kind == "bin":
        return small.bin_(rng, pal)
    if kind == "floor_lamp":
        return fixtures.floor_lamp(rng, pal)
    return getattr(furniture, kind)(rng, pal)


@dataclass
class Wall:
    """A stretch of wall: from ``a`` to ``b`` (2-D, the room inside on the left), free intervals along it:
    ``free`` for things standing on the floor, ``free_high`` for things hung above 1 m (pictures, shelves),
    so a picture can hang above a sofa or a chest of drawers but not where a door, a window or a bookcase is."""

    a: np.ndarray
    b: np.ndarray
    free: list[tuple[float, float]]
    exterior: bool
    free_high: list[tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        if self.free_high is None:
            self.free_high = list(self.free)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.b - self.a))

    @property
    def yaw(self) -> float:
        """Yaw of an asset whose +y faces into the room (the left normal of a -> b)."""
        d = (self.b - self.a) / self.length
        return float(np.arctan2(d[1], d[0]))

    def point(self, s: float, out: float) -> np.ndarray:
        d = (self.b - self.a) / self.length
        n = np.array([-d[1], d[0]])
        return self.a + s * d + out * n

    @staticmethod
    def _cut(free: list[tuple[float, float]], lo: float, hi: float) -> list[tuple[float, float]]:
        out = []
        for a, b in free:
            if hi <= a or lo >= b:
                out.append((a, b))
                continue
            if lo > a:
                out.append((a, lo))
            if hi < b:
                out.append((hi, b))
        return [(a, b) for a, b in out if b - a > 0.05]

    def reserve(self, lo: float, hi: float, low: bool = True, high: bool = True) -> None:
        """Take [lo, hi] out of the floor band (``low``) and / or the band above 1 m (``high``)."""
        if low:
            self.free = self._cut(self.free, lo, hi)
        if high:
            self.free_high = self._cut(self.free_high, lo, hi)

    def fit(self, rng, width: float, gap: float = 0.05, high: bool = False) -> float | None:
        """A random spot (centre along the wall) where ``width`` fits in a free interval, or None."""
        fits = [(a, b) for a, b in (self.free_high if high else self.free) if b - a >= width + 2 * gap]
        if not fits:
            return None
        a, b = fits[int(rng.integers(len(fits)))]
        return float(rng.uniform(a + gap + width / 2, b - gap - width / 2))


def _bottom(asset: Asset) -> float:
    """The lowest point of a wall-hung asset made of boxes (a picture's frame, a shelf's brackets, a sill)."""
    return min(p.position[2] - p.size[2] for p in asset.parts)


def _hang(room: "_Room", rng, w, a: Asset, clearance: float) -> None:
    """Hang wall asset ``a`` on a free stretch of wall ``w`` above 1 m, if one holds it and nothing standing there
    comes within ``clearance`` of its lowest point; it then keeps 0.1 m of wall to either side."""
    s = w.fit(rng, 2 * a.half[0], high=True)
    if s is None:
        return
    p = w.point(s, a.half[1])
    if room.overlaps(p - a.half[0], p + a.half[0], above=_bottom(a) - clearance):  # something tall stands there
        return
    w.reserve(s - a.half[0] - 0.1, s + a.half[0] + 0.1, low=False)
    room.add(a, w.point(s, 0.0), w.yaw, footprint=False)


def _extent(asset: Asset, yaw: float) -> np.ndarray:
    """Half-extents (x, y) of the asset's footprint turned by ``yaw``, in the room's axes."""
    c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
    return np.array([asset.half[0] * c + asset.half[1] * s, asset.half[0] * s + asset.half[1] * c])


class _Room:
    def __init__(self, rng, pal: Palette):
        self.rng, self.pal = rng, pal
        self.objects: list[Primitive] = []
        # (lo, hi, top): 2-D boxes of placed things and how high they reach
        self.footprints: list[tuple[np.ndarray, np.ndarray, float]] = []
        self.surfaces: list[tuple[np.ndarray, tuple[float, float], float]] = []
        self.count = 0

    def name(self, kind: str) -> str:
        self.count += 1
        return f"{kind}_{self.count}"

    def add(
        self,
        asset: Asset,
        pos2: np.ndarray,
        yaw: float,
        z: float = 0.0,
        name: str | None = None,
        footprint: bool = True,
    ) -> None:
        pos = np.array([pos2[0], pos2[1], z])
        self.objects += place(asset, name or self.name(asset.kind), pos, yaw)
        if footprint:
            ext = _extent(asset, yaw)
            self.footprints.append((pos2 - ext, pos2 + ext, z + asset.half[2]))
        self.surfaces += surfaces_world(asset, pos, yaw)

    def overlaps(self, lo: np.ndarray, hi: np.ndarray, above: float = 0.0) -> bool:
        """Whether the 2-D box [lo, hi] meets the footprint of anything reaching higher than ``above``."""
        return any(np.all(lo < high) and np.all(hi > low) and top > above for low, high, top in self.footprints)


def _small_on_surfaces(room: _Room, clutter: float) -> None:
    rng = room.rng
    for centre, half, yaw in list(room.surfaces):
        area = 4 * half[0] * half[1]
        n = int(rng.poisson(clutter * min(14.0 * area, 10.0)))
        taken: list[tuple[np.ndarray, float]] = []
        R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        for _ in range(n):
            factory = small.SURFACE_OBJECTS[int(rng.integers(len(small.SURFACE_OBJECTS)))]
            a = factory(rng, room.pal)
            r = float(np.hypot(a.half[0], a.half[1]))
            if r > min(half) * 1.2:
                continue
            for _try in range(6):
                local = rng.uniform(-1, 1, 2) * np.maximum(np.asarray(half) - r, 0.0)
                p = centre[:2] + R @ local
                if all(np.linalg.norm(p - q) > r + rq + 0.01 for q, rq in taken):
                    taken.append((p, r))
                    room.add(a, p, float(yaw + rng.uniform(-np.pi, np.pi)), z=float(centre[2]) + 1e-4, footprint=False)
                    break


def _middle_group(room: _Room, W: float, D: float) -> None:
    """A table with chairs in the middle of the room (a dining table, a meeting or work table, a small table by
    the bed), off-centre so the camera passes it; placed right after the room's main piece, so it finds room."""
    rng, pal = room.rng, room.pal
    t = furniture.table(rng, pal)
    for _try in range(8):
        centre = np.array([rng.uniform(-0.25, 0.25) * W, rng.uniform(-0.25, 0.25) * D])
        lo, hi = centre - t.half[:2] - 0.55, centre + t.half[:2] + 0.55
        if not room.overlaps(lo, hi) and np.all(hi - lo < [W - 1.8, D - 1.8]):
            break
    else:
        return
    room.add(t, centre, 0.0)
    room.footprints.append((lo, hi, 0.9))  # the chairs' room: wall furniture keeps clear
    hx, hy = t.half[0], t.half[1]
    n_side = max(1, int(2 * hx / 0.6))
    for k in range(n_side):
        x = centre[0] - hx + (k + 0.5) * 2 * hx / n_side
        for sy, yaw in ((1, np.pi), (-1, 0.0)):
            if rng.random() < 0.85:
                ch = furniture.chair(rng, pal)
                room.add(ch, np.array([x, centre[1] + sy * (hy + 0.12)]), yaw + np.pi, footprint=False)


def _walls(W: float, D: float) -> list[Wall]:
    c = np.array([[-W / 2, -D / 2], [W / 2, -D / 2], [W / 2, D / 2], [-W / 2, D / 2]])
    return [Wall(c[i], c[(i + 1) % 4], [(0.0, float(np.linalg.norm(c[(i + 1) % 4] - c[i])))], True) for i in range(4)]


def indoor(seed: int, clutter: float = 1.0, room_type: str | None = None) -> Scene:
    if not (np.isfinite(clutter) and 0.0 <= clutter <= 5.0):
        raise InputError(f"clutter must be 0-5 (1 = a lived-in room), got {clutter!r}")
    rng = stream(seed, "scene", "rooms")
    kinds = list(ROOM_TYPES)
    if room_type is None:
        rtype = ROOM_TYPES[kinds[int(rng.choice(len(kinds), p=[0.22, 0.22, 0.18, 0.28, 0.10]))]]
    elif room_type in ROOM_TYPES:
        rtype = ROOM_TYPES[room_type]
    else:
        raise InputError(f"room type {room_type!r} is unknown; expected one of {', '.join(kinds)}")
    W, D = float(rng.uniform(*rtype.width)), float(rng.uniform(*rtype.depth))
    H = float(rng.uniform(2.4, 3.0))
    pal = Palette(rng, {"book": 3, "book_colour": 4, "wood": 2, "fabric_colour": 2})
    room = _Room(rng, pal)
    floor_mat = pal.pick(str(rng.choice(rtype.floor)))
    # Painted plaster, a tinted paint, or (in half the rooms but kitchens) a printed wallpaper.
    second = "wallpaper" if rtype.name != "kitchen" and rng.random() < 0.5 else "paint_tinted"
    wall_mats = [pal.pick("plaster"), pal.pick(second if rng.random() < 0.75 else "plaster")]
    ceiling_mat = pal.pick("plaster")
    objs = room.objects
    walls = _walls(W, D)

    # A second room through a doorway on the +x wall, or an L-shape: the +x/+y corner filled solid.
    shape = "rect"
    extra_x = 0.0
    r = rng.random()
    if rtype.name != "corridor" and r < 0.45:
        shape = "two_rooms"
        extra_x = float(rng.uniform(2.5, 4.0))
    elif rtype.name != "corridor" and r < 0.75:
        shape = "L"
    total_hx = (W + extra_x) / 2
    cx_all = extra_x / 2
    objs.append(
        Primitive("floor", "box", (total_hx + WALL_T, D / 2 + WALL_T, 0.05), (cx_all, 0, -0.05), material=floor_mat)
    )
    objs.append(
        Primitive(
            "ceiling", "box", (total_hx + WALL_T, D / 2 + WALL_T, 0.05), (cx_all, 0, H + 0.05), material=ceiling_mat
        )
    )
    wall_of = [wall_mats[int(rng.integers(2))] for _ in range(4)]
    if rng.random() < 0.4:  # a feature wall of exposed brick (lofts, offices, kitchens)
        wall_of[int(rng.integers(4))] = pal.pick("brick")
    x_far = W / 2 + extra_x
    objs.append(
        Primitive(
            "wall_south",
            "box",
            (total_hx + WALL_T, WALL_T / 2, H / 2),
            (cx_all, -D / 2 - WALL_T / 2, H / 2),
            material=wall_of[0],
        )
    )
    objs.append(
        Primitive(
            "wall_north",
            "box",
            (total_hx + WALL_T, WALL_T / 2, H / 2),
            (cx_all, D / 2 + WALL_T / 2, H / 2),
            material=wall_of[2],
        )
    )
    objs.append(
        Primitive("wall_west", "box", (WALL_T / 2, D / 2, H / 2), (-W / 2 - WALL_T / 2, 0, H / 2), material=wall_of[3])
    )
    objs.append(
        Primitive("wall_east", "box", (WALL_T / 2, D / 2, H / 2), (x_far + WALL_T / 2, 0, H / 2), material=wall_of[1])
    )
    if shape == "two_rooms":
        # The shared wall at x = W/2, with a doorway 0.9 x 2.05 m (DIN 18101 opening) at a random spot.
        y0 = float(rng.uniform(-D / 2 + 0.7, D / 2 - 0.7))
        dw, dh = 0.9, 2.05
        lo_len, hi_len = (y0 - dw / 2) - (-D / 2), D / 2 - (y0 + dw / 2)
        x = W / 2 + WALL_T / 2
        objs.append(
            Primitive(
                "wall_shared_a",
                "box",
                (WALL_T / 2, lo_len / 2, H / 2),
                (x, -D / 2 + lo_len / 2, H / 2),
                material=wall_of[1],
            )
        )
        objs.append(
            Primitive(
                "wall_shared_b",
                "box",
                (WALL_T / 2, hi_len / 2, H / 2),
                (x, D / 2 - hi_len / 2, H / 2),
                material=wall_of[1],
            )
        )
        objs.append(
            Primitive(
                "wall_shared_lintel",
                "box",
                (WALL_T / 2, dw / 2, (H - dh) / 2),
                (x, y0, (H + dh) / 2),
                material=wall_of[1],
            )
        )
        walls[1].reserve(y0 + D / 2 - dw / 2 - 0.1, y0 + D / 2 + dw / 2 + 0.1)
        # Furnish the room beyond a little: things along its far wall, seen through the doorway.
        beyond = Wall(np.array([x_far, -D / 2]), np.array([x_far, D / 2]), [(0.0, D)], True)
        beyond.a, beyond.b = np.array([x_far, D / 2]), np.array([x_far, -D / 2])  # inside on the left (-x)
        for kind in ("bookcase", "cabinet", "sofa", "plant"):
            a = _factory(kind, rng, pal, D)
            s = beyond.fit(rng, 2 * a.half[0])
            if s is not None:
                beyond.reserve(s - a.half[0] - 0.05, s + a.half[0] + 0.05)
                room.add(a, beyond.point(s, a.half[1] + 0.02), beyond.yaw)
        room.footprints.clear()
    elif shape == "L":
        bx, by = float(rng.uniform(0.3, 0.42)) * W, float(rng.uniform(0.3, 0.42)) * D
        objs.append(
            Primitive(
                "wall_corner",
                "box",
                (bx / 2, by / 2, H / 2),
                (W / 2 - bx / 2, D / 2 - by / 2, H / 2),
                material=wall_of[1],
            )
        )
        walls[1].reserve(D - by - 0.02, D)
        walls[2].reserve(0.0, bx + 0.02)
        walls.append(Wall(np.array([W / 2, D / 2 - by]), np.array([W / 2 - bx, D / 2 - by]), [(0.0, bx)], False))
        walls.append(Wall(np.array([W / 2 - bx, D / 2 - by]), np.array([W / 2 - bx, D / 2]), [(0.0, by)], False))
        room.footprints.append((np.array([W / 2 - bx, D / 2 - by]), np.array([W / 2, D / 2]), np.inf))

    # Door, windows (with a radiator under and curtains beside), then furniture along the walls.
    outer = [w for w in walls if w.exterior and w.length > 2.0]
    door_wall = walls[int(rng.integers(len(walls)))]
    a = fixtures.door(rng, pal)
    s = door_wall.fit(rng, 2 * a.half[0])
    if s is not None:
        door_wall.reserve(s - a.half[0] - 0.15, s + a.half[0] + 0.15)
        p = door_wall.point(s, 0.0)
        room.add(a, p, door_wall.yaw)
        room.footprints.append((p - 0.6, p + 0.6, np.inf))  # the door's swing stays clear
    window_walls = [w for w in outer if w is not door_wall] or outer
    sun_dir = None
    for k in range(int(rng.integers(1, 3)) if rtype.name != "corridor" else 0):
        w = window_walls[int(rng.integers(len(window_walls)))]
        a = fixtures.window(rng, pal)
        s = w.fit(rng, 2 * a.half[0] + 0.5)
        if s is None:
            continue
        w.reserve(s - a.half[0] - 0.35, s + a.half[0] + 0.35)
        room.add(a, w.point(s, 0.0), w.yaw)
        if rng.random() < 0.7:
            r_ = fixtures.radiator(rng, pal)
            below_sill = _bottom(a) - 0.02
            if r_.half[0] < a.half[0] and r_.half[2] < below_sill:  # it fits under the sill
                room.add(r_, w.point(s, 0.0), w.yaw)
        if rng.random() < 0.6:
            top = float(min(H - 0.08, a.half[2] + 0.15))
            room.add(fixtures.curtain(rng, pal, 2 * a.half[0], top), w.point(s, 0.0), w.yaw)
        if sun_dir is None:  # the sun shines in through the first window, from outside and above
            inward = w.point(0.0, 1.0) - w.point(0.0, 0.0)
            elev = float(rng.uniform(0.35, 0.9))
            sun_dir = np.array([inward[0] * np.cos(elev), inward[1] * np.cos(elev), -np.sin(elev)])
    # The room's main piece (bed, desk, counter, sofa) first, the rest in a drawn order.
    order = [rtype.furniture[0], *(rtype.furniture[1:][i] for i in rng.permutation(len(rtype.furniture) - 1))]
    for i, kind in enumerate(order * 4):  # the program over and over, until the walls are full
        if i == 1 and W * D > 9 and rtype.name != "corridor":
            _middle_group(room, W, D)
        if i >= 3 * len(order) and rng.random() > 0.5:
            continue
        longest = max([b - a_ for w in walls for a_, b in w.free] + [0.0])
        a = _factory(kind, rng, pal, longest)
        cand = sorted(walls, key=lambda w: -max([b - a_ for a_, b in w.free] + [0]))
        placed = False
        for w in cand:
            ext = _extent(a, w.yaw)
            for _try in range(6):  # a few spots: the ends of a stretch meet the furniture on the next wall
                s = w.fit(rng, 2 * a.half[0])
                p = None if s is None else w.point(s, a.half[1] + 0.02)
                if p is None or not room.overlaps(p - ext + 0.02, p + ext - 0.02):
                    break
            if p is None or room.overlaps(p - ext + 0.02, p + ext - 0.02):
                continue
            gap_lo, gap_hi = float(rng.uniform(0.03, 0.2)), float(rng.uniform(0.03, 0.2))
            w.reserve(s - a.half[0] - gap_lo, s + a.half[0] + gap_hi, high=a.half[2] > 1.0)  # tall: no pictures above
            room.add(a, p, w.yaw)
            if kind in ("desk",):  # a chair at the desk, pulled out a little
                room.add(furniture.chair(rng, pal), w.point(s, 2 * a.half[1] + 0.15), w.yaw + np.pi)
            if kind == "breakfast_bar":  # a stool per 0.6 m of edge, its seat half under the top
                n = int(2 * a.half[0] // 0.6)
                for k in range(n):
                    stool = furniture.stool(rng, pal)
                    room.add(stool, w.point(s + (k - (n - 1) / 2) * 0.6, 2 * a.half[1] - 0.05), w.yaw)
            if kind == "bed":  # nightstands on both sides (0.5-0.6 m tall cabinets)
                for side in (-1, 1):
                    sn = s + side * (a.half[0] + 0.3)
                    if 0.3 < sn < w.length - 0.3:
                        ns = furniture.cabinet(rng, pal)
                        if ns.half[0] < 0.3 and ns.half[2] < 0.75:
                            room.add(ns, w.point(sn, ns.half[1] + 0.02), w.yaw)
            if kind == "sofa" and W * D > 16 and rng.random() < 0.8:  # coffee table on a rug in front
                front = w.point(s, 2 * a.half[1] + 0.6)
                rug = fixtures.rug(rng, pal)
                room.add(rug, front, w.yaw, footprint=False)
                room.add(furniture.table(rng, pal, coffee=True), front, w.yaw)
            placed = True
            break
        del placed
    # Pictures on free stretches of wall.
    n_art = 0
    for w in walls:
        for _ in range(int(rng.integers(2, 5))):
            n_art += 1
            art = pal.add(_artwork(rng, f"art_{n_art}"))
            _hang(room, rng, w, fixtures.picture(rng, pal, art), 0.08)
    # Pinboards with notes and prints (offices, kitchens, bedrooms), where a wall has room.
    if rtype.name in ("office", "kitchen", "bedroom", "corridor"):
        for _ in range(int(rng.integers(1, 3))):
            w = walls[int(rng.integers(len(walls)))]
            _hang(room, rng, w, fixtures.pinboard(rng, pal), 0.08)
    # Wall shelves above free stretches or low furniture (their own footprint check keeps corners clear).
    for w in walls:
        for _ in range(int(rng.integers(1, 3))):
            # A shelf reaches 0.25 m out: what stands below, and the plants and bottles on it (up to 0.5 m), clear it.
            _hang(room, rng, w, fixtures.wall_shelf(rng, pal), 0.6)
    # Skirting boards (80-120 mm high, 15 mm proud) along every wall: the line where wall meets floor.
    skirting = pal.pick("wood" if rng.random() < 0.4 else "plaster")
    sk_h = float(rng.uniform(0.08, 0.12))
    for k, w in enumerate(walls):
        mid = (w.a + w.b) / 2 + 0.0075 * (w.point(0.0, 1.0) - w.point(0.0, 0.0))
        objs.append(
            Primitive(
                f"skirting_{k}",
                "box",
                (w.length / 2, 0.0075, sk_h / 2),
                (float(mid[0]), float(mid[1]), sk_h / 2),
                (0.0, 0.0, float(np.sin(w.yaw / 2)), float(np.cos(w.yaw / 2))),
                skirting,
            )
        )
    # Floor clutter: boxes, bins and plants near the walls, wherever there is room.
    for _ in range(int(rng.poisson(clutter * W * D * 0.6))):
        kind = [small.box, small.bin_, small.plant][int(rng.integers(3))]
        a = kind(rng, pal)
        w = walls[int(rng.integers(len(walls)))]
        s = w.fit(rng, 2 * a.half[0], gap=0.02)
        if s is None:
            continue
        p = w.point(s, a.half[1] + 0.03)
        if room.overlaps(p - a.half[:2], p + a.half[:2]):
            continue
        w.reserve(s - a.half[0] - 0.02, s + a.half[0] + 0.02)
        room.add(a, p, w.yaw + float(rng.uniform(-0.3, 0.3)))
    _small_on_surfaces(room, clutter)

    # Lights: ceiling lamps (pendants or flush panels; 2700-4000 K), the sun through the window, sky fill.
    lights = []
    n_lamps = 1 if W * D < 14 else 2 if W * D < 28 else 3
    kelvin = float(rng.uniform(2700, 4000))
    lamp_rgb = blackbody_rgb(kelvin)
    for k in range(n_lamps):
        x = (k + 0.5) / n_lamps * W - W / 2 + float(rng.uniform(-0.2, 0.2))
        y = float(rng.uniform(-0.15, 0.15)) * D
        drop = float(rng.uniform(0.3, 0.5)) if rng.random() < 0.5 else 0.0
        if drop > 0:
            room.add(fixtures.pendant(rng, pal, drop), np.array([x, y]), 0.0, z=H, footprint=False)
        else:
            panel = pal.pick("lampshade")
            objs.append(Primitive(f"ceiling_light_{k}", "box", (0.25, 0.25, 0.01), (x, y, H - 0.01), material=panel))
        lights.append(
            Light(
                "area",
                (x, y, H - drop - 0.21 if drop else H - 0.03),
                (0.0, 0.0, -1.0),
                lamp_rgb,
                intensity=float(rng.uniform(0.65, 0.9)),
                cast_shadows=k == 0,
                falloff_m=1.6,
                size=(0.4, 0.4),
            )
        )
    if sun_dir is not None:
        lights.append(
            Light(
                "directional",
                (0, 0, H),
                tuple(sun_dir),
                blackbody_rgb(float(rng.uniform(5000, 6500))),
                intensity=float(rng.uniform(0.2, 0.45)),
                cast_shadows=False,
            )
        )
    # The camera keeps to the middle of the room (a quarter of the shorter side from the walls, 0.3-1.0 m), as
    # a person filming a room stands back from its walls and furniture: it sees the room, not a wall.
    inset = float(np.clip(0.22 * min(W, D), 0.3, 1.0))
    free = ((-W / 2 + inset, -D / 2 + inset, 0.4), (W / 2 - inset, D / 2 - inset, H - 0.3))
    return Scene(
        f"indoor_{seed:06d}",
        tuple(objs),
        tuple(pal.materials),
        tuple(lights),
        free,
        sky_color=(0.0, 0.0, 0.0),
        ambient=float(rng.uniform(0.36, 0.45)),
        family="indoor",
        seed=seed,
    )


def _artwork(rng, name: str):
    """A picture's content: a photo-like or painted texture in muted colours."""
    base = np.clip(rng.uniform(0.1, 0.6) * rng.uniform(0.7, 1.3, 3), 0.02, 0.9)
    other = np.clip(base * rng.uniform(0.05, 0.25) * rng.uniform(0.8, 1.2, 3), 0.0, 0.9)  # prints span their range
    kind = str(rng.choice(["collage", "collage", "collage", "print", "marble"]))
    tex = Texture(
        kind,
        tuple(float(x) for x in base),
        tuple(float(x) for x in other),
        float(rng.uniform(0.3, 0.8)),
        int(rng.integers(0, 2**31)),
        256,
    )
    return Material(name, tex, roughness=0.5, specular=0.3)
