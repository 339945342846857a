"""The ``vio`` depth source: runs the VIO frame by frame inside ``sim.sparse`` and, when the last frame is
done, writes ``vio/<name>/`` beside the sparse set:

    vio/<name>/trajectory.tum     the estimated T_world_cam at every frame time (camera clock, TUM format)
    vio/<name>/report.json        accuracy against the ground truth, counts, timing (see docs/vio.md)
    vio/<name>/report.png         trajectory, errors, landmarks per frame, depth error by depth and by age

Depth of a track is the z of its landmark in the VIO's current estimated camera frame (what XIVO hands
VOID). A track the VIO holds no landmark for (too young for a keyframe, or one of more tracks than the filter
keeps) is triangulated from the VIO's own estimated poses at every frame it was seen in (``triangulate_tracks``;
VOID's denser sets came from XIVO's poses this way, ucla-vision/xivo#18); the rest are dropped and counted.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.sim.formats.tum import write_tum
from visynth.sim.frames import invert_pose
from visynth.sim.sparse.depth import DepthContext, DepthSourceSpec, PointDepths, Triangulator
from visynth.sim.sparse.trackers import TrackedFrame
from visynth.vio.estimator import State, Vio
from visynth.vio.init import VisualInertialInit
from visynth.vio.inputs import load_inputs
from visynth.vio.params import VioParams
from visynth.vio.report import build_report, plot_report


def track_triangulator(K: np.ndarray, params: VioParams) -> Triangulator:
    """The triangulator for the tracks the VIO holds no landmark for: each from the VIO's own poses at the
    frames it was seen in (VOID's recipe), once it has ``track_min_views`` views (VINS-Mono's minimum, 2)."""
    return Triangulator(
        K,
        min_age=params.track_min_views,
        max_views=params.track_max_views,
        min_parallax_deg=params.track_min_parallax_deg,
        max_reprojection_px=params.track_max_reprojection_px,
        spread=True,
        refit_growth=1.0,  # a point is fitted again when its track has doubled (a failed fit: +25 %)
    )


class VioDepth:
    def __init__(self, context: DepthContext, params: VioParams) -> None:
        seq = context.sequence
        if seq is None:
            raise InputError(
                "the 'vio' depth source runs on a visynth sequence (it reads the IMU stream): use "
                "`visynth sparsify SEQ --source vio`, `visynth vio SEQ`, `generate --sparse vio:N`, or a "
                "study on visynth sequences"
            )
        self.params = params
        self.name = context.name
        # no name (in-memory use, e.g. a study): the run's trajectory and report are kept here, not written
        self.out = Path(seq.root) / "vio" / context.name if context.name else None
        intr = seq.meta["intrinsics"]
        self.inputs = load_inputs(seq.root, context.K, seq.times, seq.poses, (int(intr["width"]), int(intr["height"])))
        if params.init == "gt" and self.inputs.truth is None:
            raise InputError(
                f"{seq.root}: --init gt needs the true IMU state (imu/imu0_gt.csv); use --init visual-inertial"
            )
        self.vio = Vio(self.inputs, params)
        if params.init == "visual-inertial":
            self._initialiser = VisualInertialInit(self.inputs, params)
        self.poses = np.full((len(seq.times), 4, 4), np.nan)
        self.keyframe = np.zeros(len(seq.times), bool)
        self.landmarks_per_frame = np.zeros(len(seq.times), np.int64)
        self.seconds = np.zeros(len(seq.times))
        self.depth_rows: list[np.ndarray] = []  # (estimated depth, true depth at the pixel, track age) per point
        self.bias_rows: list[tuple[int, np.ndarray, np.ndarray]] = []  # (frame, accel bias, gyro bias) at keyframes
        self.init_frame: int | None = None
        self.landmarks: dict[int, np.ndarray] = {}  # the VIO's landmarks after the last frame, by track id
        self.triangulator = track_triangulator(context.K, params) if params.triangulate_tracks else None
        self.points_from = {"landmark": 0, "triangulated": 0}  # where the kept points' depths came from

    def _for_vio(self, tracked: TrackedFrame) -> TrackedFrame:
        """The tracks the VIO itself sees: the first ``max_landmarks`` (trackers list their longest first)."""
        m = self.params.max_landmarks
        if len(tracked) <= m:
            return tracked
        return TrackedFrame(tracked.ids[:m], tracked.pixels[:m], tracked.ages[:m])

    def _true_state(self, frame: int) -> State:
        truth = self.inputs.truth
        T_world_imu = truth.poses[frame] @ self.inputs.T_cam_imu  # consistent with the camera poses exactly
        _, v, _, _ = truth.at(self.inputs.imu_time(frame))
        return State(T_world_imu, v, np.zeros(3), np.zeros(3))  # biases unknown: zero, as a real start

    def _record(self, est) -> None:
        self.poses[est.frame] = est.T_world_cam
        self.keyframe[est.frame] = est.keyframe
        self.seconds[est.frame] += est.seconds
        self.landmarks = est.landmarks
        if est.keyframe:
            s = self.vio.state
            self.bias_rows.append((est.frame, s.accel_bias.copy(), s.gyro_bias.copy()))

    def depths(self, frame_index: int, tracked, depth_gt: np.ndarray | None) -> PointDepths:
        n = len(tracked)
        seen = self._for_vio(tracked)  # the VIO sees these; every track gets a depth below
        if not self.vio.started:
            t0 = time.perf_counter()
            if self.params.init == "gt":
                est = self.vio.start(frame_index, seen, self._true_state(frame_index))
                self.init_frame = frame_index
                self._record(est)
            else:
                replay = self._initialiser.add(frame_index, seen)
                self.seconds[frame_index] += time.perf_counter() - t0
                if replay is None:
                    return PointDepths(np.zeros(n, np.float32), np.zeros(n, bool), {"initialising": n})
                (first, first_tracked, state), rest = replay
                self.init_frame = first
                self._record(self.vio.start(first, first_tracked, state))
                for f, tr in rest:  # the buffered frames again, now with a state (the last is this frame)
                    self._record(self.vio.process(f, tr))
        else:
            self._record(self.vio.process(frame_index, seen))
        landmarks = self.landmarks
        self.landmarks_per_frame[frame_index] = len(landmarks)
        T_cw = invert_pose(self.poses[frame_index])
        ids = tracked.ids.tolist()
        X = np.full((n, 3), np.nan)
        has = np.array([i in landmarks for i in ids], bool)
        if np.any(has):
            X[has] = np.array([landmarks[i] for i, h in zip(ids, has) if h])
        dropped: dict[str, int] = {}
        if self.triangulator is not None:
            live = tracked.live()  # held-back young tracks too: their depth is ready when they are reported
            self.triangulator.observe(frame_index, live.ids, live.pixels, self.poses[frame_index])
            for i in np.flatnonzero(~has):
                point, why = self.triangulator.point(ids[i])
                if point is None:
                    dropped[why] = dropped.get(why, 0) + 1
                else:
                    X[i] = point
        else:
            dropped["no_landmark"] = int(np.count_nonzero(~has))
        found = np.all(np.isfinite(X), axis=1)
        depth = np.zeros(n, np.float32)
        depth[found] = X[found] @ T_cw[2, :3] + T_cw[2, 3]  # z in the estimated camera frame
        kept = found & (depth >= self.params.min_depth_m) & (depth <= self.params.max_depth_m)
        depth[~kept] = 0.0
        dropped["behind"] = int(np.count_nonzero(found & ~kept))
        self.points_from["landmark"] += int(np.count_nonzero(kept & has))
        self.points_from["triangulated"] += int(np.count_nonzero(kept & ~has))
        if depth_gt is not None and np.any(kept):
            h, w = depth_gt.shape
            px = tracked.pixels[kept]
            r = np.clip(np.rint(px[:, 1]).astype(np.int64), 0, h - 1)
            c = np.clip(np.rint(px[:, 0]).astype(np.int64), 0, w - 1)
            self.depth_rows.append(np.column_stack([depth[kept], depth_gt[r, c], tracked.ages[kept]]))
        return PointDepths(depth, kept, dropped)

    def finish(self) -> None:
        report = build_report(self)
        self.report = report
        if self.out is None:
            return
        with atomic_path(self.out) as tmp:
            tmp.mkdir(parents=True)
            done = np.all(np.isfinite(self.poses.reshape(len(self.poses), -1)), axis=1)
            write_tum(tmp / "trajectory.tum", self.inputs.times[done], self.poses[done])
            (tmp / "report.json").write_text(json.dumps(report, indent=1) + "\n")
            plot_report(self, report, tmp / "report.png")


DEPTH_SOURCE = DepthSourceSpec(VioParams, VioDepth, needs_poses=False)
