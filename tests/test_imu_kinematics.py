"""Ideal IMU kinematics against analytic motions, and GTSAM preintegration of the ideal IMU."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visynth.imu_synth import ImuInputError, MotionSource, simulate_imu
from visynth.imu_synth.check import ImuStates, check_recording, preintegration_errors
from visynth.imu_synth.kinematics import MotionSample as Sample

G = 9.80665


# Camera looking along world +y, level: camera x -> world +x, camera y (down) -> world -z, z -> +y.
R_LEVEL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _rz(angle: np.ndarray) -> np.ndarray:
    return Rotation.from_euler("z", np.asarray(angle, dtype=float).reshape(-1, 1)).as_matrix()


class CircleMotion:
    """Camera on a horizontal circle (radius rho, height h) at constant speed, yawing with the circle."""

    def __init__(self, rho=2.0, rate=0.7, height=1.5, duration=3.0):
        self.rho, self.w, self.h = rho, rate, height
        self.t_start, self.t_end = 0.0, duration

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        n, c, s = len(t), np.cos(self.w * t), np.sin(self.w * t)
        zeros = np.zeros(n)
        return Sample(
            t=t,
            R_world_body=_rz(self.w * t) @ R_LEVEL,
            p_world=np.stack([self.rho * c, self.rho * s, np.full(n, self.h)], axis=1),
            v_world=self.rho * self.w * np.stack([-s, c, zeros], axis=1),
            a_world=-self.rho * self.w**2 * np.stack([c, s, zeros], axis=1),
            omega_body=np.tile(R_LEVEL.T @ [0.0, 0.0, self.w], (n, 1)),
            alpha_body=np.zeros((n, 3)),
        )


def _sines(t, amplitude, frequency, phase):
    """Sum of sinusoids and its first two derivatives; arrays (terms,) broadcast against t (N,)."""
    w = 2 * np.pi * np.asarray(frequency)[None, :]
    arg = w * t[:, None] + np.asarray(phase)[None, :]
    a = np.asarray(amplitude)[None, :]
    return (a * np.sin(arg)).sum(1), (a * w * np.cos(arg)).sum(1), (-a * w**2 * np.sin(arg)).sum(1)


class SinusoidMotion:
    """Smooth 6-DoF motion: position and yaw/pitch/roll angles are sums of sinusoids, exact derivatives.

    R_world_cam = R_LEVEL_BASE · Rz(yaw) Ry(pitch) Rx(roll) (angles about camera-frame axes, applied in
    that order), so ω_body = (Ry Rx)ᵀ e_z ψ' + Rxᵀ e_y θ' + e_x φ', and α follows by the product rule.
    """

    def __init__(self, position_terms, angle_terms, duration=2.0):
        self.position_terms = position_terms  # per world axis: (amplitudes, frequencies, phases)
        self.angle_terms = angle_terms  # yaw, pitch, roll
        self.t_start, self.t_end = 0.0, duration

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        p, v, a = (np.stack(k, axis=1) for k in zip(*(_sines(t, *terms) for terms in self.position_terms)))
        (psi, dpsi, ddpsi), (theta, dtheta, ddtheta), (phi, dphi, ddphi) = (
            _sines(t, *terms) for terms in self.angle_terms
        )
        Rz = Rotation.from_euler("z", psi[:, None]).as_matrix()
        Ry = Rotation.from_euler("y", theta[:, None]).as_matrix()
        Rx = Rotation.from_euler("x", phi[:, None]).as_matrix()
        ex, ey, ez = np.eye(3)
        u1 = np.einsum("nji,j->ni", Ry @ Rx, ez)  # (Ry Rx)ᵀ e_z
        u2 = np.einsum("nji,j->ni", Rx, ey)  # Rxᵀ e_y
        u3 = np.tile(ex, (len(t), 1))
        omega = u1 * dpsi[:, None] + u2 * dtheta[:, None] + u3 * dphi[:, None]
        wx = u3 * dphi[:, None]
        R2t_ez = np.einsum("nji,j->ni", Ry, ez)
        du1 = -np.cross(wx, u1) + np.einsum("nji,nj->ni", Rx, -np.cross(ey * dtheta[:, None], R2t_ez))
        du2 = -np.cross(wx, u2)
        alpha = (
            u1 * ddpsi[:, None]
            + du1 * dpsi[:, None]
            + u2 * ddtheta[:, None]
            + du2 * dtheta[:, None]
            + u3 * ddphi[:, None]
        )
        return Sample(t, R_LEVEL @ Rz @ Ry @ Rx, p, v, a, omega, alpha)


def handheld_motion(duration=2.0):
    """Walking-pace hand motion: tens of cm, about 1 Hz; rotations of about 0.1-0.3 rad."""
    return SinusoidMotion(
        position_terms=[
            ([0.30, 0.04], [0.35, 1.3], [0.0, 0.4]),
            ([0.20, 0.03], [0.25, 1.1], [1.0, 2.0]),
            ([0.05, 0.02], [0.9, 1.7], [0.3, 0.1]),
        ],
        angle_terms=[
            ([0.30, 0.05], [0.2, 0.9], [0.2, 0.0]),
            ([0.10, 0.03], [0.5, 1.2], [1.0, 0.5]),
            ([0.08, 0.02], [0.4, 1.5], [0.0, 2.5]),
        ],
        duration=duration,
    )


def drone_motion(duration=2.0):
    """Faster, smoother translation (metres at a fraction of a Hz), a steady yaw sweep, small tilts."""
    return SinusoidMotion(
        position_terms=[
            ([2.0, 0.1], [0.15, 0.6], [0.0, 1.0]),
            ([1.5, 0.1], [0.12, 0.5], [1.5, 0.0]),
            ([0.3], [0.2], [0.7]),
        ],
        angle_terms=[([1.0], [0.08], [0.0]), ([0.06, 0.02], [0.3, 1.0], [0.0, 1.0]), ([0.06], [0.35], [2.0])],
        duration=duration,
    )


def t_cam_imu_with_lever_arm():
    """A D435i-like mount: IMU axes turned against the camera's, 6-22 cm off its optical centre."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.4, -1.1, 2.0]).as_matrix()
    T[:3, 3] = [0.12, -0.06, 0.22]
    return T


def test_motion_sources_satisfy_the_protocol():
    assert isinstance(CircleMotion(), MotionSource)
    assert isinstance(handheld_motion(), MotionSource)


@pytest.mark.parametrize("make_motion", [handheld_motion, drone_motion])
def test_sinusoid_motion_derivatives_match_finite_differences(make_motion):
    # The test fixture itself must be right for the GTSAM test to mean anything.
    motion, h = make_motion(), 1e-5
    t = np.linspace(0.2, 1.8, 9)
    s, s_plus, s_minus = motion.evaluate(t), motion.evaluate(t + h), motion.evaluate(t - h)
    np.testing.assert_allclose((s_plus.p_world - s_minus.p_world) / (2 * h), s.v_world, atol=1e-8)
    np.testing.assert_allclose((s_plus.v_world - s_minus.v_world) / (2 * h), s.a_world, atol=1e-7)
    delta = np.einsum("nji,njk->nik", s_minus.R_world_body, s_plus.R_world_body)
    np.testing.assert_allclose(Rotation.from_matrix(delta).as_rotvec() / (2 * h), s.omega_body, atol=1e-8)
    np.testing.assert_allclose((s_plus.omega_body - s_minus.omega_body) / (2 * h), s.alpha_body, atol=1e-7)


@pytest.mark.parametrize("with_extrinsics", [False, True])
def test_circle_gives_analytic_gyro_and_specific_force(with_extrinsics):
    motion = CircleMotion()
    T = t_cam_imu_with_lever_arm() if with_extrinsics else np.eye(4)
    R_ci, r = T[:3, :3], T[:3, 3]
    rec = simulate_imu(motion, T, rate_hz=400.0, params="ideal")
    t = rec.timestamps

    # The whole rigid body turns about the world z axis through the circle's centre, so the IMU origin
    # moves on its own circle: p_i(t) = Rz(wt) q, q = p_cam(0) + R_LEVEL r; a_i = -w^2 (x, y, 0).
    q = np.array([motion.rho, 0.0, motion.h]) + R_LEVEL @ r
    p_i = np.einsum("nij,j->ni", _rz(motion.w * t), q)
    a_i = -(motion.w**2) * p_i * [1.0, 1.0, 0.0]
    R_wi = _rz(motion.w * t) @ R_LEVEL @ R_ci
    expected_force = np.einsum("nji,nj->ni", R_wi, a_i - [0.0, 0.0, -G])
    expected_gyro = R_ci.T @ R_LEVEL.T @ [0.0, 0.0, motion.w]

    assert len(rec) == 3 * 400 + 1
    np.testing.assert_allclose(rec.gyro, np.tile(expected_gyro, (len(t), 1)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.accel, expected_force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.truth.p_world_imu, p_i, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.truth.v_world_imu, np.cross([0.0, 0.0, motion.w], p_i), rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.truth.R_world_imu, R_wi, rtol=0, atol=1e-12)
    # Ideal sensor: no bias at all.
    assert not rec.truth.gyro_bias.any() and not rec.truth.accel_bias.any()


def test_static_level_camera_reads_gravity_upwards():
    class Still:
        t_start, t_end = 0.0, 0.1

        def evaluate(self, t):
            n = len(t)
            return Sample(
                t,
                np.tile(R_LEVEL, (n, 1, 1)),
                np.zeros((n, 3)),
                np.zeros((n, 3)),
                np.zeros((n, 3)),
                np.zeros((n, 3)),
                np.zeros((n, 3)),
            )

    rec = simulate_imu(Still(), rate_hz=100.0)
    # Specific force points up (world +z) = camera -y (OpenCV y is down).
    np.testing.assert_allclose(rec.accel, np.tile([0.0, -G, 0.0], (len(rec), 1)), atol=1e-12)
    np.testing.assert_allclose(rec.gyro, 0.0, atol=0)


def test_imu_truth_composed_with_extrinsics_gives_camera_pose():
    motion, T = handheld_motion(), t_cam_imu_with_lever_arm()
    rec = simulate_imu(motion, T, rate_hz=200.0)
    cam = motion.evaluate(rec.truth.t_cam)
    # T_world_cam = T_world_imu · T_cam_imu^-1
    R_wc = rec.truth.R_world_imu @ T[:3, :3].T
    p_wc = rec.truth.p_world_imu - np.einsum("nij,j->ni", R_wc, T[:3, 3])
    np.testing.assert_allclose(R_wc, cam.R_world_body, atol=1e-12)
    np.testing.assert_allclose(p_wc, cam.p_world, atol=1e-12)


def test_time_shift_follows_kalibr_convention():
    # t_imu = t_cam + shift: what the IMU stamps t was measured at camera time t - shift.
    motion, rate = handheld_motion(), 400.0
    shift = 7 / rate
    plain = simulate_imu(motion, rate_hz=rate)
    shifted = simulate_imu(motion, rate_hz=rate, time_shift_s=shift)
    np.testing.assert_allclose(shifted.timestamps[0], plain.timestamps[0] + shift, atol=1e-12)
    np.testing.assert_allclose(shifted.truth.t_cam, shifted.timestamps - shift, atol=1e-12)
    # Same camera instants, stamps moved by the shift, measurements identical.
    np.testing.assert_allclose(shifted.timestamps - shift, plain.timestamps, atol=1e-12)
    np.testing.assert_allclose(shifted.gyro, plain.gyro, atol=1e-12)
    np.testing.assert_allclose(shifted.accel, plain.accel, atol=1e-12)
    # A shift that is not a whole number of samples keeps the IMU's own grid, k / rate.
    odd = simulate_imu(motion, rate_hz=rate, time_shift_s=0.0031)
    k = odd.timestamps * rate
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    assert odd.truth.t_cam[0] >= motion.t_start and odd.truth.t_cam[-1] <= motion.t_end
    np.testing.assert_allclose(odd.truth.t_cam, odd.timestamps - 0.0031, atol=1e-12)


def _preintegration_error(motion, rate):
    T = t_cam_imu_with_lever_arm()
    rec = simulate_imu(motion, T, rate_hz=rate, params="ideal")
    frames = np.arange(0.0, motion.t_end - 1e-9, 0.1)
    errors = check_recording(rec, frames, frames + 0.1)
    assert len(errors.rotation_rad) == len(frames)
    np.testing.assert_allclose(errors.t_end - errors.t_start, 0.1, atol=1e-9)
    return errors.rotation_rad.max(), errors.position_m.max()


@pytest.mark.parametrize("make_motion", [handheld_motion, drone_motion])
def test_gtsam_preintegration_error_falls_as_one_over_rate(make_motion):
    motion = make_motion()
    rates = [200.0, 400.0, 800.0, 1600.0]
    rot, pos = zip(*(_preintegration_error(motion, rate) for rate in rates))
    assert rot[1] < 1e-3 and pos[1] < 1e-3, (rot, pos)
    for coarse, fine in zip(range(3), range(1, 4)):
        # GTSAM holds each sample over its period: first-order error, halved when the rate doubles.
        assert 1.8 < rot[coarse] / rot[fine] < 2.2, rot
        assert 1.8 < pos[coarse] / pos[fine] < 2.2, pos


def test_lever_arm_matters_to_preintegration():
    # Dropping the lever-arm terms (simulate with the rotation only, compare against the lever-arm
    # truth) must break preintegration: the check is sensitive to what it validates.
    motion = handheld_motion()
    T = t_cam_imu_with_lever_arm()
    no_lever = T.copy()
    no_lever[:3, 3] = 0.0
    right = simulate_imu(motion, T, rate_hz=800.0)
    wrong = simulate_imu(motion, no_lever, rate_hz=800.0)

    t = right.truth
    states = ImuStates(t.R_world_imu, t.p_world_imu, t.v_world_imu, t.gyro_bias, t.accel_bias)
    frames = np.arange(0.0, 1.9, 0.1)
    good = preintegration_errors(t.t_imu, right.gyro, right.accel, states, frames, frames + 0.1)
    bad = preintegration_errors(t.t_imu, wrong.gyro, wrong.accel, states, frames, frames + 0.1)
    assert bad.position_m.max() > 20 * good.position_m.max()


@pytest.mark.parametrize("rate", [0.0, -400.0, float("nan"), float("inf")])
def test_bad_rate_is_an_input_error(rate):
    with pytest.raises(ImuInputError, match="rate"):
        simulate_imu(CircleMotion(), rate_hz=rate)


def test_bad_extrinsics_and_span_are_input_errors():
    bad = np.eye(4)
    bad[:3, :3] *= 2.0
    with pytest.raises(ImuInputError, match="T_cam_imu"):
        simulate_imu(CircleMotion(), bad)
    with pytest.raises(ImuInputError, match="T_cam_imu"):
        simulate_imu(CircleMotion(), np.eye(3))
    with pytest.raises(ImuInputError, match="outside"):
        simulate_imu(CircleMotion(duration=1.0), t_end=2.0)
    with pytest.raises(ImuInputError, match="t_start < t_end"):
        simulate_imu(CircleMotion(), t_start=1.0, t_end=0.5)
