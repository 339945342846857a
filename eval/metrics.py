"""Depth metrics as VOID / KBNet / VI-Depth report them (docs/design.md §5); this module owns the unit factors.

Per image, over the valid pixels (d = prediction, g = ground truth, both in metres):

    mae     = mean |1000 d - 1000 g|                          mm
    rmse    = sqrt(mean (1000 d - 1000 g)^2)                  mm
    imae    = mean |1/(0.001 d) - 1/(0.001 g)|                1/km
    irmse   = sqrt(mean (1/(0.001 d) - 1/(0.001 g))^2)        1/km
    iabsrel = mean |1/d - 1/g| / (1/g)                        unitless
    absrel  = mean |d - g| / g                                unitless
    delta1  = mean [max(d/g, g/d) < 1.25]                     fraction in [0, 1] (not per cent)

These are the formulas of KBNet's ``eval_utils`` and VI-Depth's ``metrics.py`` (isl-org/VI-Depth), with the
same unit conversions (depth x 1000 -> mm; depth x 0.001 -> km, so its inverse is in 1/km). A data set's
score is the plain mean of the per-image values (not a pixel-weighted mean), as both evaluation scripts do.
We compute in float64; the references compute in float32, which moves values by ~1e-6 relative, far below the
two decimals the tables print.

An image with no valid pixel gives NaN for every metric (a mean over nothing); ``average_metrics`` leaves such
images out and counts them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from visynth.base.errors import InputError

METRIC_KEYS = ("mae", "rmse", "imae", "irmse", "iabsrel", "absrel", "delta1")
METRIC_UNITS = {
    "mae": "mm",
    "rmse": "mm",
    "imae": "1/km",
    "irmse": "1/km",
    "iabsrel": "",
    "absrel": "",
    "delta1": "fraction",
}
DELTA1_THRESHOLD = 1.25
M_TO_MM = 1000.0
M_TO_KM = 0.001


def _check_arrays(pred_depth_m, gt_depth_m, valid) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred_depth_m)
    gt = np.asarray(gt_depth_m)
    mask = np.asarray(valid)
    if pred.shape != gt.shape or mask.shape != gt.shape:
        raise InputError(
            f"prediction {pred.shape}, ground truth {gt.shape} and valid mask {mask.shape} must have one shape"
        )
    if mask.dtype != np.bool_:
        raise InputError(f"the valid mask must be a bool array, got {mask.dtype}")
    pred = pred[mask].astype(np.float64)
    gt = gt[mask].astype(np.float64)
    bad_gt = ~(np.isfinite(gt) & (gt > 0))
    if bad_gt.any():
        raise InputError(
            f"ground truth has {int(bad_gt.sum())} non-finite or non-positive values inside the valid mask "
            "(expected metres > 0 wherever valid is True)"
        )
    bad_pred = ~(np.isfinite(pred) & (pred > 0))
    if bad_pred.any():
        raise InputError(
            f"prediction has {int(bad_pred.sum())} NaN, inf or non-positive values inside the valid mask "
            "(clamp predictions to the protocol's range first)"
        )
    return pred, gt


def compute_metrics(pred_depth_m, gt_depth_m, valid) -> dict[str, float]:
    """Metrics of one image: depth in metres in, the units of METRIC_UNITS out (keys METRIC_KEYS)."""
    pred, gt = _check_arrays(pred_depth_m, gt_depth_m, valid)
    if pred.size == 0:
        return {key: float("nan") for key in METRIC_KEYS}
    error_mm = M_TO_MM * pred - M_TO_MM * gt
    inv_error_per_km = 1.0 / (M_TO_KM * pred) - 1.0 / (M_TO_KM * gt)
    inv_pred, inv_gt = 1.0 / pred, 1.0 / gt
    ratio = np.maximum(pred / gt, gt / pred)
    return {
        "mae": float(np.mean(np.abs(error_mm))),
        "rmse": float(np.sqrt(np.mean(error_mm**2))),
        "imae": float(np.mean(np.abs(inv_error_per_km))),
        "irmse": float(np.sqrt(np.mean(inv_error_per_km**2))),
        "iabsrel": float(np.mean(np.abs(inv_pred - inv_gt) / inv_gt)),
        "absrel": float(np.mean(np.abs(pred - gt) / gt)),
        "delta1": float(np.mean(ratio < DELTA1_THRESHOLD)),
    }


@dataclass(frozen=True)
class MetricsSummary:
    """Per-image metrics averaged over images; images without a valid pixel are counted, not averaged."""

    means: dict[str, float]
    n_images: int
    n_empty: int
    per_image: tuple[dict[str, float], ...] = field(repr=False, default=())

    @property
    def n_scored(self) -> int:
        return self.n_images - self.n_empty


def average_metrics(per_image: Iterable[Mapping[str, float]]) -> MetricsSummary:
    """Mean of each metric over the images that had valid pixels (the VOID/KBNet aggregation)."""
    rows = tuple(dict(row) for row in per_image)
    for i, row in enumerate(rows):
        missing = [key for key in METRIC_KEYS if key not in row]
        if missing:
            raise InputError(f"image {i}: metrics lack {missing} (expected the keys {METRIC_KEYS})")
    empty = [all(np.isnan(row[key]) for key in METRIC_KEYS) for row in rows]
    scored = [row for row, is_empty in zip(rows, empty) if not is_empty]
    if scored:
        means = {key: float(np.mean([row[key] for row in scored])) for key in METRIC_KEYS}
    else:
        means = {key: float("nan") for key in METRIC_KEYS}
    return MetricsSummary(means=means, n_images=len(rows), n_empty=int(sum(empty)), per_image=rows)
