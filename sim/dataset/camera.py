"""Camera distributions: a dataset config may draw each sequence's intrinsics and realism settings.

    camera:
      hfov_deg: [55, 95]             # horizontal field of view, uniform in the range (VOID/NYUv2 ~63, TartanAir 90)
      resolution: [[640, 480], [512, 384]]   # one of these per sequence
      realism:                       # sim.realism.RealismSettings keys: a number, or [lo, hi] drawn uniformly
        read_noise: [0.0, 0.01]
        exposure_ev: [-0.5, 0.5]

At the top level it applies to every family; a family's own ``camera:`` replaces it. Draws come from
the dataset seed's stream for (scene, sequence), so they are reproducible and independent of the rest.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.seeding import stream


def _range(value: Any, where: str, lo: float, hi: float) -> tuple[float, float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value, value]
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        raise InputError(f"{where}: expected a number or [low, high], got {value!r}")
    a, b = float(value[0]), float(value[1])
    if not (lo <= a <= b <= hi):
        raise InputError(f"{where}: [{a}, {b}] must be a range within {lo}-{hi} with low <= high")
    return a, b


# The realism settings that take a continuous value, hence a range (sim.realism.RealismSettings).
REALISM_RANGES = ("exposure_ev", "gamma", "photons_at_white", "read_noise", "exposure_time_s", "rolling_shutter_s")


@dataclass(frozen=True)
class CameraDistribution:
    """Validated on construction; ``from_dict`` builds one from a config mapping (unknown keys refused)."""

    hfov_deg: tuple[float, float] | None = None
    resolution: tuple[tuple[int, int], ...] = ()
    realism: tuple[tuple[str, tuple[float, float]], ...] = ()

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        if self.hfov_deg is not None:
            put("hfov_deg", _range(self.hfov_deg, "hfov_deg", 10.0, 170.0))
        res = self.resolution or ()
        if not isinstance(res, (list, tuple)) or not all(
            isinstance(r, (list, tuple))
            and len(r) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in r)
            for r in res
        ):
            raise InputError(f"resolution must be a list of [width, height] pairs of positive integers, got {res!r}")
        put("resolution", tuple((int(w), int(h)) for w, h in res))
        realism = self.realism or {}
        if isinstance(realism, tuple):  # already normalised: ((key, (lo, hi)), ...)
            realism = dict(realism)
        if not isinstance(realism, dict):
            raise InputError(f"realism must be a mapping of sim.realism settings, got {realism!r}")
        unknown = sorted(set(realism) - set(REALISM_RANGES))
        if unknown:
            raise InputError(f"realism: unknown settings {unknown}; expected some of {sorted(REALISM_RANGES)}")
        put("realism", tuple(sorted((k, _range(v, f"realism.{k}", -math.inf, math.inf)) for k, v in realism.items())))

    @classmethod
    def from_dict(cls, d: Any, where: str) -> "CameraDistribution":
        if isinstance(d, CameraDistribution):
            return d
        return dataclass_from_mapping(cls, d, where)

    def to_dict(self) -> dict:
        return {
            "hfov_deg": None if self.hfov_deg is None else list(self.hfov_deg),
            "resolution": [list(r) for r in self.resolution],
            "realism": {k: list(v) for k, v in self.realism},
        }

    def draw(self, root_seed: int, scene_id: str, sequence_id: str) -> dict:
        """GenerateConfig settings for one sequence: width/height, fx/fy/cx/cy, realism."""
        rng = stream(root_seed, "dataset", "camera", scene_id, sequence_id)
        out: dict[str, Any] = {}
        if self.resolution:
            out["width"], out["height"] = self.resolution[int(rng.integers(len(self.resolution)))]
        if self.hfov_deg is not None:
            hfov = math.radians(float(rng.uniform(*self.hfov_deg)))
            out["hfov"] = hfov
        if self.realism:
            out["realism"] = {k: float(rng.uniform(a, b)) for k, (a, b) in self.realism}
        return out


def apply(draw: dict, settings: dict) -> dict:
    """A drawn camera applied to a GenerateConfig dict: fx = fy = (W/2) / tan(hfov/2), principal point centred."""
    out = {**settings, **{k: v for k, v in draw.items() if k in ("width", "height")}}
    if "hfov" in draw:
        f = out["width"] / 2.0 / math.tan(draw["hfov"] / 2.0)
        out.update(fx=f, fy=f, cx=out["width"] / 2.0, cy=out["height"] / 2.0)
    if "realism" in draw:
        out["realism"] = {**(out.get("realism") or {}), **draw["realism"]}
    return out


__all__ = ["CameraDistribution", "apply"]
