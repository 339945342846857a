"""The stand-in's errors anchored to the world, so they move with the scene and change slowly (docs/mono.md,
"A temporally coherent stand-in").

The per-frame stand-in (training.mono.simulated) draws every error from the frame's own seeded stream, so two
consecutive frames of one sequence get unrelated errors: flicker no network has. Given the frame's view (its
sequence, time, ``T_world_cam`` and K), ``world_inverse_depth`` draws them from the *sequence's* stream instead:

- the smooth scale field is a function of the world point each pixel sees: ``exp(scale_field * f(X))`` with
  ``f`` a unit-variance random Fourier field of length scale ``world_length_m`` (8 cosines, wave vectors drawn
  from N(0, 1/l^2)), the same for every frame of the sequence;
- each instance id gets one push for the whole sequence (drawn from the sequence's stream and the id);
- the global affine map drifts smoothly: ``log s(t) = log s0 + drift * g(t)`` and ``t(t) = t0 * exp(drift * h(t))``
  with s0, t0 drawn once per sequence from the affine ranges and g, h unit-variance sums of 4 sinusoids whose
  periods lie within 0.5..2x ``drift_period_s`` (GA undoes it exactly, so it moves the GA scale, not the aligned
  depth: a network's per-image scale, which follows what the frame shows);
- edge blur is deterministic; the per-pixel noise stays per frame (seeded by the frame's name), with sd
  ``hypot(noise, frame_noise)``: a network's own pixel noise and the part of its error its next frame does not
  repeat.

As in the per-frame stand-in, the map is divided by its own median before the affine map, as a network's
output is normalised per image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from visynth.base.errors import InputError
from visynth.base.seeding import stream

FIELD_WAVES = 8
DRIFT_WAVES = 4


@dataclass(frozen=True)
class FrameView:
    """Where a frame was taken: its sequence, time (s), camera-to-world pose and intrinsics."""

    sequence: str
    time_s: float
    pose: np.ndarray
    K: np.ndarray

    def __post_init__(self) -> None:
        pose, K = np.asarray(self.pose, np.float64), np.asarray(self.K, np.float64)
        if pose.shape != (4, 4) or K.shape != (3, 3) or not (np.all(np.isfinite(pose)) and np.all(np.isfinite(K))):
            raise InputError(f"stand-in view of {self.sequence}: expected a finite 4x4 pose and 3x3 K")
        if not np.isfinite(self.time_s):
            raise InputError(f"stand-in view of {self.sequence}: the time must be finite, got {self.time_s!r}")


def _waves(rng: np.random.Generator, count: int, dims: int, sd: float) -> tuple[np.ndarray, np.ndarray]:
    return rng.normal(0.0, sd, (count, dims)), rng.uniform(0.0, 2 * np.pi, count)


def _fourier(values: np.ndarray, omega: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Unit-variance random Fourier field at ``values`` (N x dims)."""
    return np.sqrt(2.0 / len(phase)) * np.cos(values @ omega.T + phase).sum(axis=-1)


def _drift(rng: np.random.Generator, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    periods = period_s * np.exp(rng.uniform(np.log(0.5), np.log(2.0), DRIFT_WAVES))
    return 2 * np.pi / periods, rng.uniform(0.0, 2 * np.pi, DRIFT_WAVES)


def _drift_value(time_s: float, frequency: np.ndarray, phase: np.ndarray) -> float:
    return float(np.sqrt(2.0 / len(phase)) * np.cos(frequency * time_s + phase).sum())


def world_points(depth: np.ndarray, pose: np.ndarray, K: np.ndarray) -> np.ndarray:
    """H x W x 3 world points of planar depth seen from ``pose`` (pixel centres at integers)."""
    height, width = depth.shape
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    cam = np.stack([(u - K[0, 2]) / K[0, 0] * depth, (v - K[1, 2]) / K[1, 1] * depth, depth], axis=-1)
    return cam @ pose[:3, :3].T + pose[:3, 3]


def world_inverse_depth(
    depth: np.ndarray,
    instances: np.ndarray | None,
    errors,
    seed: int,
    view: FrameView,
    frame_rng: np.random.Generator,
) -> np.ndarray:
    """The stand-in's relative inverse depth of one frame with its errors anchored to the world (module doc)."""
    valid = depth > 0
    inverse = np.zeros(depth.shape, np.float64)
    inverse[valid] = 1.0 / depth[valid]
    # The sequence's stream, in a fixed order: the field, the drift of scale and shift, the base affine map.
    rng = stream(seed, "mono", "simulated-world", view.sequence)
    omega, phase = _waves(rng, FIELD_WAVES, 3, 1.0 / errors.world_length_m)
    scale_drift = _drift(rng, errors.drift_period_s)
    shift_drift = _drift(rng, errors.drift_period_s)
    log_low, log_high = np.log(errors.affine_scale[0]), np.log(errors.affine_scale[1])
    base_scale = float(np.exp(rng.uniform(log_low, log_high)))
    base_shift = float(rng.uniform(*errors.affine_shift))
    noise = frame_rng.standard_normal(depth.shape)

    if errors.scale_field > 0 and np.any(valid):
        points = world_points(np.where(valid, depth, 0.0), np.asarray(view.pose, np.float64), np.asarray(view.K))
        field = np.zeros(depth.shape)
        field[valid] = _fourier(points[valid], omega, phase)
        inverse = inverse * np.exp(errors.scale_field * field)
    if instances is not None and errors.object_push > 0:
        ids = np.unique(instances)
        key = ("mono", "simulated-world", view.sequence, "object")
        pushes = np.array([stream(seed, *key, str(int(i))).standard_normal() for i in ids])
        inverse = inverse * np.exp(errors.object_push * pushes)[np.searchsorted(ids, instances)]
    if errors.edge_blur_px > 0:
        inverse = cv2.GaussianBlur(inverse, (0, 0), errors.edge_blur_px)
    inverse = np.maximum(inverse * (1.0 + np.hypot(errors.noise, errors.frame_noise) * noise), 0.0)
    scale = base_scale * np.exp(errors.drift * _drift_value(view.time_s, *scale_drift))
    shift = base_shift * np.exp(errors.drift * _drift_value(view.time_s, *shift_drift))
    return (scale * inverse / np.median(inverse[valid]) + shift).astype(np.float32)
