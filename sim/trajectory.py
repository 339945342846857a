"""One continuous SE(3) trajectory that every sensor samples: a uniform cumulative cubic B-spline.

Position and rotation share one basis. With control poses (R_i, p_i) at times t0 + i*dt, the pose at time t
in segment i (u in [0, 1)) is

    p(t) = p_i + sum_{j=1..3} lam_j(u) (p_{i+j} - p_{i+j-1})
    R(t) = R_i  prod_{j=1..3} Exp(lam_j(u) d_j),        d_j = Log(R_{i+j-1}^T R_{i+j})

where lam_j are the cumulative cubic basis functions (below). Both are C2, so velocity, acceleration,
angular velocity and angular acceleration are continuous: what an IMU needs. Writing A_j = Exp(lam_j d_j)
and differentiating R_j = R_{j-1} A_j gives the body-frame rates by recursion (Sommer et al., "Efficient
derivative computation for cumulative B-splines on Lie groups", CVPR 2020), starting from w_0 = dw_0 = 0:

    w_j  = A_j^T w_{j-1}  + lam'_j d_j
    dw_j = A_j^T dw_{j-1} + lam''_j d_j + w_j x (lam'_j d_j)

(primes are time derivatives: d/du divided by dt). ``omega_body`` = w_3, ``alpha_body`` = dw_3.
The body is the camera, OpenCV axes; the world is z up (``sim.frames``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation, Slerp

from visynth.base.errors import InputError
from visynth.base.io import atomic_write
from visynth.imu_synth.kinematics import MotionSample
from visynth.sim.frames import make_pose

# Cumulative basis coefficients of the uniform cubic B-spline: lam(u) = C @ [1, u, u^2, u^3].
_C = np.array([[6.0, 0, 0, 0], [5, 3, -3, 1], [1, 3, 3, -2], [0, 0, 0, 1]]) / 6.0


def _basis(u: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """lam_j, d lam_j / dt, d2 lam_j / dt2 for j = 1..3; each (N, 3)."""
    one, zero = np.ones_like(u), np.zeros_like(u)
    powers = np.stack([one, u, u**2, u**3], axis=-1)
    d1 = np.stack([zero, one, 2 * u, 3 * u**2], axis=-1) / dt
    d2 = np.stack([zero, zero, 2 * one, 6 * u], axis=-1) / dt**2
    C = _C[1:]
    return powers @ C.T, d1 @ C.T, d2 @ C.T


def _skew_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.cross(a, b)


@dataclass(frozen=True)
class TrajectorySample(MotionSample):
    """The trajectory at N times (the fields of ``imu_synth.kinematics.MotionSample``: t, R_world_body,
    p_world, v_world, a_world, omega_body, alpha_body). Body = camera (OpenCV axes); world z up."""

    @property
    def T_world_cam(self) -> np.ndarray:
        return make_pose(self.R_world_body, self.p_world)


class SplineTrajectory:
    """A uniform cumulative cubic B-spline on SO(3) x R^3. Valid on [t_start, t_end]."""

    def __init__(self, t0: float, dt: float, positions: np.ndarray, quaternions_xyzw: np.ndarray):
        positions = np.asarray(positions, dtype=np.float64)
        quats = np.asarray(quaternions_xyzw, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) < 4:
            raise InputError(f"a spline needs at least 4 control positions (N,3), got shape {positions.shape}")
        if quats.shape != (len(positions), 4):
            raise InputError(f"control quaternions must be ({len(positions)}, 4), got {quats.shape}")
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"spline knot spacing dt must be positive, got {dt!r}")
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(quats))):
            raise InputError("spline control points must be finite")
        self.t0 = float(t0)
        self.dt = float(dt)
        self.positions = positions
        self.rotations = Rotation.from_quat(quats)
        self._R = self.rotations.as_matrix()
        # Relative rotation vectors between consecutive control rotations: d_k = Log(R_k^T R_{k+1}).
        self._d = (self.rotations[:-1].inv() * self.rotations[1:]).as_rotvec()
        self._dp = np.diff(positions, axis=0)

    @property
    def t_start(self) -> float:
        return self.t0 + self.dt

    @property
    def t_end(self) -> float:
        return self.t0 + (len(self.positions) - 2) * self.dt

    def knot_times(self) -> np.ndarray:
        return self.t0 + self.dt * np.arange(1, len(self.positions) - 1)

    def _segment(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        tol = 1e-9 * max(1.0, abs(self.t_end))
        if np.any(t < self.t_start - tol) or np.any(t > self.t_end + tol):
            raise InputError(
                f"trajectory evaluated at t in [{t.min():.6f}, {t.max():.6f}] s, outside its domain "
                f"[{self.t_start:.6f}, {self.t_end:.6f}] s"
            )
        s = (t - self.t0) / self.dt - 1.0
        i = np.clip(np.floor(s).astype(np.int64), 0, len(self.positions) - 4)
        return i, s - i

    def evaluate(self, t) -> TrajectorySample:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        i, u = self._segment(t)
        lam, dlam, ddlam = _basis(u, self.dt)
        p = self.positions[i].copy()
        v = np.zeros_like(p)
        a = np.zeros_like(p)
        R = self._R[i].copy()
        w = np.zeros_like(p)
        dw = np.zeros_like(p)
        for j in range(3):
            dp = self._dp[i + j]
            p += lam[:, j : j + 1] * dp
            v += dlam[:, j : j + 1] * dp
            a += ddlam[:, j : j + 1] * dp
            d = self._d[i + j]
            A = Rotation.from_rotvec(lam[:, j : j + 1] * d).as_matrix()
            At = np.swapaxes(A, 1, 2)
            R = R @ A
            wd = dlam[:, j : j + 1] * d
            w = np.einsum("nij,nj->ni", At, w) + wd
            dw = np.einsum("nij,nj->ni", At, dw) + ddlam[:, j : j + 1] * d + _skew_cross(w, wd)
        return TrajectorySample(t, R, p, v, a, w, dw)

    def poses(self, t) -> np.ndarray:
        """T_world_cam (N,4,4) at the given times."""
        return self.evaluate(t).T_world_cam

    # -- on disk -------------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "type": "uniform_cumulative_cubic_bspline_se3",
            "frame": "T_world_cam: world z-up, camera OpenCV; quaternions x y z w",
            "t0": self.t0,
            "dt": self.dt,
            "positions": self.positions.tolist(),
            "quaternions_xyzw": self.rotations.as_quat().tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "SplineTrajectory":
        try:
            if d["type"] != "uniform_cumulative_cubic_bspline_se3":
                raise InputError(f"trajectory type {d['type']!r} is not supported")
            return cls(d["t0"], d["dt"], np.asarray(d["positions"]), np.asarray(d["quaternions_xyzw"]))
        except (KeyError, TypeError) as e:
            raise InputError(f"trajectory description is malformed (missing or bad {e})") from None

    def save(self, path: str | os.PathLike) -> None:
        atomic_write(path, json.dumps(self.to_dict()))  # json writes floats with repr: exact round trip

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SplineTrajectory":
        path = Path(path)
        if not path.is_file():
            raise InputError(f"{path}: trajectory file not found")
        try:
            return cls.from_dict(json.loads(path.read_text()))
        except json.JSONDecodeError as e:
            raise InputError(f"{path}: not a trajectory JSON file ({e})") from None


def _basis_matrix(u: np.ndarray) -> np.ndarray:
    """Non-cumulative uniform cubic B-spline weights of the 4 control points of a segment, (N,4)."""
    lam = np.concatenate([np.ones((len(u), 1)), _basis(u, 1.0)[0], np.zeros((len(u), 1))], axis=1)
    return lam[:, :4] - lam[:, 1:]


def fit_spline(
    times: np.ndarray, T_world_cam: np.ndarray, dt: float | None = None, smoothing: float = 1e-6
) -> SplineTrajectory:
    """Fit a spline to timestamped poses (N,4,4): linear least squares for position, then Gauss-Newton
    (scipy least_squares, sparse Jacobian) on the rotation control points, started from slerp."""
    times = np.asarray(times, dtype=np.float64)
    T = np.asarray(T_world_cam, dtype=np.float64)
    if len(times) < 4 or T.shape != (len(times), 4, 4):
        raise InputError(f"fitting a trajectory needs at least 4 timestamped poses, got {len(times)}")
    if np.any(np.diff(times) <= 0):
        raise InputError("pose timestamps must increase strictly")
    if dt is None:
        dt = max(float(np.median(np.diff(times))) * 2.0, (times[-1] - times[0]) / 2000.0)
    n = int(np.ceil((times[-1] - times[0]) / dt - 1e-9)) + 3
    t0 = times[0] - dt
    s = (times - t0) / dt - 1.0
    seg = np.clip(np.floor(s).astype(np.int64), 0, n - 4)
    B = _basis_matrix(s - seg)
    A = np.zeros((len(times), n))
    for k in range(4):
        A[np.arange(len(times)), seg + k] += B[:, k]
    # A small second-difference penalty keeps control points without samples well defined.
    D2 = np.diff(np.eye(n), 2, axis=0) * np.sqrt(smoothing)
    positions = np.linalg.lstsq(np.vstack([A, D2]), np.vstack([T[:, :3, 3], np.zeros((n - 2, 3))]), rcond=None)[0]

    rots = Rotation.from_matrix(T[:, :3, :3])
    ctrl_t = np.clip(t0 + dt * np.arange(n), times[0], times[-1])
    init = Slerp(times, rots)(ctrl_t)
    target = rots

    def residual(x: np.ndarray) -> np.ndarray:
        q = (init * Rotation.from_rotvec(x.reshape(-1, 3))).as_quat()
        spline = SplineTrajectory(t0, dt, positions, q)
        R = Rotation.from_matrix(spline.evaluate(np.clip(times, spline.t_start, spline.t_end)).R_world_body)
        return np.concatenate([(R.inv() * target).as_rotvec().ravel(), np.sqrt(smoothing) * x])

    sparsity = lil_matrix((3 * len(times) + 3 * n, 3 * n), dtype=int)
    for r, i in enumerate(seg):
        sparsity[3 * r : 3 * r + 3, 3 * i : 3 * i + 12] = 1
    sparsity[3 * len(times) :, :] = np.eye(3 * n, dtype=int)
    sol = least_squares(residual, np.zeros(3 * n), jac_sparsity=sparsity, method="trf", x_scale=1.0)
    q = (init * Rotation.from_rotvec(sol.x.reshape(-1, 3))).as_quat()
    return SplineTrajectory(t0, dt, positions, q)
