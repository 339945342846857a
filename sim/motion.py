"""Seeded camera-motion generators that stay in a scene's free space and keep looking at geometry.

Each generator lays out spline control poses (``sim.trajectory``) at a fixed knot spacing:

* ``handheld``: walking speed 0.3-1.2 m/s; indoors the gaze fixates textured things (furniture, posters)
  in plain view of the camera for 2-4 s each and turns between them at head-like rates, with small jitter
  and roll, like VOID's hand-held D435i; outdoors it wanders smoothly around a level horizon.
* ``drone``: faster (1-2.5 m/s indoors, 3-8 m/s outdoors), larger yaw sweeps, pitch and banking roll.
* ``orbit``: a circle around a point of interest, always looking at it.

Positions come from a steered random walk: at each knot the walker keeps its heading unless that would
bring it closer than the clearance margin to a solid (``scenes.geometry.signed_distance``) or out of the
free-space box, in which case it turns to the clearest of several headings. The finished spline is checked
densely; a path that still violates the margin is redrawn from the next sub-stream of the seed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.scenes.assets import whole
from visynth.scenes.description import Scene
from visynth.scenes.geometry import object_corners, signed_distance
from visynth.sim.frames import look_at
from visynth.sim.trajectory import SplineTrajectory

GENERATORS = ("handheld", "drone", "orbit")


@dataclass(frozen=True)
class MotionSettings:
    kind: str
    duration_s: float
    clearance_m: float = 0.25
    knot_dt_s: float = 0.1
    max_attempts: int = 100

    def __post_init__(self) -> None:
        if self.kind not in GENERATORS:
            raise InputError(f"trajectory {self.kind!r} is unknown; expected one of {', '.join(GENERATORS)}")
        if not self.duration_s > 0:
            raise InputError(f"trajectory duration must be positive, got {self.duration_s!r} s")
        if self.clearance_m < 0:
            raise InputError(f"clearance must be non-negative metres, got {self.clearance_m!r}")


def _smooth_noise(rng: np.random.Generator, n: int, sigma_knots: float, scale: float) -> np.ndarray:
    """Zero-mean, unit-ish random process, low-passed over ~sigma_knots knots, times scale."""
    x = gaussian_filter1d(rng.normal(size=max(n, 64) + 8 * int(sigma_knots) + 8), sigma_knots, mode="wrap")
    # The process's own spread (of the whole filtered series): a short window of a slow process is nearly
    # constant, and dividing by that window's spread would blow it up (a 1 s hand-held clip rolled 45 deg).
    std = max(float(np.std(x)), 1e-9)
    return scale * x[4 * int(sigma_knots) + 4 :][:n] / std


def _is_outdoor(scene: Scene) -> bool:
    lo, hi = np.asarray(scene.free_space[0]), np.asarray(scene.free_space[1])
    return float(np.max(hi - lo)) > 30.0


def _inside(box, p: np.ndarray, margin: float) -> np.ndarray:
    lo, hi = np.asarray(box[0]) + margin, np.asarray(box[1]) - margin
    return np.all((p >= lo) & (p <= hi), axis=-1)


def _clearance(scene: Scene, p: np.ndarray) -> np.ndarray:
    return signed_distance(scene, p)


def _random_free_point(rng, scene: Scene, margin: float, z_range: tuple[float, float]) -> np.ndarray:
    lo, hi = np.asarray(scene.free_space[0], float), np.asarray(scene.free_space[1], float)
    for _ in range(2000):
        p = rng.uniform(lo, hi)
        p[2] = rng.uniform(*z_range)
        if _clearance(scene, p[None])[0] > 1.5 * margin:
            return p
    raise InputError(f"scene {scene.name!r}: found no free point with {1.5 * margin:.2f} m clearance to start from")


def _steer(heading: float, turns: np.ndarray, score: np.ndarray, max_turn: float) -> float:
    """The heading turned towards the best-scoring of ``turns`` (offsets from it, rad) at a bounded rate, so the
    path never folds back on itself. The turn is the chosen offset itself, not the angle between the two headings:
    straight behind (-pi) would come out as +pi or -pi by a sine's last bit, which CPUs' math kernels round
    differently, so one seed walked another path on another CPU."""
    return heading + float(np.clip(turns[int(np.argmax(score))], -max_turn, max_turn))


def _walk(rng, scene: Scene, n: int, dt: float, speed: np.ndarray, z_range, margin: float, climb: float) -> np.ndarray:
    """Steered random walk of n knots; speed (n,) m/s; returns (n,3) positions."""
    p = _random_free_point(rng, scene, margin, z_range)
    heading = rng.uniform(-np.pi, np.pi)
    turn = _smooth_noise(rng, n, 8.0, 0.15)
    vz = _smooth_noise(rng, n, 10.0, climb)
    out = np.empty((n, 3))
    free_lo = np.array([scene.free_space[0][0], scene.free_space[0][1], z_range[0]])
    free_hi = np.array([scene.free_space[1][0], scene.free_space[1][1], z_range[1]])
    box = (free_lo, free_hi)
    lookahead = 8  # knots: steer early, so the spline never has to corner hard
    max_turn = 0.2  # rad per knot
    for k in range(n):
        out[k] = p
        heading += turn[k]
        step = speed[k] * dt

        def ahead(h: np.ndarray) -> np.ndarray:
            d = np.stack([np.cos(h), np.sin(h), np.full_like(h, vz[k] / max(speed[k], 1e-6))], axis=-1)
            d /= np.linalg.norm(d, axis=-1, keepdims=True)
            return p + lookahead * step * d

        cand = ahead(np.array([heading]))
        if not (_inside(box, cand, margin)[0] and _clearance(scene, cand)[0] > 1.5 * margin):
            turns = np.linspace(-np.pi, np.pi, 24, endpoint=False)  # the headings to try, relative to this one
            pts = ahead(heading + turns)
            score = np.minimum(_clearance(scene, pts), 10.0) - 100.0 * ~_inside(box, pts, margin)
            score -= 0.05 * np.abs(turns)  # prefer small turns
            heading = _steer(heading, turns, score, max_turn)
        d = np.array([np.cos(heading), np.sin(heading), vz[k] / max(speed[k], 1e-6)])
        p = p + step * d / np.linalg.norm(d)
        p[2] = np.clip(p[2], z_range[0], z_range[1])
    return out


def _orientations(
    rng,
    positions: np.ndarray,
    n: int,
    dt: float,
    follow_path: bool,
    yaw_amp: float,
    pitch_mean: float,
    pitch_amp: float,
    roll_amp: float,
    sigma: float,
) -> np.ndarray:
    """Control quaternions (n,4) of a gaze that is level on average and wanders smoothly.

    ``follow_path``: the gaze yaw follows the (smoothed) direction of travel plus a wandering offset, as a
    drone flies nose first. Otherwise the yaw is a free random walk with smooth, bounded rate, as a person
    looks around a room while walking (head-like rates, independent of the path's turns).
    """
    if follow_path:
        vel = np.gradient(positions, axis=0)
        heading = gaussian_filter1d(np.unwrap(np.arctan2(vel[:, 1], vel[:, 0])), 10.0, mode="nearest")
        yaw = heading + _smooth_noise(rng, n, sigma, yaw_amp)
    else:
        yaw_rate = _smooth_noise(rng, n, sigma, yaw_amp)  # rad/s
        yaw = rng.uniform(-np.pi, np.pi) + np.cumsum(yaw_rate) * dt
    pitch = pitch_mean + _smooth_noise(rng, n, sigma, pitch_amp)
    roll = _smooth_noise(rng, n, sigma, roll_amp)
    fwd = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], axis=-1)
    R = look_at(np.zeros((n, 3)), fwd)
    R = R @ Rotation.from_rotvec(np.outer(roll, [0.0, 0.0, 1.0])).as_matrix()  # roll about the optical axis
    return Rotation.from_matrix(R).as_quat()


def _gaze_targets(scene: Scene, corners: list[np.ndarray]) -> tuple[np.ndarray, list[str]]:
    """Centres of the textured things worth looking at (furniture, posters, buildings), and the wholes they
    are: not the floor or ground, not plain surfaces, not self-lit things, not things lying on the floor. An
    object made of parts ("bookcase_3.shelf_0", scenes.assets.whole) counts once, at its whole's centre.
    Empty when the scene has none. ``corners``: each object's (``scenes.geometry.object_corners``)."""
    lo, hi = np.asarray(scene.free_space[0]), np.asarray(scene.free_space[1])
    limit = 0.25 * float(np.max(hi[:2] - lo[:2]))
    wholes: dict[str, list[np.ndarray]] = {}
    lit: set[str] = set()
    for o, c in zip(scene.objects, corners):
        m = scene.material(o.material)
        if m.emission > 0:  # windows and lamps: a person looks past them, and a camera would be dazzled
            lit.add(whole(o.name))
        if m.texture.kind == "flat":
            continue
        wholes.setdefault(whole(o.name), []).append(c)
    out, names = [], []
    for name, corners in wholes.items():
        c = np.concatenate(corners)
        centre = (c.min(axis=0) + c.max(axis=0)) / 2
        if float(np.max(np.ptp(c, axis=0))) / 2 < limit and name not in lit and (len(corners) == 1 or centre[2] > 0.3):
            out.append(centre)
            names.append(name)
    return np.array(out).reshape(-1, 3), names


def _line_of_sight(
    scene: Scene, corners: list[np.ndarray], targets: np.ndarray, names: list[str]
) -> Callable[[np.ndarray, int], bool]:
    """``clear(position, k)``: whether the segment from ``position`` to target ``k`` passes through no other
    thing than target k's own whole. Tested against every object's axis-aligned bounding box (the slab
    method), so it errs towards blocked: a rotated box's bounds are larger than the box."""
    lo = np.array([c.min(axis=0) for c in corners]).reshape(-1, 3)
    hi = np.array([c.max(axis=0) for c in corners]).reshape(-1, 3)
    owner = np.array([whole(o.name) for o in scene.objects])

    def clear(position: np.ndarray, k: int) -> bool:
        d = targets[k] - position
        with np.errstate(divide="ignore", invalid="ignore"):
            t0, t1 = (lo - position) / d, (hi - position) / d  # where the line crosses each slab (inf: parallel)
        enter = np.nanmax(np.minimum(t0, t1), axis=1)
        leave = np.nanmin(np.maximum(t0, t1), axis=1)
        start = 0.05 / max(float(np.linalg.norm(d)), 1e-9)  # from 5 cm in front of the camera to the target
        hit = (enter < leave) & (leave > start) & (enter < 1.0) & (owner != names[k])
        return not hit.any()

    return clear


def _look_at_targets(
    rng,
    positions: np.ndarray,
    targets: np.ndarray,
    dt: float,
    jitter: float,
    roll_amp: float,
    sigma: float,
    clear: Callable[[np.ndarray, int], bool] | None = None,
) -> np.ndarray:
    """A person's gaze: fixate a target for 2-4 s, then turn to another (smoothly), with small head jitter.
    A target is chosen in proportion to the things around it (itself and every other target within 1 m):
    a person filming a room dwells on a laden shelf or a set table more than on a lone picture. With
    ``clear`` (``_line_of_sight``) only a target in plain view from where the fixation starts is chosen: a
    person does not film a shelf through two lamp shades (when none is in view, any is). Within 0.8 m of its
    target the gaze turns to the farthest target in plain view (the farthest of all when none is)."""
    n = len(positions)
    dirs = np.empty((n, 3))
    k = 0
    near = np.linalg.norm(targets[:, None, :] - targets[None, :, :], axis=-1) < 1.0
    weights = near.sum(axis=1) / near.sum()

    def choose(position: np.ndarray) -> int:
        w = weights.copy()
        while True:
            pick = int(rng.choice(len(targets), p=w / w.sum()))
            if clear is None or clear(position, pick):
                return pick
            w[pick] = 0.0
            if not w.any():
                return int(rng.choice(len(targets), p=weights))

    def farthest_in_view(position: np.ndarray) -> int:
        order = np.argsort(-np.linalg.norm(targets - position, axis=1), kind="stable")
        return next((int(i) for i in order if clear is None or clear(position, int(i))), int(order[0]))

    current = choose(positions[0])
    while k < n:
        hold = int(rng.uniform(2.0, 4.0) / dt)
        for j in range(k, min(n, k + hold)):
            d = targets[current] - positions[j]
            if np.linalg.norm(d) < 0.8:  # too close to look at: turn to the farthest one in plain view
                current = farthest_in_view(positions[j])
                d = targets[current] - positions[j]
            dirs[j] = d / np.linalg.norm(d)
        k += hold
        if k < n:
            current = choose(positions[k])
    dirs = gaussian_filter1d(dirs, sigma, axis=0, mode="nearest")
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    yaw = np.arctan2(dirs[:, 1], dirs[:, 0]) + _smooth_noise(rng, n, sigma / 2, jitter)
    # A person holds the camera near level: the gaze dips at most 30 degrees and rises at most 20.
    pitch = np.clip(np.arcsin(np.clip(dirs[:, 2], -0.95, 0.95)), np.radians(-30), np.radians(20))
    pitch = pitch + _smooth_noise(rng, n, sigma / 2, jitter)
    fwd = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], axis=-1)
    R = look_at(np.zeros((n, 3)), fwd)
    R = R @ Rotation.from_rotvec(np.outer(_smooth_noise(rng, n, sigma, roll_amp), [0.0, 0.0, 1.0])).as_matrix()
    return Rotation.from_matrix(R).as_quat()


def _orbit(
    rng, scene: Scene, n: int, dt: float, margin: float, outdoor: bool, shrink: float
) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(scene.free_space[0], float), np.asarray(scene.free_space[1], float)
    if outdoor:
        # 25-45 m circles over a town; in a street (a narrow free box) the circle shrinks to fit across it.
        radius = min(rng.uniform(25.0, 45.0), 0.45 * float(np.min(hi[:2] - lo[:2]))) * shrink
        centre = np.array([*rng.uniform(np.minimum(lo[:2] * 0.5, 0.0), np.maximum(hi[:2] * 0.5, 0.0)), 0.0])
        centre[:2] = np.clip(centre[:2], lo[:2] + radius, hi[:2] - radius)
        height = rng.uniform(8.0, 20.0)
        speed = rng.uniform(3.0, 6.0)
    else:
        centre = np.array([*((lo[:2] + hi[:2]) / 2 + rng.uniform(-0.2, 0.2, 2)), 0.5])
        radius = rng.uniform(0.1, 0.35) * shrink * float(np.min(hi[:2] - lo[:2]))
        height = rng.uniform(max(lo[2], 1.0), min(hi[2], 2.2))
        speed = rng.uniform(0.3, 0.8)
    phase = rng.uniform(0, 2 * np.pi)
    direction = rng.choice([-1.0, 1.0])
    ang = phase + direction * speed / radius * dt * np.arange(n)
    positions = np.stack(
        [centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang), np.full(n, height)], axis=-1
    )
    R = look_at(positions, np.broadcast_to(centre, positions.shape))
    return positions, Rotation.from_matrix(R).as_quat()


def generate_trajectory(scene: Scene, settings: MotionSettings, seed: int) -> SplineTrajectory:
    """A collision-free trajectory covering [0, duration] (t_start = 0)."""
    dt = settings.knot_dt_s
    n = int(np.ceil(settings.duration_s / dt)) + 3
    outdoor = _is_outdoor(scene)
    margin = settings.clearance_m * (4.0 if outdoor else 1.0)
    z_lo, z_hi = scene.free_space[0][2], scene.free_space[1][2]
    if settings.kind == "handheld" and not outdoor:  # what the gaze may fixate, the same for every attempt
        corners = [object_corners(o) for o in scene.objects]
        targets, names = _gaze_targets(scene, corners)
        clear = _line_of_sight(scene, corners, targets, names)
    for attempt in range(settings.max_attempts):
        rng = stream(seed, "trajectory", settings.kind, str(attempt))
        if settings.kind == "orbit":
            positions, quats = _orbit(rng, scene, n, dt, margin, outdoor, 1.0 - 0.5 * attempt / settings.max_attempts)
        else:
            if settings.kind == "handheld":
                speed = np.clip(0.75 + _smooth_noise(rng, n, 15.0, 0.25), 0.3, 1.2)
                z_range = (max(z_lo, 1.1), min(z_hi, 1.7)) if not outdoor else (1.6, 2.2)
                positions = _walk(rng, scene, n, dt, speed, z_range, margin, climb=0.05)
                if not outdoor and len(targets):
                    quats = _look_at_targets(
                        rng, positions, targets, dt, np.radians(4), np.radians(3), sigma=6.0, clear=clear
                    )
                else:
                    quats = _orientations(
                        rng,
                        positions,
                        n,
                        dt,
                        False,
                        np.radians(25),
                        np.radians(-8),
                        np.radians(8),
                        np.radians(3),
                        sigma=8.0,
                    )
            else:  # drone
                base = (5.5, 1.5) if outdoor else (1.2, 0.3)
                speed = np.clip(base[0] + _smooth_noise(rng, n, 12.0, base[1]), base[0] * 0.55, base[0] * 1.45)
                z_range = (max(z_lo, 3.0), min(z_hi, 25.0)) if outdoor else (max(z_lo, 0.6), z_hi)
                positions = _walk(rng, scene, n, dt, speed, z_range, margin, climb=0.6 if outdoor else 0.25)
                quats = _orientations(
                    rng,
                    positions,
                    n,
                    dt,
                    True,
                    np.radians(40),
                    np.radians(-15 if outdoor else -5),
                    np.radians(12),
                    np.radians(10),
                    sigma=8.0,
                )
        traj = SplineTrajectory(-dt, dt, positions, quats)
        ts = np.linspace(traj.t_start, traj.t_end, max(200, int(settings.duration_s * 100)))
        p = traj.evaluate(ts).p_world
        if np.all(_clearance(scene, p) >= margin) and np.all(_inside(scene.free_space, p, 0.0)):
            return traj
    raise InputError(
        f"could not find a {settings.kind} trajectory in scene {scene.name!r} that keeps {margin:.2f} m clear of "
        f"geometry after {settings.max_attempts} attempts; try another seed or a smaller clearance"
    )
