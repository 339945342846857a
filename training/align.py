"""Global scale-and-shift alignment (GA) of relative inverse depth to sparse metric inverse depth.

VI-Depth's ``compute_scale_and_shift_ls`` (docs/design.md §5): the unweighted least-squares fit

    min_{s,t}  sum_i m_i (s * z_i + t - v_i)^2

of the monocular model's relative inverse depth ``z`` to the sparse metric inverse depth ``v = 1/d_sparse``
over the valid sparse pixels ``m``. The 2x2 normal equations are solved in closed form; we solve them in
centred form (``s = S_zv / S_zz``, ``t = mean(v) - s * mean(z)``), which is the same solution with less
cancellation. The globally aligned inverse depth ``z~ = s * z + t`` is clamped to the prediction range
(VOID: 0.1 .. 8 m).

Degenerate frames are not errors: fewer than ``MIN_POINTS`` valid points, or a singular system (every valid
point has the same ``z``), fall back to the identity (scale 1, shift 0) and are flagged in ``status``.
Bad input (NaN/inf, mismatched sizes, a mask that is not 0/1) raises ``InputError``.

numpy functions take ``(..., H, W)`` arrays and fit each trailing H x W frame; the ``*_torch`` twins do the
same on tensors (any device).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from visynth.base.errors import InputError
from visynth.sim.sparse.spec import MIN_VALID_POINTS, VALID_RANGE_M

MIN_POINTS = MIN_VALID_POINTS  # VI-Depth's minimum of valid sparse points, defined with the sparse recipes
# Relative size of the spread of z (S_zz / sum z^2) below which the normal equations count as singular.
_SINGULAR_RTOL = 1e-12


@dataclass(frozen=True)
class DepthRange:
    """A metric depth interval in metres; its inverse-depth interval is [1/max_depth, 1/min_depth]."""

    min_depth: float
    max_depth: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.min_depth) and np.isfinite(self.max_depth) and 0 < self.min_depth < self.max_depth):
            raise InputError(
                f"depth range: expected 0 < min_depth < max_depth (metres), got {self.min_depth}, {self.max_depth}"
            )

    @property
    def min_inverse(self) -> float:
        return 1.0 / self.max_depth

    @property
    def max_inverse(self) -> float:
        return 1.0 / self.min_depth


# VOID / KBNet protocol (the paper, §IV): predictions clamped to 0.1 .. 8 m, ground truth (and VI-Depth's
# sparse points) valid in 0.2 .. 5 m. TartanAir (paper): clamp 0.1 .. 80 m, valid 0.2 .. 50 m.
VOID_PREDICTION_RANGE = DepthRange(0.1, 8.0)
VOID_VALID_RANGE = DepthRange(*VALID_RANGE_M)
TARTANAIR_PREDICTION_RANGE = DepthRange(0.1, 80.0)
TARTANAIR_VALID_RANGE = DepthRange(0.2, 50.0)


class AlignStatus(enum.IntEnum):
    OK = 0
    TOO_FEW_POINTS = 1  # fewer than MIN_POINTS valid sparse points
    SINGULAR = 2  # all valid points share one z: the scale is undetermined


@dataclass(frozen=True)
class GlobalAlignment:
    """Per-frame GA result; fields are numpy arrays (or torch tensors) of the batch shape (``()`` for one frame).

    ``status`` holds ``AlignStatus`` codes; a frame whose status is not OK has scale 1 and shift 0.
    """

    scale: Any
    shift: Any
    n_points: Any
    status: Any

    def __post_init__(self) -> None:
        shapes = {tuple(f.shape) for f in (self.scale, self.shift, self.n_points, self.status)}
        if len(shapes) != 1:
            raise ValueError(f"GlobalAlignment fields must share one batch shape, got {sorted(shapes)}")

    @property
    def fallback(self) -> Any:
        """True for frames that fell back to the identity alignment."""
        return self.status != AlignStatus.OK

    def counts(self) -> dict[str, int]:
        """How many frames ended in each status, for reports."""
        codes = np.asarray(self.status.cpu() if hasattr(self.status, "cpu") else self.status).ravel()
        return {s.name: int(np.sum(codes == s)) for s in AlignStatus}


# ---------------------------------------------------------------------------------------------- numpy


def _check_maps_np(pred: np.ndarray, target: np.ndarray, mask: np.ndarray, what: str) -> np.ndarray:
    """Validate GA inputs; returns the mask as bool."""
    pred, target, mask = np.asarray(pred), np.asarray(target), np.asarray(mask)
    if pred.ndim < 2:
        raise InputError(f"{what}: pred must be an H x W map (or a batch of them), got shape {pred.shape}")
    if not (pred.shape == target.shape == mask.shape):
        raise InputError(
            f"{what}: pred, target and mask must have the same shape, got {pred.shape}, {target.shape}, {mask.shape}"
        )
    for name, arr in (("pred", pred), ("target", target)):
        if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
            raise InputError(f"{what}: {name} must hold real numbers, got dtype {arr.dtype}")
    mask = _as_bool_mask_np(mask, what)
    bad = int(np.count_nonzero(~np.isfinite(pred)))
    if bad:
        raise InputError(f"{what}: pred (relative inverse depth) holds {bad} NaN/inf values; expected finite numbers")
    return mask


def _check_target_at_points(bad: int, what: str) -> None:
    if bad:
        raise InputError(
            f"{what}: target (sparse inverse depth) holds {bad} NaN/inf values at valid pixels; "
            "expected finite numbers wherever mask is set"
        )


def _as_bool_mask_np(mask: np.ndarray, what: str) -> np.ndarray:
    if mask.dtype == bool:
        return mask
    if not np.issubdtype(mask.dtype, np.number) or not np.all((mask == 0) | (mask == 1)):
        raise InputError(f"{what}: mask must be boolean or hold only 0 and 1, got dtype {mask.dtype}")
    return mask != 0


def _solve_points(frame: np.ndarray, z: np.ndarray, v: np.ndarray, n_frames: int) -> GlobalAlignment:
    """Closed-form LS per frame from the valid points only (frame index, z and v of each, float64)."""
    n = np.bincount(frame, minlength=n_frames)
    n_safe = np.maximum(n, 1)
    z_mean = np.bincount(frame, z, minlength=n_frames) / n_safe
    v_mean = np.bincount(frame, v, minlength=n_frames) / n_safe
    dz = z - z_mean[frame]
    s_zz = np.bincount(frame, dz * dz, minlength=n_frames)
    s_zv = np.bincount(frame, dz * (v - v_mean[frame]), minlength=n_frames)
    z_sq = np.bincount(frame, z * z, minlength=n_frames)
    status = np.full(n_frames, AlignStatus.OK, dtype=np.int8)
    status[s_zz <= _SINGULAR_RTOL * z_sq] = AlignStatus.SINGULAR
    status[n < MIN_POINTS] = AlignStatus.TOO_FEW_POINTS
    ok = status == AlignStatus.OK
    scale = np.where(ok, s_zv / np.where(ok, s_zz, 1.0), 1.0)
    shift = np.where(ok, v_mean - scale * z_mean, 0.0)
    return GlobalAlignment(scale=scale, shift=shift, n_points=n.astype(np.int64), status=status)


def fit_points(z: np.ndarray, v: np.ndarray) -> GlobalAlignment:
    """GA of one set of points: relative inverse depths ``z`` against sparse inverse depths ``v`` (the points of
    several frames pooled: training.temporal's window), scalar fields."""
    z = np.asarray(z, np.float64).ravel()
    v = np.asarray(v, np.float64).ravel()
    if z.shape != v.shape:
        raise InputError(f"global alignment: {z.size} relative depths but {v.size} sparse depths")
    _check_target_at_points(int(np.count_nonzero(~np.isfinite(v))), "global alignment")
    fit = _solve_points(np.zeros(z.size, np.int64), z, v, 1)
    return GlobalAlignment(*(f.reshape(()) for f in (fit.scale, fit.shift, fit.n_points, fit.status)))


def fit_global_alignment(pred: np.ndarray, target: np.ndarray, mask: np.ndarray) -> GlobalAlignment:
    """GA of every trailing H x W frame of ``pred`` (relative inverse depth) to ``target`` (sparse inverse depth).

    Only ``target`` values where ``mask`` is set are read (1/0 = inf elsewhere is fine). Fields have the
    batch shape ``pred.shape[:-2]``.
    """
    m = _check_maps_np(pred, target, mask, "global alignment")
    pred, target = np.asarray(pred), np.asarray(target)
    batch_shape = pred.shape[:-2]
    n_frames = int(np.prod(batch_shape, dtype=np.int64))
    index = np.flatnonzero(m)
    frame = index // (pred.shape[-2] * pred.shape[-1])
    z = pred.reshape(-1)[index].astype(np.float64)
    v = target.reshape(-1)[index].astype(np.float64)
    _check_target_at_points(int(np.count_nonzero(~np.isfinite(v))), "global alignment")
    fit = _solve_points(frame, z, v, n_frames)
    return GlobalAlignment(*(f.reshape(batch_shape) for f in (fit.scale, fit.shift, fit.n_points, fit.status)))


def fit_scale_shift(pred: np.ndarray, target: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """Public API: GA scale and shift of one H x W frame (identity 1, 0 for a degenerate frame).

    Use ``fit_global_alignment`` to learn whether the frame fell back.
    """
    if np.ndim(pred) != 2:
        raise InputError(f"fit_scale_shift: expected one H x W frame, got shape {np.shape(pred)}")
    fit = fit_global_alignment(pred, target, mask)
    return float(fit.scale), float(fit.shift)


def apply_scale_shift(
    pred: np.ndarray, scale: Any, shift: Any, depth_range: DepthRange = VOID_PREDICTION_RANGE
) -> np.ndarray:
    """``z~ = clip(scale * pred + shift, 1/max_depth, 1/min_depth)``; scale/shift are per frame (batch shape)."""
    pred = np.asarray(pred)
    dtype = pred.dtype if np.issubdtype(pred.dtype, np.floating) else np.float32
    scale = np.asarray(scale, dtype=dtype)[..., None, None]
    shift = np.asarray(shift, dtype=dtype)[..., None, None]
    out = np.multiply(pred, scale, dtype=dtype)
    out += shift
    return np.clip(out, depth_range.min_inverse, depth_range.max_inverse, out=out)


def global_align(
    pred: np.ndarray, target: np.ndarray, mask: np.ndarray, depth_range: DepthRange = VOID_PREDICTION_RANGE
) -> tuple[np.ndarray, GlobalAlignment]:
    """Fit and apply GA: returns the clamped globally aligned inverse depth z~ and the fit."""
    fit = fit_global_alignment(pred, target, mask)
    return apply_scale_shift(pred, fit.scale, fit.shift, depth_range), fit


def sparse_inverse_depth(
    sparse_depth: np.ndarray, validity: np.ndarray | None = None, valid_range: DepthRange = VOID_VALID_RANGE
) -> tuple[np.ndarray, np.ndarray]:
    """Metric sparse depth (m, 0 = none) -> (inverse depth with 0 where invalid, valid mask).

    As VI-Depth does, a point is valid only strictly inside ``valid_range`` (and where ``validity`` is set).
    """
    depth = np.asarray(sparse_depth)
    if depth.ndim < 2:
        raise InputError(f"sparse depth: expected an H x W map, got shape {depth.shape}")
    bad = int(np.count_nonzero(~np.isfinite(depth)))
    if bad:
        raise InputError(f"sparse depth holds {bad} NaN/inf values; expected metres with 0 for 'no point'")
    valid = (depth > valid_range.min_depth) & (depth < valid_range.max_depth)
    if validity is not None:
        validity = np.asarray(validity)
        if validity.shape != depth.shape:
            raise InputError(f"sparse depth has shape {depth.shape} but its validity map has {validity.shape}")
        valid &= validity != 0
    inverse = np.zeros(depth.shape, np.float32)
    inverse[valid] = 1.0 / depth[valid]
    return inverse, valid


def fit_scale_shift_huber(
    pred: np.ndarray,
    target: np.ndarray,
    mask: np.ndarray,
    tuning: float = 1.345,
    iterations: int = 30,
) -> GlobalAlignment:
    """Robust GA of one H x W frame: iteratively reweighted LS with Huber weights.

    The Huber threshold is ``tuning`` robust standard deviations (1.4826 x MAD of the current residuals),
    re-estimated each iteration, so gross outliers (bad VIO tracks) lose their pull as the fit converges.
    Starts from the plain LS fit; degenerate frames fall back exactly as in ``fit_global_alignment``.
    """
    if np.ndim(pred) != 2:
        raise InputError(f"fit_scale_shift_huber: expected one H x W frame, got shape {np.shape(pred)}")
    if not (tuning > 0 and iterations >= 1):
        raise InputError(f"fit_scale_shift_huber: expected tuning > 0 and iterations >= 1, got {tuning}, {iterations}")
    fit = fit_global_alignment(pred, target, mask)
    if fit.status != AlignStatus.OK:
        return fit
    m = _as_bool_mask_np(np.asarray(mask), "global alignment")
    z = np.asarray(pred)[m].astype(np.float64)
    v = np.asarray(target)[m].astype(np.float64)
    scale, shift = float(fit.scale), float(fit.shift)
    for _ in range(iterations):
        r = v - (scale * z + shift)
        delta = tuning * 1.4826 * np.median(np.abs(r - np.median(r)))
        abs_r = np.abs(r)
        w = np.where(abs_r <= delta, 1.0, delta / np.where(abs_r > 0, abs_r, 1.0))
        w_sum = w.sum()
        if w_sum <= 0:
            break
        z_mean, v_mean = (w * z).sum() / w_sum, (w * v).sum() / w_sum
        dz = z - z_mean
        s_zz = (w * dz * dz).sum()
        if s_zz <= _SINGULAR_RTOL * (w * z * z).sum():
            break  # the heavily weighted points share one z: keep the last good fit
        new_scale = (w * dz * (v - v_mean)).sum() / s_zz
        new_shift = v_mean - new_scale * z_mean
        step = max(abs(new_scale - scale), abs(new_shift - shift))
        scale, shift = new_scale, new_shift
        if step <= 1e-12 * (abs(scale) + abs(shift)):
            break
    return GlobalAlignment(scale=np.asarray(scale), shift=np.asarray(shift), n_points=fit.n_points, status=fit.status)


# ---------------------------------------------------------------------------------------------- torch


def _check_maps_torch(pred, target, mask, what: str):
    for name, t in (("pred", pred), ("target", target), ("mask", mask)):
        if not isinstance(t, torch.Tensor):
            raise InputError(f"{what}: {name} must be a torch tensor, got {type(t).__name__}")
    if pred.dim() < 2:
        raise InputError(f"{what}: pred must be an H x W map (or a batch of them), got shape {tuple(pred.shape)}")
    if not (pred.shape == target.shape == mask.shape):
        raise InputError(
            f"{what}: pred, target and mask must have the same shape, got "
            f"{tuple(pred.shape)}, {tuple(target.shape)}, {tuple(mask.shape)}"
        )
    if mask.dtype != torch.bool:
        if mask.is_complex() or not bool(((mask == 0) | (mask == 1)).all()):
            raise InputError(f"{what}: mask must be boolean or hold only 0 and 1, got dtype {mask.dtype}")
        mask = mask != 0
    for name, t in (("pred", pred), ("target", target)):
        if not t.is_floating_point():
            raise InputError(f"{what}: {name} must be a floating-point tensor, got dtype {t.dtype}")
    # x - x is 0 for finite x and NaN for inf/NaN, so one subtraction and one sum find any bad value
    # (torch.isfinite costs several passes on the CPU); count them only when there are some.
    if bool(torch.isnan((pred - pred).sum())):
        bad = int((~torch.isfinite(pred)).sum())
        raise InputError(f"{what}: pred (relative inverse depth) holds {bad} NaN/inf values; expected finite numbers")
    return mask


def _accumulation_dtype(device):
    return torch.float32 if device.type == "mps" else torch.float64  # MPS has no float64


def fit_global_alignment_torch(pred, target, mask) -> GlobalAlignment:
    """Torch twin of ``fit_global_alignment``: (..., H, W) tensors on any device; fields are tensors there."""
    m = _check_maps_torch(pred, target, mask, "global alignment")
    device = pred.device
    acc = _accumulation_dtype(device)
    rtol = _SINGULAR_RTOL if acc == torch.float64 else 1e-6
    batch_shape = pred.shape[:-2]
    n_frames = int(np.prod(tuple(batch_shape), dtype=np.int64))
    index = m.reshape(-1).nonzero().squeeze(1)
    frame = index // (pred.shape[-2] * pred.shape[-1])
    z = pred.reshape(-1)[index].to(acc)
    v = target.reshape(-1)[index].to(acc)
    _check_target_at_points(int((~torch.isfinite(v)).sum()), "global alignment")

    def per_frame(values):
        return torch.zeros(n_frames, dtype=acc, device=device).index_add_(0, frame, values)

    n = torch.bincount(frame, minlength=n_frames)
    n_safe = n.clamp_min(1).to(acc)
    z_mean = per_frame(z) / n_safe
    v_mean = per_frame(v) / n_safe
    dz = z - z_mean[frame]
    s_zz = per_frame(dz * dz)
    s_zv = per_frame(dz * (v - v_mean[frame]))
    z_sq = per_frame(z * z)
    status = torch.full((n_frames,), int(AlignStatus.OK), dtype=torch.int8, device=device)
    status = torch.where(s_zz <= rtol * z_sq, torch.full_like(status, int(AlignStatus.SINGULAR)), status)
    status = torch.where(n < MIN_POINTS, torch.full_like(status, int(AlignStatus.TOO_FEW_POINTS)), status)
    ok = status == AlignStatus.OK
    scale = torch.where(ok, s_zv / torch.where(ok, s_zz, torch.ones_like(s_zz)), torch.ones_like(s_zz))
    shift = torch.where(ok, v_mean - scale * z_mean, torch.zeros_like(s_zz))
    return GlobalAlignment(*(f.reshape(batch_shape) for f in (scale, shift, n, status)))


def apply_scale_shift_torch(pred, scale, shift, depth_range: DepthRange = VOID_PREDICTION_RANGE):
    """Torch twin of ``apply_scale_shift``; keeps ``pred``'s dtype."""
    scale = torch.as_tensor(scale, device=pred.device).to(pred.dtype)[..., None, None]
    shift = torch.as_tensor(shift, device=pred.device).to(pred.dtype)[..., None, None]
    return torch.addcmul(shift, pred, scale).clamp_(depth_range.min_inverse, depth_range.max_inverse)


def global_align_torch(pred, target, mask, depth_range: DepthRange = VOID_PREDICTION_RANGE):
    """Torch twin of ``global_align``."""
    fit = fit_global_alignment_torch(pred, target, mask)
    return apply_scale_shift_torch(pred, fit.scale, fit.shift, depth_range), fit
