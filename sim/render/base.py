"""The renderer interface: a scene, a camera model and a pose in; RGB, planar metric depth, instance ids out.

A back-end is one module with one class, registered by name in ``BACKENDS``; callers only use
``open_renderer``. Adding a back-end touches its own file and this registry, never the callers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.scenes.description import Scene
from visynth.sim.camera import PinholeCamera

QUALITIES = ("fast", "default")
ENGINES = ("cycles", "eevee", "workbench")  # Blender's; MuJoCo has one rasteriser
EXPOSURES = ("fixed", "auto")
METER_KEY = (
    0.18  # auto-exposure: the log-average luminance is exposed to middle grey (ISO 2720 reflected-light metering)
)

# name -> "module:Class", imported on first use so that an optional back-end (bpy) costs nothing unused.
BACKENDS: Registry[type] = Registry(
    "renderer",
    {
        "mujoco": "visynth.sim.render.mujoco_backend:MujocoRenderer",
        "blender": "visynth.sim.render.blender_backend:BlenderRenderer",
    },
)


@dataclass(frozen=True)
class RenderSettings:
    """Back-end independent switches. ``quality``: 'fast' = no shadows, no anti-aliasing; 'default' = both.

    ``gl`` picks MuJoCo's OpenGL platform (egl: Mesa/GPU EGL, the default; osmesa: needs libosmesa6).
    ``samples``, ``engine``, ``denoise`` and ``seed`` are for path tracers (Blender) and ignored by MuJoCo.
    ``exposure``: 'fixed' shows the light as it is (Blender's Standard view: a sun of intensity 1 lights
    albedo 0.5 to 0.5; MuJoCo's shading unchanged); 'auto' meters each frame as a camera's auto-exposure
    does (the log-average luminance goes to middle grey, 0.18). Blender white-balances first
    (``sim.realism.white_balance_gains``) and tone-maps with the AgX view transform, which rolls highlights
    off instead of clipping them; MuJoCo scales its 8-bit frame by the metered gain (within +-3 EV), so
    near-white clips.
    """

    quality: str = "default"
    gl: str = "egl"
    samples: int = 16
    engine: str = "cycles"
    denoise: bool = False
    seed: int = 0
    exposure: str = "fixed"

    def __post_init__(self) -> None:
        if self.exposure not in EXPOSURES:
            raise InputError(f"exposure {self.exposure!r} is unknown; expected one of {', '.join(EXPOSURES)}")
        if self.quality not in QUALITIES:
            raise InputError(f"quality {self.quality!r} is unknown; expected one of {', '.join(QUALITIES)}")
        if self.gl not in ("egl", "osmesa"):
            raise InputError(f"gl {self.gl!r} is unknown; expected egl or osmesa")
        if self.engine not in ENGINES:
            raise InputError(f"engine {self.engine!r} is unknown; expected one of {', '.join(ENGINES)}")
        if int(self.samples) < 1:
            raise InputError(f"samples must be a positive integer, got {self.samples!r}")


@dataclass(frozen=True)
class RenderedFrame:
    rgb: np.ndarray  # H x W x 3 uint8
    depth: np.ndarray  # H x W float32, planar metres along the optical axis, 0 = no surface (sky)
    instance: np.ndarray  # H x W int32, scene.instance_id of the visible object, 0 = background


class Renderer(Protocol):
    name: str

    def render(self, T_world_cam: np.ndarray) -> RenderedFrame: ...

    def close(self) -> None: ...


def _backend(name: str):
    return BACKENDS.get(name)


def check_camera(name: str, camera: PinholeCamera, settings: RenderSettings | None = None) -> None:
    """Raise InputError now if back-end ``name`` cannot render this camera with these settings (a back-end
    may define a static ``check_camera(camera, settings)``), so a job fails before it writes anything."""
    check = getattr(_backend(name), "check_camera", None)
    if check is not None:
        check(camera, settings or RenderSettings())


def open_renderer(name: str, scene: Scene, camera: PinholeCamera, settings: RenderSettings | None = None) -> Renderer:
    return _backend(name)(scene, camera, settings or RenderSettings())
