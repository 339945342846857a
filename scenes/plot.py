"""Top-down maps of a scene (matplotlib): object footprints coloured by their material, free space dashed."""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Polygon, Rectangle
from scipy.spatial import ConvexHull

from visynth.scenes.description import Scene
from visynth.scenes.geometry import object_corners
from visynth.scenes.textures import draw


def material_colour(scene: Scene, name: str) -> np.ndarray:
    return draw(scene.material(name).texture).reshape(-1, 3).mean(axis=0) / 255.0


def draw_top_down(ax, scene: Scene) -> None:
    """Footprints (convex hull of each object's box corners in x-y), lowest first so tall things show."""

    def top(o) -> float:
        return float(object_corners(o)[:, 2].max())

    lo, hi = scene.free_space
    for obj in sorted(scene.objects, key=top):
        corners = object_corners(obj)
        if corners[:, 2].min() > hi[2] + 0.05 and top(obj) > hi[2]:
            continue  # ceilings would hide the room
        xy = corners[:, :2]
        hull = xy[ConvexHull(xy).vertices] if np.ptp(xy, axis=0).min() > 1e-9 else xy
        ax.add_patch(
            Polygon(
                hull,
                closed=True,
                facecolor=material_colour(scene, obj.material),
                edgecolor="k",
                linewidth=0.4,
                alpha=0.9,
            )
        )
    ax.add_patch(
        Rectangle(
            lo[:2],
            hi[0] - lo[0],
            hi[1] - lo[1],
            fill=False,
            linestyle="--",
            edgecolor="tab:green",
            linewidth=1.0,
            label="camera free space",
        )
    )
    pts = np.concatenate([object_corners(o)[:, :2] for o in scene.objects])
    pad = 0.05 * np.ptp(pts, axis=0).max()
    ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
    ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{scene.name}: {len(scene.objects)} objects")
