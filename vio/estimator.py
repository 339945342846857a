"""The back end: a keyframe sliding-window visual-inertial smoother on GTSAM (iSAM2 with a fixed lag).

State per keyframe k: the IMU pose ``X(k)`` (T_world_imu), velocity ``V(k)`` and biases ``B(k)``; landmarks
``L(j)`` are explicit 3-D world points. Factors:

* ``CombinedImuFactor`` between consecutive keyframes (preintegrated with the trapezoid rule, see
  ``vio.inputs.ImuStream.integrate``; the bias random walk lives inside the factor);
* ``GenericProjectionFactorCal3_S2`` per keyframe observation, with ``body_P_sensor = T_imu_cam`` (so the
  camera-IMU extrinsics are exact, not folded into the poses) behind a Huber kernel;
* priors on the first state (and after a re-initialisation).

Keyframes: the mean track displacement since the last keyframe (scaled to VINS-Mono's 460 px focal length),
a share of lost tracks, or the time since the last keyframe. Between keyframes the pose is the IMU
prediction from the last keyframe's estimate. A track becomes a landmark once it has ``min_observations``
keyframe observations whose rays span ``min_parallax_deg``; it is triangulated from the current estimates.

Outliers: a new observation must pass a chi-square gate against the predicted camera (``gate_sigma_px``);
after the solve every new observation is tested again at ``pixel_sigma_px``. Failures are counted; a track
that fails ``max_landmark_outliers`` times is rejected (no more factors, no depth). Its earlier factors stay,
bounded by the Huber kernel: removing them could leave a landmark seen once, which no solver can place.

Failures: a solve that raises, or a state out of bounds (speed, biases, non-finite), is a divergence: it is
counted and the smoother restarts from the last good keyframe state, propagated by the IMU to now, with
fresh landmarks. A keyframe with fewer than ``min_landmarks`` observations after tracking had started
counts as tracking lost; the IMU carries the state until tracks return. Nothing here ends the run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from visynth.sim.frames import invert_pose
from visynth.vio.inputs import VioInputs
from visynth.vio.params import VioParams


@dataclass(frozen=True)
class State:
    """A navigation state: T_world_imu, world velocity, biases (accel, gyro)."""

    T_world_imu: np.ndarray
    velocity: np.ndarray
    accel_bias: np.ndarray
    gyro_bias: np.ndarray

    @property
    def nav(self) -> gtsam.NavState:
        return gtsam.NavState(gtsam.Pose3(self.T_world_imu), self.velocity)

    @property
    def bias(self) -> gtsam.imuBias.ConstantBias:
        return gtsam.imuBias.ConstantBias(self.accel_bias, self.gyro_bias)  # accelerometer first

    @classmethod
    def from_gtsam(cls, nav: gtsam.NavState, bias: gtsam.imuBias.ConstantBias) -> "State":
        return cls(
            nav.pose().matrix(),
            np.asarray(nav.velocity()),
            np.asarray(bias.accelerometer()),
            np.asarray(bias.gyroscope()),
        )


@dataclass(frozen=True)
class FrameEstimate:
    frame: int
    T_world_cam: np.ndarray | None  # None while the visual-inertial initialisation is still collecting frames
    keyframe: bool
    landmarks: dict[int, np.ndarray]  # track id -> world point: the landmarks in the window (read-only view)
    observed: int  # landmark observations added at this keyframe (0 between keyframes)
    seconds: float  # back-end time spent on this frame


@dataclass
class Counters:
    frames: int = 0
    keyframes: int = 0
    frames_without_tracks: int = 0
    landmarks_created: int = 0
    outliers_gate: int = 0
    outliers_after_solve: int = 0
    rejected_tracks: int = 0
    tracking_lost: int = 0
    divergences: int = 0
    failed_solves: int = 0
    reinitialisations: int = 0
    events: list[dict] = field(default_factory=list)  # what happened when (divergence, loss, re-init)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))


class Vio:
    """Feed frames in order: ``process(frame, tracked)``. Start with ``start(frame, tracked, state)``."""

    def __init__(self, inputs: VioInputs, params: VioParams) -> None:
        self.inputs = inputs
        self.params = params
        K = inputs.K
        self._cal = gtsam.Cal3_S2(K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2])
        self._K = K
        self._Kinv = np.linalg.inv(K)
        self._T_imu_cam = inputs.T_imu_cam
        self._body_P_cam = gtsam.Pose3(self._T_imu_cam)
        self._imu_params = inputs.imu.preintegration_params(params)
        self._pixel_noise = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(params.huber_k),
            gtsam.noiseModel.Isotropic.Sigma(2, params.pixel_sigma_px),
        )
        self.counters = Counters()
        self.started = False
        self._next_landmark = 0

    @property
    def state(self) -> State:
        """The newest keyframe's estimated state."""
        return self._state

    # --- set-up -------------------------------------------------------------------------------------

    def _new_smoother(self) -> None:
        isam = gtsam.ISAM2Params()
        isam.setRelinearizeThreshold(self.params.relinearize_threshold)
        isam.relinearizeSkip = 1
        isam.setFactorization(self.params.factorization)
        self._smoother = gtsam.IncrementalFixedLagSmoother(self.params.lag_s, isam)
        self._obs: dict[int, list[tuple[int, np.ndarray]]] = {}  # track id -> keyframe observations in the window
        self._lm_factors: dict[int, dict[int, int]] = {}  # track id -> {keyframe: projection factor's slot}
        self._kf_time: dict[int, float] = {}
        self._lm: dict[int, int] = {}  # track id -> landmark key in the smoother
        self._lm_pos: dict[int, np.ndarray] = {}
        self._kf_pose: dict[int, np.ndarray] = {}  # keyframe -> T_world_imu estimate (keyframes in the window)
        self._tracking = False

    def start(self, frame: int, tracked, state: State, sigma_scale: float = 1.0) -> FrameEstimate:
        """Begin (or begin again) at ``frame`` with ``state`` as the first keyframe."""
        t0 = time.perf_counter()
        self._new_smoother()
        if not self.started:
            self._strikes: dict[int, int] = {}
            self._rejected: set[int] = set()
            self._k = -1
        self.started = True
        self._k += 1
        k = self._k
        p = self.params
        graph = gtsam.NonlinearFactorGraph()
        s = sigma_scale
        pose_sigmas = np.r_[np.full(3, p.prior_rotation_rad * s), np.full(3, p.prior_position_m * s)]
        graph.add(
            gtsam.PriorFactorPose3(X(k), gtsam.Pose3(state.T_world_imu), gtsam.noiseModel.Diagonal.Sigmas(pose_sigmas))
        )
        graph.add(
            gtsam.PriorFactorVector(V(k), state.velocity, gtsam.noiseModel.Isotropic.Sigma(3, p.prior_velocity_m_s * s))
        )
        bias_sigmas = np.r_[np.full(3, p.prior_accel_bias), np.full(3, p.prior_gyro_bias)]
        graph.add(gtsam.PriorFactorConstantBias(B(k), state.bias, gtsam.noiseModel.Diagonal.Sigmas(bias_sigmas)))
        values = gtsam.Values()
        values.insert(X(k), gtsam.Pose3(state.T_world_imu))
        values.insert(V(k), state.velocity)
        values.insert(B(k), state.bias)
        t = self.inputs.imu_time(frame)
        self._smoother.update(graph, values, {X(k): t, V(k): t, B(k): t})
        self._state = state
        self._good = (frame, state)
        self._kf_frame, self._kf_t = frame, t
        self._kf_pose[k] = state.T_world_imu
        self._kf_time[k] = t
        self._reset_preintegration(t)
        self._kf_pixels = self._record(k, tracked)
        self.counters.keyframes += 1
        return self._estimate(frame, state.T_world_imu, True, 0, t0)

    def _reset_preintegration(self, t: float) -> None:
        self._pim = gtsam.PreintegratedCombinedMeasurements(self._imu_params, self._state.bias)
        self._pim_t = t

    def _record(self, k: int, tracked) -> dict[int, np.ndarray]:
        pixels = {}
        for track_id, uv in zip(tracked.ids.tolist(), tracked.pixels):
            if track_id in self._rejected:
                continue
            self._obs.setdefault(track_id, []).append((k, uv.copy()))
            pixels[track_id] = uv
        return pixels

    # --- per frame ----------------------------------------------------------------------------------

    def process(self, frame: int, tracked) -> FrameEstimate:
        t0 = time.perf_counter()
        c = self.counters
        c.frames += 1
        if len(tracked) == 0:
            c.frames_without_tracks += 1
        t = self.inputs.imu_time(frame)
        self.inputs.imu.integrate(self._pim, self._pim_t, t)
        self._pim_t = t
        predicted = self._pim.predict(self._state.nav, self._state.bias)
        T_pred = predicted.pose().matrix()
        if not self._is_keyframe(t, tracked):
            return self._estimate(frame, T_pred, False, 0, t0)
        try:
            result = self._add_keyframe(frame, t, tracked, predicted)
        except RuntimeError as e:  # gtsam's indeterminant-system and cheirality exceptions
            c.failed_solves += 1
            result = self._recover(frame, t, tracked, predicted, "failed solve: " + " ".join(str(e).split())[:160])
        return self._estimate(frame, result[0], True, result[1], t0)

    def _is_keyframe(self, t: float, tracked) -> bool:
        p = self.params
        dt = t - self._kf_t
        if dt >= p.keyframe_max_interval_s:
            return True
        if dt < p.keyframe_min_interval_s:
            return False
        common = [i for i, track_id in enumerate(tracked.ids.tolist()) if track_id in self._kf_pixels]
        if len(self._kf_pixels) and len(common) < p.keyframe_min_common * len(self._kf_pixels):
            return True
        if not common:
            return False
        before = np.array([self._kf_pixels[track_id] for track_id in tracked.ids[common].tolist()])
        shift = np.mean(np.linalg.norm(tracked.pixels[common] - before, axis=1)) * p.parallax_focal_px / self._K[0, 0]
        return bool(shift >= p.keyframe_parallax_px)

    def _camera(self, T_world_imu: np.ndarray) -> gtsam.PinholeCameraCal3_S2:
        return gtsam.PinholeCameraCal3_S2(gtsam.Pose3(T_world_imu @ self._T_imu_cam), self._cal)

    def _residuals2(self, T_world_imu: np.ndarray, points: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Squared reprojection errors (pixels^2) of world points (m,3) against pixels (m,2); inf behind the camera."""
        T_cw = invert_pose(T_world_imu @ self._T_imu_cam)
        q = points.reshape(-1, 3) @ T_cw[:3, :3].T + T_cw[:3, 3]
        out = np.full(len(q), np.inf)
        front = q[:, 2] > 1e-6
        proj = q[front] @ self._K.T
        out[front] = np.sum((proj[:, :2] / proj[:, 2:3] - uv.reshape(-1, 2)[front]) ** 2, axis=1)
        return out

    def _add_keyframe(self, frame: int, t: float, tracked, predicted: gtsam.NavState) -> tuple[np.ndarray, int]:
        p, c = self.params, self.counters
        k_prev, k = self._k, self._k + 1
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        graph.add(gtsam.CombinedImuFactor(X(k_prev), V(k_prev), X(k), V(k), B(k_prev), B(k), self._pim))
        T_pred = predicted.pose().matrix()
        values.insert(X(k), predicted.pose())
        values.insert(V(k), predicted.velocity())
        values.insert(B(k), self._state.bias)
        stamps = {X(k): t, V(k): t, B(k): t}
        slots: list[tuple[int, int] | None] = [None]  # (track id, keyframe) of each projection factor in graph
        self._kf_pose[k] = T_pred
        self._kf_time[k] = t
        pixels = self._record(k, tracked)
        gate2 = p.chi2_threshold * p.gate_sigma_px**2
        known = [i for i in pixels if i in self._lm]
        gated = {}
        if known:
            r2 = self._residuals2(
                T_pred, np.array([self._lm_pos[i] for i in known]), np.array([pixels[i] for i in known])
            )
            gated = dict(zip(known, r2 > gate2))
        added: list[tuple[int, np.ndarray]] = []
        for track_id, uv in pixels.items():
            if track_id in self._lm:
                if gated[track_id]:
                    c.outliers_gate += 1
                    self._strike(track_id)
                    continue
                graph.add(
                    gtsam.GenericProjectionFactorCal3_S2(
                        uv, self._pixel_noise, X(k), self._lm[track_id], self._cal, self._body_P_cam
                    )
                )
                slots.append((track_id, k))
                stamps[self._lm[track_id]] = t
                added.append((track_id, uv))
            else:
                point = self._triangulate(track_id)
                if point is None:
                    continue
                key = L(self._next_landmark)
                self._next_landmark += 1
                values.insert(key, point)
                stamps[key] = t
                for kk, obs_uv in self._obs[track_id]:
                    graph.add(
                        gtsam.GenericProjectionFactorCal3_S2(
                            obs_uv, self._pixel_noise, X(kk), key, self._cal, self._body_P_cam
                        )
                    )
                    slots.append((track_id, kk))
                self._lm[track_id] = key
                self._lm_pos[track_id] = point
                c.landmarks_created += 1
                added.append((track_id, uv))
        self._smoother.update(graph, values, stamps, self._factors_leaving(t, slots))
        for position, slot in zip(self._smoother.getISAM2Result().getNewFactorsIndices(), slots):
            if slot is not None:
                self._lm_factors.setdefault(slot[0], {})[slot[1]] = position
        for _ in range(p.iterations - 1):
            self._smoother.update()
        estimate = self._smoother.calculateEstimate()
        nav = gtsam.NavState(estimate.atPose3(X(k)), estimate.atVector(V(k)))
        bias = estimate.atConstantBias(B(k))
        state = State.from_gtsam(nav, bias)
        why = self._diverged(state)
        if why:
            return self._recover(frame, t, tracked, predicted, why)
        self._k = k
        self._state = state
        self._good = (frame, state)
        self._kf_frame, self._kf_t = frame, t
        self._kf_pixels = pixels
        c.keyframes += 1
        self._refresh(estimate)
        # chi-square test of this keyframe's observations at the solved state
        limit2 = p.chi2_threshold * p.pixel_sigma_px**2
        added = [(i, uv) for i, uv in added if i in self._lm_pos]
        observed = 0
        if added:
            r2 = self._residuals2(
                state.T_world_imu, np.array([self._lm_pos[i] for i, _ in added]), np.array([uv for _, uv in added])
            )
            for (track_id, _), bad in zip(added, r2 > limit2):
                if bad:
                    c.outliers_after_solve += 1
                    self._strike(track_id)
                else:
                    observed += 1
        if observed >= max(p.min_landmarks, 1):
            self._tracking = True
        elif self._tracking:
            self._tracking = False
            c.tracking_lost += 1
            c.events.append({"frame": frame, "event": "tracking_lost", "landmark_observations": observed})
        self._reset_preintegration(t)
        return state.T_world_imu, observed

    def _factors_leaving(self, t: float, slots) -> list[int]:
        """The projection factors on keyframes this update will marginalise, where dropping them is safe.

        Marginalising a keyframe together with its projection factors would tie every landmark it saw to the
        rest of the window in one dense factor; window after window the system fills in and each update costs
        the cube of all landmarks. So a landmark that keeps at least ``keep_observations`` observations on
        keyframes that stay loses its observations on the leaving ones (their information is given up, as
        VINS-Mono gives up its dropped frames'); only landmarks left with fewer are marginalised with them."""
        cutoff = t - self.params.lag_s
        leaving = {kk for kk, tk in self._kf_time.items() if tk <= cutoff}
        keep = self.params.keep_observations
        if not leaving or keep == 0:
            return []
        new = {}
        for slot in slots:
            if slot is not None:
                new[slot[0]] = new.get(slot[0], 0) + 1
        remove = []
        for track_id, factors in self._lm_factors.items():
            old = [kk for kk in factors if kk in leaving]
            if old and len(factors) - len(old) + new.get(track_id, 0) >= keep:
                remove += [factors.pop(kk) for kk in old]
        return remove

    def _strike(self, track_id: int) -> None:
        self._strikes[track_id] = self._strikes.get(track_id, 0) + 1
        if self._strikes[track_id] >= self.params.max_landmark_outliers and track_id not in self._rejected:
            self._rejected.add(track_id)
            self.counters.rejected_tracks += 1
            self._lm.pop(track_id, None)
            self._lm_pos.pop(track_id, None)
            self._obs.pop(track_id, None)

    def _refresh(self, estimate: gtsam.Values) -> None:
        """Landmark and keyframe estimates from the smoother; forget what it has marginalised."""
        for track_id in list(self._lm):
            key = self._lm[track_id]
            if estimate.exists(key):
                self._lm_pos[track_id] = np.asarray(estimate.atPoint3(key))
            else:
                del self._lm[track_id], self._lm_pos[track_id]
                self._lm_factors.pop(track_id, None)
        for kk in list(self._kf_pose):
            if estimate.exists(X(kk)):
                self._kf_pose[kk] = estimate.atPose3(X(kk)).matrix()
            else:
                del self._kf_pose[kk], self._kf_time[kk]
                for factors in self._lm_factors.values():  # marginalised with the keyframe: no longer removable
                    factors.pop(kk, None)
        for track_id in list(self._obs):
            kept = [(kk, uv) for kk, uv in self._obs[track_id] if kk in self._kf_pose]
            if kept:
                self._obs[track_id] = kept
            else:
                del self._obs[track_id]

    def _triangulate(self, track_id: int) -> np.ndarray | None:
        p = self.params
        obs = [(kk, uv) for kk, uv in self._obs.get(track_id, []) if kk in self._kf_pose]
        if len(obs) < p.min_observations:
            return None
        R_ic = self._T_imu_cam[:3, :3]
        ray_first = self._kf_pose[obs[0][0]][:3, :3] @ R_ic @ self._Kinv @ np.array([*obs[0][1], 1.0])
        ray_last = self._kf_pose[obs[-1][0]][:3, :3] @ R_ic @ self._Kinv @ np.array([*obs[-1][1], 1.0])
        if _rotation_between(ray_first, ray_last) < p.min_parallax_deg:  # (checked before any other work)
            return None
        cams = [self._kf_pose[kk] @ self._T_imu_cam for kk, _ in obs]
        try:
            point = np.asarray(
                gtsam.triangulatePoint3(
                    [gtsam.Pose3(T) for T in cams], self._cal, [uv for _, uv in obs], rank_tol=1e-9, optimize=True
                )
            ).reshape(3)
        except RuntimeError:
            return None
        limit2 = p.chi2_threshold * p.gate_sigma_px**2
        T_cw = invert_pose(np.array(cams))
        q = np.einsum("nij,j->ni", T_cw[:, :3, :3], point) + T_cw[:, :3, 3]
        if not np.all((q[:, 2] >= p.min_depth_m) & (q[:, 2] <= p.max_depth_m)):
            return None
        proj = q @ self._K.T
        if np.any(np.sum((proj[:, :2] / proj[:, 2:3] - np.array([uv for _, uv in obs])) ** 2, axis=1) > limit2):
            return None
        return point

    def _diverged(self, state: State) -> str:
        p = self.params
        if not (
            np.all(np.isfinite(state.T_world_imu))
            and np.all(np.isfinite(state.velocity))
            and np.all(np.isfinite(state.accel_bias))
            and np.all(np.isfinite(state.gyro_bias))
        ):
            return "non-finite state"
        if np.linalg.norm(state.velocity) > p.max_velocity_m_s:
            return f"speed {np.linalg.norm(state.velocity):.3g} m/s > {p.max_velocity_m_s}"
        if np.linalg.norm(state.accel_bias) > p.max_accel_bias:
            return f"accelerometer bias {np.linalg.norm(state.accel_bias):.3g} m/s^2 > {p.max_accel_bias}"
        if np.linalg.norm(state.gyro_bias) > p.max_gyro_bias:
            return f"gyroscope bias {np.linalg.norm(state.gyro_bias):.3g} rad/s > {p.max_gyro_bias}"
        return ""

    def _recover(self, frame: int, t: float, tracked, predicted: gtsam.NavState, why: str) -> tuple[np.ndarray, int]:
        """Restart from the last good keyframe state, carried to now by the IMU, with loose priors."""
        c = self.counters
        if not why.startswith("failed solve"):
            c.divergences += 1
        c.reinitialisations += 1
        good_frame, good = self._good
        state = State(predicted.pose().matrix(), np.asarray(predicted.velocity()), good.accel_bias, good.gyro_bias)
        if self._diverged(state):  # the prediction itself is unusable: hold the last good pose
            state = State(good.T_world_imu, np.zeros(3), good.accel_bias, good.gyro_bias)
        c.events.append({"frame": frame, "event": "reinitialised", "why": why, "from_frame": good_frame})
        self._state = state
        self.start(frame, tracked, state, sigma_scale=10.0)
        return state.T_world_imu, 0

    def _estimate(self, frame: int, T_world_imu: np.ndarray, keyframe: bool, observed: int, t0: float) -> FrameEstimate:
        return FrameEstimate(
            frame, T_world_imu @ self._T_imu_cam, keyframe, self._lm_pos, observed, time.perf_counter() - t0
        )
