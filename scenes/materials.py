"""The material library both renderers share: real surfaces with measured albedo, roughness and relief.

Each ``MaterialClass`` is a seeded generator of ``scenes.description.Material``: a texture kind (the
pattern and height field of ``scenes.textures``), a range of base albedos (linear RGB, what the surface
reflects of white light; a draw lies on the segment between ``albedo_lo`` and ``albedo_hi`` with a small
per-channel spread), the contrast of its pattern (``color_b`` = contrast x base), a tile size in metres,
roughness / specular ranges (Principled BSDF; MuJoCo's specular and shininess = 1 - roughness), and the
bump relief. Albedos come from measured values, so nothing is candy-coloured by default:

* physicallybased.info (Anton Palmqvist's database of measured base colours, linear sRGB): white paint
  0.80, plaster 0.81, concrete 0.51 (new) ... old concrete 0.2, asphalt 0.04-0.12 (fresh to worn), brick
  (0.24, 0.13, 0.08), marble (0.83, 0.79, 0.75), grass (0.09, 0.16, 0.04), bark (0.15, 0.11, 0.08),
  leaves 0.05-0.2 green, aluminium / steel base colour 0.56-0.91 (metals);
* N. Hoffman, "Physically Based Shading in Theory and Practice", SIGGRAPH 2013 course notes: dielectrics
  reflect 2-5 % specularly, most albedos lie in 0.04-0.9, charcoal 0.04, fresh snow 0.9;
* wood: oak 0.25-0.45 in red, walnut 0.08-0.12 (measured base colours, physicallybased.info 'Wood').
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visynth.scenes.description import Material, Texture

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class MaterialClass:
    kind: str  # scenes.textures kind
    albedo_lo: RGB
    albedo_hi: RGB
    contrast: tuple[float, float]  # color_b = contrast x base albedo (the pattern's dark / light phase)
    period_m: tuple[float, float]
    roughness: tuple[float, float]
    specular: float
    bump_m: float
    emission: float = 0.0


LIBRARY: dict[str, MaterialClass] = {
    # walls, ceilings, floors
    "plaster": MaterialClass(
        "plaster", (0.55, 0.53, 0.48), (0.82, 0.80, 0.76), (0.55, 0.7), (0.8, 1.5), (0.8, 0.95), 0.3, 0.0008
    ),
    "wallpaper": MaterialClass(
        "wallpaper", (0.40, 0.36, 0.30), (0.78, 0.74, 0.66), (0.25, 0.45), (0.45, 0.7), (0.7, 0.9), 0.3, 0.0003
    ),
    "paint_tinted": MaterialClass(
        "plaster", (0.30, 0.33, 0.36), (0.70, 0.58, 0.42), (0.55, 0.7), (0.8, 1.5), (0.75, 0.9), 0.35, 0.0008
    ),
    "wood_floor": MaterialClass(
        "wood", (0.10, 0.06, 0.035), (0.42, 0.28, 0.15), (0.2, 0.4), (0.8, 1.2), (0.35, 0.6), 0.45, 0.0015
    ),
    "carpet": MaterialClass(
        "carpet", (0.06, 0.06, 0.07), (0.40, 0.34, 0.28), (0.25, 0.45), (0.4, 0.8), (0.9, 1.0), 0.2, 0.002
    ),
    "cork": MaterialClass(
        "carpet", (0.20, 0.12, 0.06), (0.40, 0.26, 0.14), (0.4, 0.6), (0.2, 0.4), (0.8, 0.95), 0.2, 0.001
    ),
    "rug": MaterialClass(
        "kilim", (0.10, 0.05, 0.04), (0.45, 0.36, 0.26), (0.3, 0.55), (1.0, 1.6), (0.9, 1.0), 0.2, 0.002
    ),
    "tiles": MaterialClass(
        "tiles", (0.30, 0.30, 0.30), (0.78, 0.74, 0.68), (0.3, 0.5), (0.5, 0.7), (0.15, 0.35), 0.5, 0.002
    ),
    "marble": MaterialClass(
        "marble", (0.62, 0.60, 0.57), (0.84, 0.80, 0.76), (0.55, 0.75), (0.6, 1.2), (0.1, 0.25), 0.5, 0.0003
    ),
    # furniture and objects
    "wood": MaterialClass(
        "wood", (0.09, 0.055, 0.03), (0.45, 0.31, 0.17), (0.3, 0.5), (0.5, 1.0), (0.3, 0.6), 0.45, 0.001
    ),
    "fabric": MaterialClass(
        "fabric", (0.05, 0.05, 0.06), (0.45, 0.38, 0.30), (0.3, 0.6), (0.15, 0.3), (0.85, 1.0), 0.15, 0.001
    ),
    "fabric_colour": MaterialClass(
        "fabric", (0.05, 0.08, 0.15), (0.35, 0.15, 0.08), (0.3, 0.6), (0.15, 0.3), (0.85, 1.0), 0.15, 0.001
    ),
    "leather": MaterialClass(
        "leather", (0.03, 0.02, 0.015), (0.25, 0.14, 0.07), (0.5, 0.7), (0.2, 0.4), (0.4, 0.6), 0.4, 0.0008
    ),
    "metal": MaterialClass(
        "metal", (0.45, 0.45, 0.46), (0.80, 0.80, 0.80), (0.75, 0.9), (0.2, 0.5), (0.25, 0.45), 0.8, 0.0002
    ),
    "plastic": MaterialClass(
        "noise", (0.04, 0.04, 0.045), (0.70, 0.68, 0.62), (0.85, 0.95), (0.3, 0.6), (0.3, 0.6), 0.5, 0.0
    ),
    "plastic_colour": MaterialClass(
        "noise", (0.08, 0.12, 0.25), (0.55, 0.20, 0.08), (0.85, 0.95), (0.3, 0.6), (0.3, 0.6), 0.5, 0.0
    ),
    "paper": MaterialClass(
        "print", (0.40, 0.33, 0.24), (0.80, 0.78, 0.72), (0.15, 0.4), (0.2, 0.4), (0.8, 0.95), 0.2, 0.0
    ),
    "ceramic": MaterialClass(
        "noise", (0.50, 0.48, 0.45), (0.85, 0.83, 0.80), (0.9, 0.97), (0.3, 0.5), (0.05, 0.2), 0.6, 0.0
    ),
    "glass": MaterialClass(
        "glass", (0.03, 0.035, 0.04), (0.10, 0.11, 0.12), (0.8, 1.0), (1.0, 2.0), (0.0, 0.1), 1.0, 0.0
    ),
    "screen": MaterialClass(
        "glass", (0.01, 0.01, 0.012), (0.03, 0.03, 0.035), (0.8, 1.0), (0.5, 1.0), (0.05, 0.15), 0.8, 0.0
    ),
    "foliage": MaterialClass(
        "foliage", (0.03, 0.06, 0.015), (0.12, 0.20, 0.05), (0.45, 0.65), (0.3, 0.6), (0.5, 0.8), 0.3, 0.004
    ),
    "lampshade": MaterialClass(
        "fabric", (0.70, 0.62, 0.50), (0.85, 0.80, 0.70), (0.9, 0.95), (0.2, 0.3), (0.9, 1.0), 0.1, 0.0, 1.5
    ),
    "sky_window": MaterialClass(
        "glass", (0.55, 0.65, 0.80), (0.75, 0.82, 0.92), (0.92, 1.0), (1.0, 2.0), (0.0, 0.1), 0.5, 0.0, 1.2
    ),
    "book": MaterialClass(
        "print", (0.05, 0.05, 0.05), (0.50, 0.35, 0.25), (0.15, 0.45), (0.1, 0.2), (0.6, 0.9), 0.2, 0.0
    ),
    "book_colour": MaterialClass(
        "print", (0.25, 0.05, 0.04), (0.05, 0.12, 0.25), (0.15, 0.45), (0.1, 0.2), (0.6, 0.9), 0.2, 0.0
    ),
    # outdoors
    "asphalt": MaterialClass(
        "asphalt", (0.04, 0.04, 0.04), (0.12, 0.12, 0.115), (0.55, 0.8), (1.0, 2.0), (0.8, 0.95), 0.3, 0.002
    ),
    "concrete": MaterialClass(
        "concrete", (0.20, 0.20, 0.19), (0.45, 0.44, 0.41), (0.6, 0.8), (1.0, 2.5), (0.8, 0.95), 0.3, 0.002
    ),
    "paving": MaterialClass(
        "tiles", (0.22, 0.21, 0.20), (0.45, 0.43, 0.40), (0.5, 0.7), (0.6, 1.0), (0.8, 0.95), 0.3, 0.003
    ),
    # The base is a brick's pits and spots; its face, 0.3-0.6 of the way to the mortar (scenes.textures),
    # reflects the measured brick albedo (0.16-0.32 in red), and the mortar is 1.8x as light as the face.
    "brick": MaterialClass(
        "brick", (0.07, 0.036, 0.022), (0.145, 0.077, 0.05), (3.5, 4.5), (0.29, 0.31), (0.8, 0.95), 0.3, 0.006
    ),
    "render": MaterialClass(
        "plaster", (0.35, 0.32, 0.28), (0.75, 0.70, 0.62), (0.8, 0.9), (1.0, 2.0), (0.8, 0.95), 0.3, 0.002
    ),
    "grass": MaterialClass(
        "grass", (0.05, 0.09, 0.025), (0.12, 0.19, 0.05), (0.5, 0.75), (0.5, 1.0), (0.8, 1.0), 0.2, 0.004
    ),
    "bark": MaterialClass(
        "bark", (0.06, 0.05, 0.04), (0.18, 0.14, 0.10), (0.4, 0.6), (0.3, 0.6), (0.8, 1.0), 0.2, 0.006
    ),
    "car_paint": MaterialClass(
        "metal", (0.02, 0.02, 0.025), (0.60, 0.60, 0.62), (0.85, 0.95), (0.5, 1.0), (0.15, 0.35), 0.8, 0.0
    ),
    "car_paint_colour": MaterialClass(
        "metal", (0.30, 0.03, 0.02), (0.03, 0.10, 0.30), (0.85, 0.95), (0.5, 1.0), (0.15, 0.35), 0.8, 0.0
    ),
    "rubber": MaterialClass(
        "noise", (0.02, 0.02, 0.02), (0.05, 0.05, 0.05), (0.7, 0.9), (0.2, 0.4), (0.8, 0.95), 0.2, 0.0
    ),
}


def draw_material(rng: np.random.Generator, name: str, cls: str, resolution: int = 256) -> Material:
    """One seeded ``Material`` of library class ``cls``."""
    c = LIBRARY[cls]
    lo, hi = np.asarray(c.albedo_lo), np.asarray(c.albedo_hi)
    t = np.clip(rng.uniform(0.0, 1.0) + rng.normal(0.0, 0.06, 3), 0.0, 1.0)
    base = np.clip(lo + t * (hi - lo), 0.005, 0.95)
    other = np.clip(base * rng.uniform(*c.contrast), 0.0, 1.0)
    tex = Texture(
        c.kind,
        tuple(float(x) for x in base),
        tuple(float(x) for x in other),
        float(rng.uniform(*c.period_m)),
        int(rng.integers(0, 2**31)),
        resolution,
    )
    return Material(
        name, tex, roughness=float(rng.uniform(*c.roughness)), specular=c.specular, bump_m=c.bump_m, emission=c.emission
    )
