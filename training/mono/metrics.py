"""The MiDaS protocol's score, in one place: per image, the least-squares scale and shift of a relative
inverse-depth prediction to the target inverse depth (training.align's fit, float64), the aligned inverse depth
floored at 1 / max depth, its depth clamped to the prediction range, and AbsRel = mean |d - g| / g over the valid
pixels. train-mono's validation (``val/absrel``) and `visynth eval-mono` both score with ``aligned_absrel``, so the
two give the same number on the same frames (tests/test_training_mono_train.py holds that)."""

from __future__ import annotations

import torch

from visynth.training.align import DepthRange, fit_global_alignment_torch


def aligned_depth(
    pred: torch.Tensor, target_inv: torch.Tensor, valid: torch.Tensor, depth_range: DepthRange
) -> tuple[torch.Tensor, torch.Tensor]:
    """B x H x W prediction (relative inverse depth), target inverse depth and validity -> (B x H x W aligned depth
    in metres, float64; B bools: the image could be fitted). An image with fewer than training.align.MIN_POINTS
    valid pixels, or a constant prediction, has no least-squares scale: its depth is left unaligned."""
    valid = valid & (target_inv > 0)
    fit = fit_global_alignment_torch(pred.double(), target_inv.double(), valid)
    scale, shift = fit.scale.double()[:, None, None], fit.shift.double()[:, None, None]
    inverse = (scale * pred.double() + shift).clamp_min(depth_range.min_inverse)
    return (1.0 / inverse).clamp(depth_range.min_depth, depth_range.max_depth), ~fit.fallback


def aligned_absrel(
    pred: torch.Tensor, target_inv: torch.Tensor, valid: torch.Tensor, depth_range: DepthRange
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per image: (AbsRel of the aligned depth, float64, B; fitted, B bools; the aligned depth, B x H x W)."""
    depth, fitted = aligned_depth(pred, target_inv, valid, depth_range)
    valid = valid & (target_inv > 0)
    # |d - g| / g with g = 1 / target: |d * target - 1|.
    rel = torch.where(valid, (depth * target_inv.double() - 1).abs(), 0)
    return rel.sum((1, 2)) / valid.sum((1, 2)).clamp_min(1), fitted, depth
