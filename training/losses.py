"""SML training loss (the paper, §III-C): L1 on inverse depth plus 0.5 x multiscale gradient matching.

With the residual ``R = pred - target`` in inverse depth and ``M`` the number of valid ground-truth pixels,

    L_depth = (1/M) sum_valid |R|
    L_grad  = (1/K) sum_k (1/M_k) sum (|grad_x R^k| + |grad_y R^k|)      (K = 3)
    L       = L_depth + 0.5 L_grad

Gradient matching follows MiDaS's ``gradient_loss``: ``R^k`` is the residual subsampled with stride 2^k
(halving the resolution each level), zeroed at invalid pixels; a finite difference counts only where both of
its pixels are valid; ``M_k`` is the valid count at that level. Sums run over the whole batch before the
division ("batch-based" reduction). MiDaS's ``GradientLoss`` adds the levels; the paper averages them (1/K),
as done here.

Tensors are B x H x W or B x 1 x H x W; the mask is boolean (or 0/1). Target values at invalid pixels are
never read (1/0 = inf there is fine). A batch with no valid pixel gives a zero loss that still back-propagates.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from base.errors import InputError

GRADIENT_WEIGHT = 0.5
GRADIENT_SCALES = 3


@dataclass(frozen=True)
class LossTerms:
    total: torch.Tensor
    depth: torch.Tensor
    gradient: torch.Tensor


def _prepare(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor):
    if not (pred.shape == target.shape == mask.shape):
        raise InputError(
            "loss: pred, target and mask must have the same shape, got "
            f"{tuple(pred.shape)}, {tuple(target.shape)}, {tuple(mask.shape)}"
        )
    if pred.dim() == 4:
        if pred.shape[1] != 1:
            raise InputError(f"loss: expected one channel (B x 1 x H x W), got shape {tuple(pred.shape)}")
        pred, target, mask = pred[:, 0], target[:, 0], mask[:, 0]
    if pred.dim() != 3:
        raise InputError(f"loss: expected B x H x W or B x 1 x H x W tensors, got shape {tuple(pred.shape)}")
    # Loss arithmetic in float32 at least, also under fp16/bf16 autocast.
    dtype = torch.promote_types(pred.dtype, torch.float32)
    return pred.to(dtype), target.to(dtype), mask.to(torch.bool)


def _masked_residual(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    # where(), not multiplication: inf/NaN targets at invalid pixels must not leak into the sums.
    return torch.where(mask, pred - target, torch.zeros((), dtype=pred.dtype, device=pred.device))


def l1_inverse_depth(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(1/M) sum over valid pixels of |pred - target|."""
    pred, target, mask = _prepare(pred, target, mask)
    residual = _masked_residual(pred, target, mask)
    return residual.abs().sum() / mask.sum().clamp_min(1)


def _gradient_term(residual: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    grad_x = (residual[:, :, 1:] - residual[:, :, :-1]).abs() * (mask[:, :, 1:] & mask[:, :, :-1])
    grad_y = (residual[:, 1:, :] - residual[:, :-1, :]).abs() * (mask[:, 1:, :] & mask[:, :-1, :])
    return (grad_x.sum() + grad_y.sum()) / mask.sum().clamp_min(1)


def gradient_matching(
    pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, scales: int = GRADIENT_SCALES
) -> torch.Tensor:
    """Multiscale gradient matching of the masked residual, averaged over ``scales`` levels."""
    if scales < 1:
        raise InputError(f"loss: gradient matching needs at least 1 scale, got {scales}")
    pred, target, mask = _prepare(pred, target, mask)
    total = pred.new_zeros(())
    for level in range(scales):
        step = 2**level
        p, t, m = pred[:, ::step, ::step], target[:, ::step, ::step], mask[:, ::step, ::step]
        total = total + _gradient_term(_masked_residual(p, t, m), m)
    return total / scales


def sml_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    gradient_weight: float = GRADIENT_WEIGHT,
    scales: int = GRADIENT_SCALES,
) -> LossTerms:
    """The paper's loss on inverse depth: L1 + ``gradient_weight`` x gradient matching."""
    depth = l1_inverse_depth(pred, target, mask)
    gradient = gradient_matching(pred, target, mask, scales)
    return LossTerms(total=depth + gradient_weight * gradient, depth=depth, gradient=gradient)
