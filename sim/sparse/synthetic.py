"""Tiny synthetic sequences with exact depth, for tests and benchmarks of the sparse-depth code without a
renderer: a textured plane seen by a moving pinhole camera (each frame is the texture warped by the
plane-induced homography, so every pixel's depth and every point's motion are known exactly)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from visynth.sim.frames import make_pose


def random_texture(size: int, rng: np.random.Generator, blur_px: float = 1.5, blobs: bool = False) -> np.ndarray:
    """A size x size uint8 texture: blurred white noise (corners everywhere), or with ``blobs`` a few
    textured discs on a flat grey background (texture in clusters, blank elsewhere)."""
    noise = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), blur_px)
    noise = cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX)
    if not blobs:
        return noise.astype(np.uint8)
    mask = np.zeros((size, size), np.uint8)
    for _ in range(6):
        centre = tuple(int(c) for c in rng.integers(size // 6, 5 * size // 6, 2))
        cv2.circle(mask, centre, int(size // 14), 1, -1)
    return np.where(mask > 0, noise, 128).astype(np.uint8)


@dataclass(frozen=True)
class PlaneScene:
    """The plane z_world = ``distance`` carrying ``texture`` (``texel_m`` metres per texel, centred on the
    world origin), its normal along -z towards cameras that look along +z world."""

    texture: np.ndarray
    distance: float = 4.0
    texel_m: float = 0.01

    def render(self, K: np.ndarray, T_world_cam: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(RGB uint8 H x W x 3, planar depth float32 H x W; 0 where the ray misses the plane)."""
        w, h = size
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        rays_cam = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T  # z = 1: t is planar depth
        R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
        rays = rays_cam @ R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.distance - c[2]) / rays[..., 2]
        hit = np.isfinite(t) & (t > 0)
        X = c + np.where(hit, t, 0.0)[..., None] * rays
        n = self.texture.shape[0]
        map_x = (X[..., 0] / self.texel_m + n / 2).astype(np.float32)
        map_y = (X[..., 1] / self.texel_m + n / 2).astype(np.float32)
        gray = cv2.remap(self.texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128)
        inside = hit & (map_x >= 0) & (map_x <= n - 1) & (map_y >= 0) & (map_y <= n - 1)
        depth = np.where(inside, t, 0.0).astype(np.float32)
        return np.dstack([gray, gray, gray]), depth


def pinhole_K(width: int, height: int, fov_x_deg: float = 70.0) -> np.ndarray:
    f = width / (2.0 * np.tan(np.radians(fov_x_deg) / 2.0))
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def camera_path(
    n: int, step_m: tuple[float, float, float] = (0.02, 0.01, 0.0), yaw_step_rad: float = 0.0
) -> np.ndarray:
    """n poses T_world_cam looking along +z world (OpenCV axes = world axes at rest), moving by ``step_m``
    and turning about the optical axis by ``yaw_step_rad`` per frame."""
    k = np.arange(n, dtype=np.float64)
    angles = yaw_step_rad * k
    R = np.zeros((n, 3, 3))
    R[:, 0, 0] = R[:, 1, 1] = np.cos(angles)
    R[:, 0, 1], R[:, 1, 0] = -np.sin(angles), np.sin(angles)
    R[:, 2, 2] = 1.0
    return make_pose(R, k[:, None] * np.asarray(step_m)[None, :])


def plane_sequence(
    n: int,
    size: tuple[int, int] = (320, 240),
    seed: int = 0,
    step_m: tuple[float, float, float] = (0.02, 0.01, 0.0),
    yaw_step_rad: float = 0.0,
    distance: float = 4.0,
    blobs: bool = False,
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray, np.ndarray, PlaneScene]:
    """(RGB frames, depth maps, K, poses, scene) of a textured plane seen from a moving camera."""
    rng = np.random.default_rng(seed)
    w, h = size
    K = pinhole_K(w, h)
    # Enough texels to fill the view at this distance with ~1.5 texels per pixel.
    texel = distance / K[0, 0] / 1.5
    extent = 2.2 * distance * max(w, h) / K[0, 0] + 2 * np.abs(np.asarray(step_m)).max() * n
    scene = PlaneScene(random_texture(int(extent / texel), rng, blobs=blobs), distance, texel)
    poses = camera_path(n, step_m, yaw_step_rad)
    rendered = [scene.render(K, T, size) for T in poses]
    return [r[0] for r in rendered], [r[1] for r in rendered], K, poses, scene
