"""``--init visual-inertial``: start the VIO from nothing (VINS-Mono's initialisation, in its three steps).

1. **Visual SfM, up to scale**, over the frames of the first ``init_window_s``: the relative pose of the first
   and the last keyframe from the essential matrix (OpenCV RANSAC, then ``recoverPose``), points triangulated,
   the keyframes between them by PnP (RANSAC), then a bundle adjustment (GTSAM Levenberg-Marquardt, the first
   camera fixed and the first-to-last distance held at 1 by a range factor, which fixes the gauge).
2. **Gyroscope bias** from the SfM rotations against the preintegrated IMU rotations (one Gauss-Newton step on
   Log(dR_ij(b)^T R_i^T R_j), its Jacobian by finite differences of the preintegration).
3. **Linear alignment** of the up-to-scale camera positions with the preintegrated IMU: one linear least-squares
   problem in the metric scale, gravity in the first camera's frame and every keyframe's velocity (the camera-
   IMU lever arm included), then gravity's magnitude is imposed by re-solving on its 2-D tangent space
   (VINS-Mono's RefineGravity).

The world is then turned so that gravity points along -z (its yaw and origin are the first camera's: the
report aligns trajectories before comparing). The VIO starts at the first buffered frame with that state and
replays the buffered frames. If the SfM or the alignment fails (too little parallax, too few points, a
negative scale), the window slides on and it tries again on later frames.
"""

from __future__ import annotations

import cv2
import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X
from scipy.spatial.transform import Rotation

from visynth.sim.frames import invert_pose, make_pose
from visynth.vio.estimator import State
from visynth.vio.inputs import VioInputs
from visynth.vio.params import VioParams


class VisualInertialInit:
    def __init__(self, inputs: VioInputs, params: VioParams) -> None:
        self.inputs = inputs
        self.params = params
        self.buffer: list[tuple[int, object]] = []
        self.attempts = 0
        self.last_failure = ""

    def add(self, frame: int, tracked):
        """Buffer a frame; once the window is full, try to initialise. Returns None, or
        ((first frame, its tracks, its state), [(frame, tracks) to replay])."""
        self.buffer.append((frame, tracked))
        t = self.inputs.times
        span = t[frame] - t[self.buffer[0][0]]
        if span < self.params.init_window_s:
            return None
        self.attempts += 1
        state = self._try()
        if state is None:
            self.buffer = self.buffer[max(1, len(self.buffer) // 4) :]  # slide on and try again later
            return None
        first = self.buffer[0]
        return (first[0], first[1], state), self.buffer[1:]

    # --- 1. SfM -------------------------------------------------------------------------------------

    def _keyframes(self) -> list[int]:
        """Buffer indices roughly every 0.1 s (more views than needed only slow the BA)."""
        t = self.inputs.times
        chosen = [0]
        for i, (f, _) in enumerate(self.buffer[1:], 1):
            if t[f] - t[self.buffer[chosen[-1]][0]] >= 0.1:
                chosen.append(i)
        if chosen[-1] != len(self.buffer) - 1:
            chosen.append(len(self.buffer) - 1)
        return chosen

    def _sfm(self, kfs: list[int]):
        """Camera poses T_c0_ck (first camera = identity, |c_last| = 1) and world points, or None."""
        p, K = self.params, self.inputs.K
        Kinv = np.linalg.inv(K)
        obs = [dict(zip(self.buffer[i][1].ids.tolist(), self.buffer[i][1].pixels)) for i in kfs]
        # the SfM spans the first keyframe and the latest one that still shares init_min_points tracks with it
        last = max((j for j in range(1, len(kfs)) if len(set(obs[0]) & set(obs[j])) >= p.init_min_points), default=0)
        if last < 2:
            self.last_failure = f"fewer than init_min_points ({p.init_min_points}) tracks last over 3 keyframes"
            return None
        del kfs[last + 1 :], obs[last + 1 :]
        common = sorted(set(obs[0]) & set(obs[-1]))
        a = np.array([obs[0][i] for i in common])
        b = np.array([obs[-1][i] for i in common])
        ra = np.column_stack([a, np.ones(len(a))]) @ Kinv.T
        rb = np.column_stack([b, np.ones(len(b))]) @ Kinv.T
        E, mask = cv2.findEssentialMat(a, b, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
        if E is None or E.shape != (3, 3):
            self.last_failure = "no essential matrix"
            return None
        _, R, t, mask = cv2.recoverPose(E, a, b, K, mask=mask)
        inl = mask.ravel() > 0
        # rays of the last camera rotated into the first: the parallax the SfM rests on
        angles = np.degrees(np.arccos(np.clip(np.sum(_unit(ra) * _unit(rb @ R), axis=1), -1, 1)))
        if inl.sum() < p.init_min_points or np.median(angles[inl]) < p.init_min_parallax_deg:
            self.last_failure = (
                f"parallax {np.median(angles[inl]) if inl.any() else 0:.2f} deg, {int(inl.sum())} inliers"
            )
            return None
        # cv2: x_last = R x_first + t  ->  T_c0_clast = inv([R t])
        poses = {0: np.eye(4), len(kfs) - 1: invert_pose(make_pose(R, t.ravel()))}
        points = self._triangulate(obs, poses, 0, len(kfs) - 1, [c for c, ok in zip(common, inl) if ok])
        for j in range(1, len(kfs) - 1):
            ids = [i for i in obs[j] if i in points]
            if len(ids) < 8:
                self.last_failure = f"keyframe {j} sees {len(ids)} triangulated points"
                return None
            ok, rvec, tvec, inliers = cv2.solvePnPRansac(
                np.array([points[i] for i in ids]),
                np.array([obs[j][i] for i in ids]),
                K,
                None,
                reprojectionError=2.0,
                flags=cv2.SOLVEPNP_ITERATIVE,
            )
            if not ok or inliers is None or len(inliers) < 8:
                self.last_failure = f"PnP failed on keyframe {j}"
                return None
            poses[j] = invert_pose(make_pose(cv2.Rodrigues(rvec)[0], tvec.ravel()))
            for i, X_ in self._triangulate(
                obs, poses, 0, j, [i for i in obs[j] if i in obs[0] and i not in points]
            ).items():
                points[i] = X_
        return self._bundle_adjust(obs, poses, points, len(kfs) - 1)

    def _triangulate(self, obs, poses, i, j, ids) -> dict[int, np.ndarray]:
        K = self.inputs.K
        P = [K @ invert_pose(poses[k])[:3] for k in (i, j)]
        if not ids:
            return {}
        a = np.array([obs[i][x] for x in ids]).T
        b = np.array([obs[j][x] for x in ids]).T
        Xh = cv2.triangulatePoints(P[0], P[1], a, b)
        Xw = (Xh[:3] / Xh[3]).T
        out = {}
        for x, X_ in zip(ids, Xw):
            if all((invert_pose(poses[k])[:3, :3] @ X_ + invert_pose(poses[k])[:3, 3])[2] > 0 for k in (i, j)):
                out[x] = X_
        return out

    def _bundle_adjust(self, obs, poses, points, last):
        K = self.inputs.K
        cal = gtsam.Cal3_S2(K[0, 0], K[1, 1], K[0, 1], K[0, 2], K[1, 2])
        noise = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(1.345), gtsam.noiseModel.Isotropic.Sigma(2, 1.0)
        )
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        keys = {x: n for n, x in enumerate(sorted(points))}
        for k, T in poses.items():
            values.insert(X(k), gtsam.Pose3(T))
        for x, n in keys.items():
            values.insert(L(n), points[x])
            for k in poses:
                if x in obs[k]:
                    graph.add(gtsam.GenericProjectionFactorCal3_S2(obs[k][x], noise, X(k), L(n), cal))
        graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
        graph.add(gtsam.RangeFactorPose3(X(0), X(last), 1.0, gtsam.noiseModel.Isotropic.Sigma(1, 1e-6)))
        try:
            result = gtsam.LevenbergMarquardtOptimizer(graph, values).optimize()
        except RuntimeError as e:
            self.last_failure = "bundle adjustment failed: " + " ".join(str(e).split())[:80]
            return None
        return {k: result.atPose3(X(k)).matrix() for k in poses}

    # --- 2 + 3. IMU alignment -------------------------------------------------------------------------

    def _preintegrate(self, t0: float, t1: float, gyro_bias: np.ndarray) -> gtsam.PreintegratedImuMeasurements:
        params = gtsam.PreintegrationParams.MakeSharedU(self.inputs.imu.params.extras.gravity)
        params.setAccelerometerCovariance(np.eye(3) * 1e-4)
        params.setGyroscopeCovariance(np.eye(3) * 1e-6)
        params.setIntegrationCovariance(np.eye(3) * 1e-8)
        pim = gtsam.PreintegratedImuMeasurements(params, gtsam.imuBias.ConstantBias(np.zeros(3), gyro_bias))
        self.inputs.imu.integrate(pim, t0, t1)
        return pim

    def _try(self) -> State | None:
        kfs = self._keyframes()
        poses = self._sfm(kfs)  # (shortens kfs to the span the SfM used)
        if poses is None:
            return None
        inputs = self.inputs
        frames = [self.buffer[i][0] for i in kfs]
        t = [inputs.imu_time(f) for f in frames]
        T_ci = inputs.T_cam_imu
        R_b = [poses[k][:3, :3] @ T_ci[:3, :3] for k in range(len(kfs))]  # IMU axes in the c0 frame
        # gyro bias: r_ij(b) = Log(dR_ij(b)^T R_bi^T R_bj)
        bg = np.zeros(3)
        for _ in range(2):
            rows, rhs = [], []
            for i in range(len(kfs) - 1):

                def resid(b):
                    dR = self._preintegrate(t[i], t[i + 1], b).deltaRij().matrix()
                    return Rotation.from_matrix(dR.T @ R_b[i].T @ R_b[i + 1]).as_rotvec()

                r0 = resid(bg)
                J = np.column_stack([(resid(bg + 1e-4 * e) - r0) / 1e-4 for e in np.eye(3)])
                rows.append(J)
                rhs.append(-r0)
            bg = bg + np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
        pims = [self._preintegrate(t[i], t[i + 1], bg) for i in range(len(kfs) - 1)]
        G = inputs.imu.params.extras.gravity
        solution = self._align(poses, R_b, pims, None)
        if solution is None:
            return None
        v, g, s = solution
        for _ in range(4):  # impose |g| = G on the tangent plane of the current direction
            solution = self._align(poses, R_b, pims, G * g / np.linalg.norm(g))
            if solution is None:
                return None
            v, g, s = solution
        if not (s > 0 and np.isfinite(s)):
            self.last_failure = f"scale {s:.3g} is not positive"
            return None
        # world: gravity along -z
        R_wc0 = Rotation.align_vectors([[0.0, 0.0, -1.0]], [g / np.linalg.norm(g)])[0].as_matrix()
        T0 = poses[0] @ T_ci
        T_world_imu = make_pose(R_wc0 @ T0[:3, :3], R_wc0 @ (s * poses[0][:3, 3] + poses[0][:3, :3] @ T_ci[:3, 3]))
        self.scale, self.gravity_c0, self.gyro_bias = s, g, bg
        return State(T_world_imu, R_wc0 @ v[0], np.zeros(3), bg)

    def _align(self, poses, R_b, pims, g_ref):
        """Least squares in (v_0..v_n, g or its 2-D tangent correction, s), all in the first camera's frame."""
        n = len(poses)
        t_ci = self.inputs.T_cam_imu[:3, 3]
        ng = 3 if g_ref is None else 2
        cols = 3 * n + ng + 1
        if g_ref is not None:
            gdir = g_ref / np.linalg.norm(g_ref)
            b1 = np.cross(gdir, [1.0, 0, 0] if abs(gdir[0]) < 0.9 else [0, 0, 1.0])
            b1 /= np.linalg.norm(b1)
            Bt = np.column_stack([b1, np.cross(gdir, b1)])
        A, y = [], []
        for k, pim in enumerate(pims):
            dt = pim.deltaTij()
            c_k, c_j = poses[k][:3, 3], poses[k + 1][:3, 3]
            Rc_k, Rc_j = poses[k][:3, :3], poses[k + 1][:3, :3]
            # position: s (c_j - c_k) - v_k dt - 1/2 g dt^2 = R_bk dp + Rc_k t_ci - Rc_j t_ci
            row = np.zeros((3, cols))
            row[:, 3 * k : 3 * k + 3] = -dt * np.eye(3)
            gblock = -0.5 * dt**2 * (np.eye(3) if g_ref is None else Bt)
            row[:, 3 * n : 3 * n + ng] = gblock
            row[:, -1] = c_j - c_k
            rhs = R_b[k] @ pim.deltaPij() + Rc_k @ t_ci - Rc_j @ t_ci
            if g_ref is not None:
                rhs = rhs + 0.5 * dt**2 * g_ref
            A.append(row)
            y.append(rhs)
            # velocity: v_j - v_k - g dt = R_bk dv
            row = np.zeros((3, cols))
            row[:, 3 * k : 3 * k + 3] = -np.eye(3)
            row[:, 3 * (k + 1) : 3 * (k + 1) + 3] = np.eye(3)
            row[:, 3 * n : 3 * n + ng] = -dt * (np.eye(3) if g_ref is None else Bt)
            rhs = R_b[k] @ pim.deltaVij()
            if g_ref is not None:
                rhs = rhs + dt * g_ref
            A.append(row)
            y.append(rhs)
        x = np.linalg.lstsq(np.vstack(A), np.concatenate(y), rcond=None)[0]
        v = x[: 3 * n].reshape(n, 3)
        g = x[3 * n : 3 * n + 3] if g_ref is None else g_ref + Bt @ x[3 * n : 3 * n + 2]
        return v, g, float(x[-1])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)
