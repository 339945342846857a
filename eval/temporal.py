"""Temporal consistency of depth over a sequence (docs/evaluation.md, "Temporal metrics").

Per pair of consecutive evaluated frames (a, b) of one sequence, with ground-truth poses ``T_world_cam`` and K:

- Correspondences come from the ground truth (training.warp, shared with the SML's temporal loss): every pixel
  p of a with ground-truth depth is carried into b (``X_b = T_b^-1 T_a K^-1 [p, 1] g_a(p)``) and lands at
  q = pi(X_b). It is *co-visible* when q falls inside b with four valid ground-truth neighbours, and *not
  occluded* when b's ground truth at q (bilinear) agrees with the carried depth ``z_b`` within
  ``training.warp.OCCLUSION_RTOL`` (an object in front, a disocclusion or a moving object all fail this test).
- The prediction of a is carried along the same transform: ``z'(p) = [T_b^-1 T_a K^-1 [p, 1] d_a(p)]_z``, and
  compared with b's prediction at q, ``d_b(q)`` (bilinear).

TAE is Video Depth Anything's temporal alignment error (DepthAnything/Video-Depth-Anything,
``benchmark/eval/eval_tae.py``): per direction, the AbsRel of the carried depth against the next frame's
prediction, ``mean |d_b(q) - z'(p)| / d_b(q)``, averaged over both directions (a -> b and b -> a) and all pairs,
times 100. Two things differ, both written down in the docs: VDA splats with the prediction's own depth to the
nearest pixel and masks nothing but the frame border, where we take the correspondences and the occlusion
mask from the ground truth and sample bilinearly (so the ground truth scores ~0 and a prediction's error is
not also counted as motion); and VDA first fits one scale and shift over the whole clip, where metric depth
(GA, GA+SML) is scored as it is.

The inverse-depth variant iTAE is ``mean |1/d_b(q) - 1/z'(p)|`` in 1/km (VOID's iMAE units), both directions.

GA jitter: the sd over a sequence's consecutive frame pairs of ``(log s_b - log s_a) / (t_b - t_a)`` (1/s), for
the GA scale s, and the same of the shift (1/m per second); a constant drift does not count, flicker does. A
frame whose GA scale is <= 0 (an inverted fit) has no log scale: it is counted and left out of the scale jitter.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from visynth.base.errors import InputError
from visynth.eval.metrics import M_TO_KM
from visynth.training.warp import Correspondence, bilinear, carry, correspondences

TEMPORAL_KEYS = ("tae", "itae")
TEMPORAL_UNITS = {"tae": "%", "itae": "1/km", "ga_log_scale_jitter": "1/s", "ga_shift_jitter": "1/m/s"}


def pair_errors(pred_a: np.ndarray, pred_b: np.ndarray, K: np.ndarray, corr: Correspondence) -> dict[str, float]:
    """One direction a -> b: {'tae': AbsRel x 100 of a's carried prediction against b's, 'itae': 1/km, 'pixels'}.
    NaN when no correspondence has a positive prediction on both ends."""
    pred_a = np.asarray(pred_a, np.float64)
    pred_b = np.asarray(pred_b, np.float64)
    if pred_a.shape != pred_b.shape:
        raise InputError(f"temporal metrics: predictions {pred_a.shape} and {pred_b.shape} must have one shape")
    carried = carry(pred_a.reshape(-1), corr.source, np.asarray(K, np.float64), corr.T_ba, pred_a.shape[1])[:, 2]
    target, ok = bilinear(np.where(np.isfinite(pred_b), pred_b, 0.0), corr.u, corr.v)
    ok &= carried > 0
    if not np.any(ok):
        return {"tae": float("nan"), "itae": float("nan"), "pixels": 0}
    z, d = carried[ok], target[ok]
    return {
        "tae": float(100.0 * np.mean(np.abs(d - z) / d)),
        "itae": float(np.mean(np.abs(1.0 / (M_TO_KM * d) - 1.0 / (M_TO_KM * z)))),
        "pixels": int(ok.sum()),
    }


def pair_tae(pred_a, pred_b, gt_a, gt_b, pose_a, pose_b, K, valid_a=None, valid_b=None) -> dict[str, float]:
    """TAE and iTAE of one pair, both directions averaged (NaN where a direction has no pixel)."""
    forward = pair_errors(pred_a, pred_b, K, correspondences(gt_a, gt_b, pose_a, pose_b, K, valid_a))
    backward = pair_errors(pred_b, pred_a, K, correspondences(gt_b, gt_a, pose_b, pose_a, K, valid_b))
    out = {}
    for key in TEMPORAL_KEYS:
        values = [d[key] for d in (forward, backward) if np.isfinite(d[key])]
        out[key] = float(np.mean(values)) if values else float("nan")
    out["pixels"] = forward["pixels"] + backward["pixels"]
    return out


def rate_jitter(values: Iterable[float], times: Iterable[float]) -> float:
    """sd (population) of the per-second change of ``values`` between consecutive samples; NaN with fewer than
    two pairs."""
    values = np.asarray(list(values), np.float64)
    times = np.asarray(list(times), np.float64)
    if values.shape != times.shape:
        raise InputError(f"jitter: {values.size} values but {times.size} times")
    if values.size < 3:
        return float("nan")
    dt = np.diff(times)
    if np.any(~(dt > 0)):
        raise InputError("jitter: frame times must increase strictly")
    return float(np.std(np.diff(values) / dt))


# ------------------------------------------------------------------------------------------- a run's frames


@dataclass(frozen=True)
class TemporalFrame:
    """What the temporal metrics keep of one scored frame (until the next frame of its sequence arrives)."""

    sequence: str
    index: int
    time_s: float
    pose: np.ndarray
    K: np.ndarray
    gt_depth_m: np.ndarray
    valid: np.ndarray  # the protocol's pixels
    predictions: dict[str, np.ndarray]  # method -> metric depth (already clamped as scored)
    ga_scale: float
    ga_shift: float


@dataclass
class SequenceTemporal:
    """One sequence's temporal figures per method."""

    sequence: str
    frames: int = 0
    pairs: dict[str, list[dict]] = field(default_factory=dict)  # method -> per-pair {'tae', 'itae', 'pixels'}
    scales: list[float] = field(default_factory=list)
    shifts: list[float] = field(default_factory=list)
    times: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        out: dict = {"sequence": self.sequence, "frames": self.frames}
        for method, pairs in self.pairs.items():
            out[method] = _mean_pairs(pairs)
        # an inverted fit (s <= 0) has no log scale: it is counted, and the jitter runs over the others
        scales, times = np.asarray(self.scales), np.asarray(self.times)
        positive = scales > 0
        out["ga_log_scale_jitter"] = rate_jitter(np.log(scales[positive]), times[positive])
        out["ga_shift_jitter"] = rate_jitter(self.shifts, self.times)
        out["ga_inverted_frames"] = int((~positive).sum())
        return out


def _mean_pairs(pairs: list[dict]) -> dict:
    out = {"pairs": sum(1 for p in pairs if np.isfinite(p["tae"]))}
    for key in TEMPORAL_KEYS:
        values = [p[key] for p in pairs if np.isfinite(p[key])]
        out[key] = float(np.mean(values)) if values else float("nan")
    return out


class TemporalAccumulator:
    """Feeds on the evaluated frames in order (``add`` a scored one, ``skip`` a degenerate one) and scores each
    pair of consecutive evaluated frames of one sequence (with keep_every k they are k frames apart; a
    degenerate frame between two breaks their pair). Holds one frame at a time."""

    def __init__(self, methods: Iterable[str]) -> None:
        self.methods = list(methods)
        self.sequences: dict[str, SequenceTemporal] = {}
        self._previous: TemporalFrame | None = None

    def add(self, frame: TemporalFrame) -> None:
        seq = self.sequences.setdefault(frame.sequence, SequenceTemporal(frame.sequence))
        seq.frames += 1
        prev = self._previous
        if prev is not None and prev.sequence == frame.sequence and frame.index > prev.index:
            for method in self.methods:
                if method in prev.predictions and method in frame.predictions:
                    seq.pairs.setdefault(method, []).append(
                        pair_tae(
                            np.where(prev.valid, prev.predictions[method], 0.0),
                            np.where(frame.valid, frame.predictions[method], 0.0),
                            prev.gt_depth_m,
                            frame.gt_depth_m,
                            prev.pose,
                            frame.pose,
                            frame.K,
                            prev.valid,
                            frame.valid,
                        )
                    )
        # GA jitter runs over consecutive scored frames (a degenerate frame leaves a longer step)
        seq.scales.append(frame.ga_scale)
        seq.shifts.append(frame.ga_shift)
        seq.times.append(frame.time_s)
        self._previous = frame

    def skip(self) -> None:
        """A degenerate frame: the next scored frame pairs with nothing before it."""
        self._previous = None

    def summaries(self) -> list[dict]:
        return [s.summary() for s in self.sequences.values()]

    def overall(self) -> dict:
        """Per method: TAE and iTAE over every pair of every sequence; GA jitter: the mean of the sequences'."""
        out: dict = {}
        for method in self.methods:
            pairs = [p for s in self.sequences.values() for p in s.pairs.get(method, [])]
            out[method] = _mean_pairs(pairs)
        summaries = [s.summary() for s in self.sequences.values()]
        for key in ("ga_log_scale_jitter", "ga_shift_jitter"):
            values = [v for v in (s[key] for s in summaries) if np.isfinite(v)]
            out[key] = float(np.mean(values)) if values else float("nan")
        out["ga_inverted_frames"] = sum(s["ga_inverted_frames"] for s in summaries)
        out["sequences"] = len(self.sequences)
        return out


def temporal_table(acc: TemporalAccumulator, temporal_ga: str = "none", stand_in: bool = False):
    """The temporal figures beside the accuracy table: one row per method over all sequences, then one per
    sequence and method."""
    from visynth.eval.tables import Column, Table

    columns = [
        Column("scope", "sequence"),
        Column("method", "method"),
        Column("temporal_ga", "temporal GA"),
        Column("pairs", "pairs"),
        Column("tae", "TAE [%]", 3),
        Column("itae", "iTAE [1/km]", 2),
        Column("ga_log_scale_jitter", "GA log-scale jitter [1/s]", 3),
        Column("ga_shift_jitter", "GA shift jitter [1/m/s]", 4),
        Column("ga_inverted_frames", "inverted GA (s <= 0)"),
    ]
    title = "Temporal consistency (consecutive frames, ground-truth poses)"
    if stand_in:
        title += " [STAND-IN monocular depth]"
    notes = [
        "TAE: Video Depth Anything's temporal alignment error (benchmark/eval/eval_tae.py): AbsRel x 100 of a "
        "frame's depth carried into the next frame with ground-truth poses and K, against that frame's depth, "
        "both directions; on pixels co-visible and not occluded in the ground truth (docs/evaluation.md).",
        "iTAE: the same pixels, mean |1/d| difference in 1/km. GA jitter: sd over consecutive frames of d(log "
        "scale)/dt and d(shift)/dt of the GA that was applied.",
    ]
    table = Table(title, columns, notes=notes)
    overall = acc.overall()
    rows = [("all", overall)] + [(s["sequence"], s) for s in acc.summaries()]
    for scope, figures in rows:
        for method in acc.methods:
            values = figures.get(method, {"pairs": 0, "tae": float("nan"), "itae": float("nan")})
            table.add(
                scope=scope,
                method=method,
                temporal_ga=temporal_ga,
                pairs=values.get("pairs", 0),
                tae=values["tae"],
                itae=values["itae"],
                ga_log_scale_jitter=figures["ga_log_scale_jitter"],
                ga_shift_jitter=figures["ga_shift_jitter"],
                ga_inverted_frames=figures["ga_inverted_frames"],
            )
    return table
