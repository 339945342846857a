"""Evaluation protocols: which ground-truth pixels count, how predictions are clamped, which region is scored.

- ``void``: ground truth valid for 0.2 < d < 5.0 m, predictions clamped to [0.1, 8.0] m, no crop (Wong et al.
  2020 / KBNet 2021 protocol, used by VI-Depth's evaluate.py and §IV of the paper).
- ``nyuv2``: the same ranges as VOID, scored on the 416 x 576 centre crop (32 px off each side, the white
  border of the labeled frames). Why: the paper's NYUv2 numbers (Table "zero-shot generalizability",
  VOID -> NYUv2) sit beside KBNet's, and KBNet's NYUv2 evaluation (bash/void/run_kbnet_nyu_v2.sh:
  --min_evaluate_depth 0.2 --max_evaluate_depth 5.0 --min_predict_depth 0.1 --max_predict_depth 8.0, on frames
  cropped by setup/setup_dataset_nyu_v2.py to N_HEIGHT 416, N_WIDTH 576) is the setting those numbers share.
  The paper itself states no NYUv2 range. For a 10 m NYUv2 range use ``synthetic`` with your own settings.
- ``tartanair``: valid 0.2 < d < 50 m, clamp to [0.1, 80] m (the paper, §IV "Metrics").
- ``synthetic``: our own data; TartanAir's ranges by default, every setting configurable.

Range tests are strict on both ends (``min < d < max``), as in the VOID/KBNet/VI-Depth scripts. The crop is
taken from the centre: top = (H - h) // 2, left = (W - w) // 2, as KBNet's NYUv2 setup does. KBNet crops
the input before inference; here the crop selects the scored pixels of a full-frame prediction (a frame that
already has the crop's size is scored whole).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from visynth.base.config import config_keys, dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.eval.metrics import compute_metrics


@dataclass(frozen=True)
class EvalProtocol:
    name: str
    min_depth_m: float
    max_depth_m: float
    min_pred_m: float
    max_pred_m: float
    crop_hw: tuple[int, int] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        values = (self.min_depth_m, self.max_depth_m, self.min_pred_m, self.max_pred_m)
        if not all(np.isfinite(v) and v >= 0 for v in values):
            raise InputError(f"protocol {self.name!r}: depth ranges must be finite and >= 0, got {values}")
        if not self.min_depth_m < self.max_depth_m:
            raise InputError(
                f"protocol {self.name!r}: min_depth_m ({self.min_depth_m}) must be below "
                f"max_depth_m ({self.max_depth_m})"
            )
        if not 0 < self.min_pred_m < self.max_pred_m:
            raise InputError(
                f"protocol {self.name!r}: need 0 < min_pred_m ({self.min_pred_m}) < max_pred_m ({self.max_pred_m})"
            )
        if self.crop_hw is not None:
            if len(self.crop_hw) != 2 or not all(isinstance(v, (int, np.integer)) and v > 0 for v in self.crop_hw):
                raise InputError(f"protocol {self.name!r}: crop_hw must be two positive integers, got {self.crop_hw}")
            object.__setattr__(self, "crop_hw", (int(self.crop_hw[0]), int(self.crop_hw[1])))

    def crop_box(self, height: int, width: int) -> tuple[int, int, int, int]:
        """(top, bottom, left, right) of the scored region of an H x W image."""
        if self.crop_hw is None:
            return 0, height, 0, width
        crop_h, crop_w = self.crop_hw
        if crop_h > height or crop_w > width:
            raise InputError(
                f"protocol {self.name!r} scores a {crop_h} x {crop_w} centre crop; the image is only {height} x {width}"
            )
        top, left = (height - crop_h) // 2, (width - crop_w) // 2
        return top, top + crop_h, left, left + crop_w

    def valid_mask(self, gt_depth_m: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """Ground truth inside (min_depth_m, max_depth_m), inside the crop, and inside ``valid`` when given."""
        gt = np.asarray(gt_depth_m)
        if gt.ndim != 2:
            raise InputError(f"protocol {self.name!r} scores H x W depth maps, got shape {gt.shape}")
        with np.errstate(invalid="ignore"):
            mask = np.isfinite(gt) & (gt > self.min_depth_m) & (gt < self.max_depth_m)
        if valid is not None:
            valid = np.asarray(valid)
            if valid.shape != gt.shape or valid.dtype != np.bool_:
                raise InputError(f"extra valid mask must be bool of shape {gt.shape}, got {valid.dtype} {valid.shape}")
            mask &= valid
        top, bottom, left, right = self.crop_box(*gt.shape)
        in_crop = np.zeros(gt.shape, dtype=bool)
        in_crop[top:bottom, left:right] = True
        return mask & in_crop

    def clamp(self, pred_depth_m: np.ndarray) -> np.ndarray:
        """Predictions clamped to [min_pred_m, max_pred_m] (NaN stays NaN and is refused by the metrics)."""
        return np.clip(np.asarray(pred_depth_m, dtype=np.float64), self.min_pred_m, self.max_pred_m)

    def evaluate(self, pred_depth_m: np.ndarray, gt_depth_m: np.ndarray, valid: np.ndarray | None = None) -> dict:
        """Clamp, mask, and score one image (eval.metrics.compute_metrics)."""
        pred = np.asarray(pred_depth_m)
        gt = np.asarray(gt_depth_m)
        if pred.shape != gt.shape:
            raise InputError(f"prediction {pred.shape} and ground truth {gt.shape} must have one shape")
        return compute_metrics(self.clamp(pred), gt, self.valid_mask(gt, valid))


VOID = EvalProtocol(
    "void",
    0.2,
    5.0,
    0.1,
    8.0,
    None,
    "Wong et al. 2020 (VOID) / KBNet; VI-Depth evaluate.py; paper §IV Metrics",
)
NYUV2 = EvalProtocol(
    "nyuv2",
    0.2,
    5.0,
    0.1,
    8.0,
    (416, 576),
    "KBNet bash/void/run_kbnet_nyu_v2.sh and setup/setup_dataset_nyu_v2.py (the paper's VOID->NYUv2 comparison)",
)
TARTANAIR = EvalProtocol("tartanair", 0.2, 50.0, 0.1, 80.0, None, "paper §IV Metrics")


@dataclass(frozen=True)
class ProtocolSettings:
    """What a user may choose: the ``synthetic`` protocol's settings (defaults: TartanAir's ranges)."""

    min_depth_m: float = 0.2
    max_depth_m: float = 50.0
    min_pred_m: float = 0.1
    max_pred_m: float = 80.0
    crop_hw: tuple[int, int] | None = None


SYNTHETIC = EvalProtocol("synthetic", **asdict(ProtocolSettings()), source="visynth default (TartanAir's ranges)")

PROTOCOLS = {p.name: p for p in (VOID, NYUV2, TARTANAIR, SYNTHETIC)}
CONFIGURABLE = tuple(config_keys(ProtocolSettings))


# The protocol a dataset kind is evaluated under when none is named (training.sources.DATASET_KINDS).
DATASET_PROTOCOL = {"void": "void", "nyuv2": "nyuv2", "tartanair": "tartanair", "visynth": "synthetic"}


def protocol_for(dataset_kind: str, name: str | None = None) -> EvalProtocol:
    """The protocol named, or else the dataset kind's own."""
    return get_protocol(name or DATASET_PROTOCOL[dataset_kind])


def get_protocol(name: str, **settings) -> EvalProtocol:
    """A protocol by name; only ``synthetic`` takes settings (the others are fixed by their sources)."""
    if name not in PROTOCOLS:
        raise InputError(f"unknown evaluation protocol {name!r}; choices: {', '.join(PROTOCOLS)}")
    if not settings:
        return PROTOCOLS[name]
    if name != "synthetic":
        raise InputError(
            f"the {name!r} protocol is fixed by its source ({PROTOCOLS[name].source}); "
            "use 'synthetic' to choose ranges or a crop"
        )
    chosen = asdict(dataclass_from_mapping(ProtocolSettings, settings, "synthetic protocol settings"))
    if chosen["crop_hw"] is not None:
        chosen["crop_hw"] = tuple(chosen["crop_hw"])
    return replace(SYNTHETIC, source="user settings", **chosen)
