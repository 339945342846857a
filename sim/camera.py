"""The pinhole camera model: intrinsics K (pixels, pixel centres at integer coordinates) and image size."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from visynth.base.errors import InputError


@dataclass(frozen=True)
class PinholeCamera:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value <= 0:
                raise InputError(f"camera {name} must be a positive integer number of pixels, got {value!r}")
        for name in ("fx", "fy"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"camera focal length {name} must be positive (pixels), got {value!r}")
        for name in ("cx", "cy"):
            if not np.isfinite(getattr(self, name)):
                raise InputError(f"camera principal point {name} must be finite, got {getattr(self, name)!r}")

    @classmethod
    def default_for(cls, width: int, height: int, fx: float | None = None) -> "PinholeCamera":
        """TartanAir's intrinsics at any size: fx = fy = width / 2 (90 degrees horizontal), cx = W/2, cy = H/2.

        At 640x480 this is exactly TartanAir's K (320, 320, 320, 240), so its tools read our data unchanged.
        """
        f = float(width) / 2.0 if fx is None else float(fx)
        return cls(f, f, width / 2.0, height / 2.0, int(width), int(height))

    @classmethod
    def from_dict(cls, d: dict) -> "PinholeCamera":
        try:
            return cls(
                float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), int(d["width"]), int(d["height"])
            )
        except KeyError as e:
            raise InputError(f"intrinsics need fx, fy, cx, cy, width, height; missing {e.args[0]!r}") from None

    def to_dict(self) -> dict:
        return {k: (int(v) if k in ("width", "height") else float(v)) for k, v in asdict(self).items()}

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view of the full image (what MuJoCo's ``fovy`` means)."""
        return float(np.degrees(2.0 * np.arctan(self.height / (2.0 * self.fy))))

    def pixel_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) pixel-centre coordinates, each H x W."""
        return np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """Planar depth H x W -> camera-frame points H x W x 3 (OpenCV axes)."""
        u, v = self.pixel_grid()
        z = np.asarray(depth, dtype=np.float64)
        return np.stack([(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z], axis=-1)

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (...,3) -> pixel coordinates (...,2) and planar depth (...)."""
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)
        return uv, z
