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

from visynth.base.errors import InputError

GRADIENT_WEIGHT = 0.5
GRADIENT_SCALES = 3


@dataclass(frozen=True)
class LossTerms:
    total: torch.Tensor
    depth: torch.Tensor
    gradient: torch.Tensor
    temporal: torch.Tensor | None = None  # the temporal-consistency term, when training on frame pairs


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


def temporal_consistency(
    pred_a: torch.Tensor,
    pred_b: torch.Tensor,
    warp_u: torch.Tensor,
    warp_v: torch.Tensor,
    ray_z: torch.Tensor,
    t_z: torch.Tensor,
    valid: torch.Tensor,
) -> torch.Tensor:
    """The temporal-consistency term on a pair of consecutive frames (a, b) of one sequence, warped with the
    ground-truth poses and K (training.warp.dense_warp: for each pixel p of a, where it lands in b and
    ``z'(p) = d_a(p) ray_z(p) + t_z``):

        L_temporal = (1/N) sum_valid |log z'(p) - log d_b(q)|,     d = 1 / pred,  d_b(q) bilinear in inverse depth

    the log of the depth a's prediction carries into b against b's own prediction there (TAE's AbsRel for small
    errors, eval.temporal). Scale-free, so its weight does not depend on the scene's depth; 0 for a prediction
    consistent across the pair (a plane's inverse depth is affine in the pixel, so bilinear sampling is exact);
    ``|log s_a - log s_b|`` for per-frame depth scales s_a, s_b under a pure rotation. Both predictions get
    gradients. ``pred_*``: B x 1 x H x W inverse depth (1/m); the warp maps B x H x W (or B x 1 x H x W), t_z B.
    A batch with no valid correspondence gives a zero that still back-propagates.
    """
    if pred_a.shape != pred_b.shape or pred_a.dim() != 4 or pred_a.shape[1] != 1:
        raise InputError(
            f"temporal loss: expected two B x 1 x H x W predictions, got {tuple(pred_a.shape)}, {tuple(pred_b.shape)}"
        )
    batch, _, height, width = pred_a.shape
    maps = [m.reshape(batch, height, width) for m in (warp_u, warp_v, ray_z, valid)]
    dtype = torch.promote_types(pred_a.dtype, torch.float32)
    u, v, ray = (m.to(dtype) for m in maps[:3])
    valid = maps[3].to(torch.bool)
    pred_a, pred_b = pred_a.to(dtype)[:, 0], pred_b.to(dtype)
    # grid_sample's align_corners=True puts -1 and 1 on the centres of the first and last pixels
    grid = torch.stack([2 * u / max(width - 1, 1) - 1, 2 * v / max(height - 1, 1) - 1], dim=-1)
    sampled = torch.nn.functional.grid_sample(pred_b, grid, mode="bilinear", align_corners=True)[:, 0]
    tiny = torch.finfo(dtype).tiny
    carried = ray / pred_a.clamp_min(tiny) + t_z.to(dtype).reshape(batch, 1, 1)
    ok = valid & (carried > 0) & (sampled > 0)
    one = torch.ones((), dtype=dtype, device=pred_a.device)
    residual = torch.log(torch.where(ok, carried, one)) + torch.log(torch.where(ok, sampled, one))
    return torch.where(ok, residual.abs(), torch.zeros_like(residual)).sum() / ok.sum().clamp_min(1)


# --------------------------------------------------------------------------------------------------------
# Monocular relative-depth training (MiDaS, Ranftl et al. TPAMI 2020, §6 and its released loss.py)

MONO_GRADIENT_SCALES = 4
TRIM_FRACTION = 0.2  # the trimmed loss drops the largest 20% residuals of each image
ALIGNMENTS = ("ls", "trimmed")


def fit_scale_shift_batch(
    pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per image, the least-squares (s, t) minimising sum_valid (s pred + t - target)^2 (2x2 normal equations,
    MiDaS's compute_scale_and_shift). Images with a singular system (< 2 distinct valid values) get s = 0, t = 0,
    so they add nothing but a zero-gradient term."""
    m = mask.to(pred.dtype)
    p, t = torch.where(mask, pred, 0), torch.where(mask, target, 0)
    a00, a01, a11 = (m * p * p).sum((1, 2)), (m * p).sum((1, 2)), m.sum((1, 2))
    b0, b1 = (m * p * t).sum((1, 2)), (m * t).sum((1, 2))
    det = a00 * a11 - a01 * a01
    ok = det > 1e-12 * (a00 * a11).clamp_min(1e-30)
    safe = torch.where(ok, det, torch.ones_like(det))
    scale = torch.where(ok, (a11 * b0 - a01 * b1) / safe, torch.zeros_like(det))
    shift = torch.where(ok, (-a01 * b0 + a00 * b1) / safe, torch.zeros_like(det))
    return scale, shift


def _median_mad_normalise(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per image (v - median) / mean|v - median| over the valid pixels (MiDaS's robust alignment)."""
    out = torch.zeros_like(values)
    for i in range(values.shape[0]):
        v = values[i][mask[i]]
        if v.numel() < 2:
            continue
        median = v.median()
        spread = (v - median).abs().mean().clamp_min(1e-6)
        out[i] = (values[i] - median) / spread
    return out


def _trimmed_abs(residual: torch.Tensor, mask: torch.Tensor, trim: float) -> torch.Tensor:
    """Sum over images of the smallest (1 - trim) share of each image's valid |residual|."""
    total = residual.new_zeros(())
    for i in range(residual.shape[0]):
        r = residual[i][mask[i]].abs()
        keep = int(r.numel() * (1.0 - trim))
        if keep > 0:
            total = total + torch.topk(r, keep, largest=False, sorted=False).values.sum()
    return total


def ssi_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    alignment: str = "trimmed",
    gradient_weight: float = GRADIENT_WEIGHT,
    scales: int = MONO_GRADIENT_SCALES,
    trim: float = TRIM_FRACTION,
) -> LossTerms:
    """MiDaS's scale-and-shift-invariant loss on inverse depth plus multiscale gradient matching.

    alignment 'ls': pred is aligned to the target per image by least squares (s, t); data term
        (1 / 2M) sum_valid (s pred + t - target)^2 (MiDaS's ScaleAndShiftInvariantLoss, "ssimse").
    alignment 'trimmed': pred and target are each normalised per image by median and mean absolute deviation;
        data term (1 / 2M) sum of the smallest 80% |residuals| of each image ("ssitrim").
    Gradient matching runs on the aligned prediction against the aligned target over ``scales`` levels and,
    as in MiDaS's GradientLoss, the levels are summed (``training.losses.gradient_matching`` averages them).
    Sums run over the batch before dividing by the batch's valid count ("batch-based" reduction).
    """
    if alignment not in ALIGNMENTS:
        raise InputError(f"loss: alignment must be one of {list(ALIGNMENTS)}, got {alignment!r}")
    if not 0 <= trim < 1:
        raise InputError(f"loss: trim must be in [0, 1), got {trim!r}")
    pred, target, mask = _prepare(pred, target, mask)
    target = torch.where(mask, target, torch.zeros((), dtype=target.dtype, device=target.device))
    count = 2 * mask.sum().clamp_min(1)
    if alignment == "ls":
        scale, shift = fit_scale_shift_batch(pred, target, mask)
        aligned = scale[:, None, None] * pred + shift[:, None, None]
        aligned_target = target
        depth = _masked_residual(aligned, aligned_target, mask).square().sum() / count
    else:
        aligned, aligned_target = _median_mad_normalise(pred, mask), _median_mad_normalise(target, mask)
        depth = _trimmed_abs(aligned - aligned_target, mask, trim) / count
    gradient = scales * gradient_matching(aligned, aligned_target, mask, scales)
    return LossTerms(total=depth + gradient_weight * gradient, depth=depth, gradient=gradient)
