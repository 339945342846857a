"""The SML's ``previous_scale`` input (issue 25 §4): the previous evaluated frame's SML scale map, warped into
the current frame, as a third channel beside GA depth and scaffolding (``model.inputs: [ga_depth, scaffolding,
previous_scale]``; training.sml.CHANNEL_WIDTHS). It enters the network as ``scale - 1``, so a pixel nothing warps
into (a sequence's first frame, a disocclusion, outside the previous view) holds the identity scale 1.

The warp is a backward one, with training.warp's carrying (``dense_warp``, the correspondences of TAE and the
temporal loss) run from the current frame b into the previous frame a: each pixel q of b, back-projected with
b's depth, is carried by ``T_a<-b`` into a, and takes a's scale map there (bilinear, ``sample``); it is kept
where it lands inside a, in front of the camera, and a's depth there agrees with the carried depth (the
occlusion test; at inference after dividing out the two predictions' median ratio, a global scale that is no
occlusion), else it gets 1.

- Training (training.trainer, pairs of training.cache.CachedPairs): b's ground-truth depth, a's ground truth for
  the occlusion test, and the ground-truth poses (the exact correspondences; the inference warp's errors are
  not simulated). Frame a runs with the identity channel, and its scale map, *detached*, is warped into b: at
  inference the previous map is a given input, so no gradient flows through it, and a detached map keeps the
  network from shaping a's output to pass a message to b (a's own depth loss alone decides a's map).
- Inference (``PreviousScale``, eval.run's per-sequence loop): causal, with what a robot has: b's own predicted
  depth before the SML (its GA depth), a's GA depth for the occlusion test (the same predictor's, so like is
  compared with like; ``PREDICTED_OCCLUSION_RTOL`` after their median ratio is divided out: two predictions, not
  two ground truths, must agree) and the VIO's relative pose
  ``T_vio,a^-1 T_vio,b`` (the stored trajectory temporal GA's ``window`` carries points with; never the ground
  truth). A frame without a VIO pose, or whose predecessor has none, gets the identity channel.
"""

from __future__ import annotations

import numpy as np
import torch

from visynth.base.errors import InputError
from visynth.training.warp import bilinear, dense_warp

IDENTITY = 1.0  # the scale where nothing warps in (as the scaffolding is 1 outside its hull)
# two GA depths of one surface seen from consecutive frames, after their median ratio is divided out (GA's scale
# moves from frame to frame): the monocular map's per-frame noise and drifting shift leave them 5-10 % apart on
# most pixels (the calibrated stand-in, measured on the held-out sequences: 0.05 keeps 40 % of the co-visible
# pixels, 0.2 about 94 %), while an occluder in front is usually further off than that
PREDICTED_OCCLUSION_RTOL = 0.2


def sample(values_a: torch.Tensor, u: torch.Tensor, v: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """``values_a`` (B x 1 x H x W, frame a) at b's pixels' landing points in a (u, v: B x H x W or B x 1 x H x W,
    pixel centres at integers; bilinear), ``IDENTITY`` where not ``valid``: B x 1 x H x W over b's pixels."""
    if values_a.dim() != 4 or values_a.shape[1] != 1:
        raise InputError(f"previous scale: expected a B x 1 x H x W map, got {tuple(values_a.shape)}")
    batch, _, height, width = values_a.shape
    u, v = (m.reshape(batch, height, width).to(values_a.dtype) for m in (u, v))
    valid = valid.reshape(batch, 1, height, width).to(torch.bool)
    # grid_sample's align_corners=True puts -1 and 1 on the centres of the first and last pixels
    grid = torch.stack([2 * u / max(width - 1, 1) - 1, 2 * v / max(height - 1, 1) - 1], dim=-1)
    sampled = torch.nn.functional.grid_sample(values_a, grid, mode="bilinear", align_corners=True)
    return torch.where(valid, sampled, torch.full_like(sampled, IDENTITY))


def warp_scale(
    scale_a: np.ndarray,
    depth_b: np.ndarray,
    depth_a: np.ndarray,
    pose_b: np.ndarray,
    pose_a: np.ndarray,
    K: np.ndarray,
    occlusion_rtol: float = PREDICTED_OCCLUSION_RTOL,
) -> np.ndarray:
    """Frame a's scale map warped into frame b (H x W float32, ``IDENTITY`` where nothing warps in): b's pixels
    carried with ``depth_b`` and the poses (T_world_cam) into a (training.warp.dense_warp, b as its source), kept
    where ``depth_a`` there, times the median ratio of carried to seen depth, agrees within ``occlusion_rtol``."""
    scale_a = np.asarray(scale_a, np.float32)
    if scale_a.shape != np.shape(depth_b):
        raise InputError(f"previous scale: the scale map is {scale_a.shape}, the depth {np.shape(depth_b)}")
    # the landing points of every pixel (no occlusion test yet), and the depth each carries into a
    warp = dense_warp(depth_b, depth_a, pose_b, pose_a, K, occlusion_rtol=np.inf)
    carried = np.asarray(depth_b, np.float64) * warp.ray_z + warp.t_z
    seen, _ = bilinear(np.asarray(depth_a, np.float64), warp.u.astype(np.float64), warp.v.astype(np.float64))
    valid = warp.valid & (seen > 0) & (carried > 0)
    if valid.any():
        # two predictions may disagree by a global scale (GA's, the VIO's) that is no occlusion: divide out the
        # median ratio, then test each pixel
        ratio = float(np.median(carried[valid] / seen[valid]))
        valid &= np.abs(seen * ratio - carried) <= occlusion_rtol * carried
    out = sample(
        torch.from_numpy(scale_a)[None, None],
        torch.from_numpy(warp.u)[None],
        torch.from_numpy(warp.v)[None],
        torch.from_numpy(valid)[None],
    )
    return out[0, 0].numpy()


class PreviousScale:
    """The causal state of the ``previous_scale`` channel along one sequence at a time (eval.run): the last frame
    the SML ran on (its scale map, GA depth and VIO pose). ``channel`` gives the current frame's input,
    ``update`` records the frame's own output; a new sequence starts again from the identity."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._sequence: str | None = None
        self._previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # scale map, depth, VIO pose
        self.warped = 0  # frames whose channel came from a predecessor (the rest got the identity)

    def channel(self, sequence: str, depth: np.ndarray, vio_pose: np.ndarray | None, K: np.ndarray) -> np.ndarray:
        """The current frame's ``previous_scale`` map (H x W): the predecessor's scale map warped in with the
        frame's own predicted depth (GA) and the VIO's relative pose; all ``IDENTITY`` for a sequence's first
        frame or a frame (or predecessor) without a VIO pose."""
        if sequence != self._sequence:
            self._sequence, self._previous = sequence, None
        identity = np.full(np.shape(depth), IDENTITY, np.float32)
        if self._previous is None or vio_pose is None or not np.all(np.isfinite(vio_pose)):
            return identity
        scale_a, depth_a, pose_a = self._previous  # depth_a: the predecessor's GA depth
        if scale_a.shape != np.shape(depth):
            return identity  # a sequence whose frames change size: nothing to carry
        self.warped += 1
        return warp_scale(scale_a, depth, depth_a, vio_pose, pose_a, K)

    def update(self, sequence: str, scales: np.ndarray, depth: np.ndarray, vio_pose: np.ndarray | None) -> None:
        """Record the frame the SML just ran on; one without a VIO pose carries nothing to its successor."""
        if sequence != self._sequence:
            self._sequence = sequence
        if vio_pose is None or not np.all(np.isfinite(vio_pose)):
            self._previous = None
            return
        self._previous = (np.asarray(scales, np.float32), np.asarray(depth, np.float64), np.asarray(vio_pose))
