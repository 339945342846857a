"""The depth-map convention's one check (docs/design.md §3: planar depth, float32 metres, 0 = no surface):
every reader of a depth map (a sequence's depth_left/, TartanAir's, a user's --sparse or --gt-depth file)
passes what it read through ``check_depth_finite``, so NaN, inf or negative depth is refused wherever it is
read, in the same words."""

from __future__ import annotations

import numpy as np

from visynth.base.errors import InputError


def check_depth_finite(depth_m: np.ndarray, source: str) -> np.ndarray:
    """Depth must be finite and non-negative (0 = no value); anything else means a corrupt file."""
    if not np.all(np.isfinite(depth_m)):
        raise InputError(
            f"{source}: depth holds {int(np.count_nonzero(~np.isfinite(depth_m)))} NaN/inf values "
            "(expected finite metres, 0 = no value)"
        )
    if np.any(depth_m < 0):
        raise InputError(f"{source}: depth holds negative values (expected metres >= 0, 0 = no value)")
    return depth_m
