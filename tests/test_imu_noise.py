"""Noise model statistics, stream independence, determinism, extras, and Allan-deviation recovery."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from visynth.imu_synth import ImuExtras, ImuInputError, ImuParams, NoiseStreams, load_imu_params, simulate_imu
from visynth.imu_synth.allan import allan_deviation, fit_allan
from visynth.imu_synth.kinematics import MotionSample as Sample
from visynth.imu_synth.noise import NoiseProcess, apply_noise

G = 9.80665


class Still:
    """A camera at rest with identity orientation (camera axes = world axes), optionally spinning."""

    def __init__(self, duration, omega=(0.0, 0.0, 0.0)):
        self.t_start, self.t_end = 0.0, float(duration)
        self.omega = np.asarray(omega, dtype=float)

    def evaluate(self, t):
        n = len(t)
        zeros = np.zeros((n, 3))
        # A constant body rate at identity attitude is only consistent for an instant; the noise tests
        # use it as a known gyro input, not as a trajectory.
        return Sample(t, np.broadcast_to(np.eye(3), (n, 3, 3)), zeros, zeros, zeros, np.tile(self.omega, (n, 1)), zeros)


def params(**values) -> ImuParams:
    kalibr = dict(
        accelerometer_noise_density=0.0,
        accelerometer_random_walk=0.0,
        gyroscope_noise_density=0.0,
        gyroscope_random_walk=0.0,
        update_rate=200.0,
    )
    extras = {k: values.pop(k) for k in list(values) if k in {f.name for f in dataclasses.fields(ImuExtras)}}
    kalibr.update(values)
    return ImuParams(**kalibr, extras=ImuExtras(**extras), name="test")


def test_white_noise_std_is_density_over_sqrt_dt():
    rate = 200.0
    p = params(gyroscope_noise_density=2e-4, accelerometer_noise_density=3e-3)
    rec = simulate_imu(Still(500.0), rate_hz=rate, params=p, seed=3)
    gyro_err = rec.gyro - rec.truth.omega_imu
    accel_err = rec.accel - rec.truth.specific_force_imu
    # 100k samples per axis: the sample std is within ~0.3% (3 sigma) of the truth.
    np.testing.assert_allclose(gyro_err.std(axis=0), 2e-4 * np.sqrt(rate), rtol=0.01)
    np.testing.assert_allclose(accel_err.std(axis=0), 3e-3 * np.sqrt(rate), rtol=0.01)
    assert np.all(np.abs(gyro_err.mean(axis=0)) < 4 * 2e-4 * np.sqrt(rate) / np.sqrt(len(rec)))
    # Samples are uncorrelated in time (white).
    lag1 = np.mean(gyro_err[1:] * gyro_err[:-1], axis=0) / gyro_err.var(axis=0)
    assert np.all(np.abs(lag1) < 0.02)
    assert not rec.truth.gyro_bias.any() and not rec.truth.accel_bias.any()


def test_bias_random_walk_variance_grows_as_sigma_squared_t():
    rate, sigma_g, sigma_a = 100.0, 1e-4, 2e-3
    p = params(gyroscope_random_walk=sigma_g, accelerometer_random_walk=sigma_a)
    rec = simulate_imu(Still(2000.0), rate_hz=rate, params=p, seed=5)
    for bias, sigma in ((rec.truth.gyro_bias, sigma_g), (rec.truth.accel_bias, sigma_a)):
        assert np.all(bias[0] == 0)  # no turn-on bias unless asked for
        for lag, tolerance in ((10, 0.05), (100, 0.08), (1000, 0.25)):
            # Non-overlapping increments over `lag` samples are independent, each with variance σ² lag Δt.
            increments = (bias[lag::lag] - bias[:-lag:lag]).ravel()
            ratio = increments.var() / (sigma**2 * lag / rate)
            assert abs(ratio - 1) < tolerance, (lag, ratio)
    # The measurement carries the bias in the ground truth (no white noise here, so exactly).
    np.testing.assert_allclose(rec.gyro, rec.truth.omega_imu + rec.truth.gyro_bias, atol=1e-15)
    np.testing.assert_allclose(rec.accel, rec.truth.specific_force_imu + rec.truth.accel_bias, atol=1e-12)


def test_turn_on_bias_has_the_set_spread():
    p = params(gyroscope_turn_on_bias=0.01, accelerometer_turn_on_bias=0.05)
    first = np.array(
        [simulate_imu(Still(0.01), rate_hz=200.0, params=p, seed=s).truth.gyro_bias[0] for s in range(400)]
    )
    assert abs(first.std() / 0.01 - 1) < 0.1
    rec = simulate_imu(Still(1.0), rate_hz=200.0, params=p, seed=1)
    # Without a random walk the turn-on bias stays put.
    np.testing.assert_array_equal(rec.truth.gyro_bias, np.tile(rec.truth.gyro_bias[0], (len(rec), 1)))
    assert np.all(rec.truth.accel_bias[0] != 0)


FULL = dict(
    gyroscope_noise_density=2e-4,
    gyroscope_random_walk=2e-5,
    accelerometer_noise_density=2e-3,
    accelerometer_random_walk=3e-3,
    gyroscope_turn_on_bias=0.01,
    accelerometer_turn_on_bias=0.05,
    timestamp_jitter=1e-4,
)


def test_same_seed_same_recording_other_seed_other_draws():
    p, motion = params(**FULL), Still(5.0, omega=(0.1, -0.2, 0.3))
    a = simulate_imu(motion, rate_hz=200.0, params=p, seed=11)
    b = simulate_imu(motion, rate_hz=200.0, params=p, seed=11)
    c = simulate_imu(motion, rate_hz=200.0, params=p, seed=12)
    for field in ("timestamps", "gyro", "accel"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert not np.any(getattr(a, field) == getattr(c, field)) or field == "timestamps"
    assert not np.array_equal(a.timestamps, c.timestamps)
    # A caller's SeedSequence gives the same streams however often it is used (it is not consumed).
    root = np.random.SeedSequence(99, spawn_key=(4,))
    d = simulate_imu(motion, rate_hz=200.0, params=p, seed=root)
    e = simulate_imu(motion, rate_hz=200.0, params=p, seed=root)
    np.testing.assert_array_equal(d.gyro, e.gyro)
    # An int seed gives the streams of SeedSequence(seed).spawn(n), in field order; ready-made streams work.
    children = np.random.SeedSequence(11).spawn(len(dataclasses.fields(NoiseStreams)))
    spawned = NoiseStreams(*(np.random.Generator(np.random.PCG64(child)) for child in children))
    np.testing.assert_array_equal(simulate_imu(motion, rate_hz=200.0, params=p, seed=spawned).gyro, a.gyro)


def test_streams_are_independent_per_sensor():
    motion = Still(5.0, omega=(0.1, -0.2, 0.3))
    base = simulate_imu(motion, rate_hz=200.0, params=params(**FULL), seed=7)
    louder_accel = simulate_imu(
        motion,
        rate_hz=200.0,
        seed=7,
        params=params(**{**FULL, "accelerometer_noise_density": 5e-2, "accelerometer_random_walk": 0.0}),
    )
    np.testing.assert_array_equal(louder_accel.gyro, base.gyro)
    np.testing.assert_array_equal(louder_accel.timestamps, base.timestamps)
    assert not np.array_equal(louder_accel.accel, base.accel)

    no_gyro_walk = simulate_imu(motion, rate_hz=200.0, seed=7, params=params(**{**FULL, "gyroscope_random_walk": 0.0}))
    np.testing.assert_array_equal(no_gyro_walk.accel, base.accel)
    # Gyro white noise is unchanged too: measured minus (ideal + bias) is the same draw.
    np.testing.assert_allclose(
        no_gyro_walk.gyro - no_gyro_walk.truth.gyro_bias - no_gyro_walk.truth.omega_imu,
        base.gyro - base.truth.gyro_bias - base.truth.omega_imu,
        atol=1e-15,
    )

    no_jitter = simulate_imu(motion, rate_hz=200.0, seed=7, params=params(**{**FULL, "timestamp_jitter": 0.0}))
    np.testing.assert_array_equal(no_jitter.gyro, base.gyro)
    np.testing.assert_array_equal(no_jitter.accel, base.accel)

    streams = NoiseStreams.from_seed(7)
    draws = [getattr(streams, f.name).standard_normal(4) for f in dataclasses.fields(NoiseStreams)]
    assert len({tuple(d) for d in draws}) == len(draws)


def test_scale_misalignment_and_g_sensitivity():
    omega = np.array([0.1, -0.2, 0.3])
    misalignment = ((0.0, 0.01, -0.02), (0.005, 0.0, 0.01), (0.0, -0.01, 0.0))
    g_sensitivity = ((0.0, 1e-3, 0.0), (0.0, 0.0, 2e-3), (3e-3, 0.0, 0.0))
    p = params(
        gyroscope_scale_error=(0.01, -0.02, 0.03),
        gyroscope_misalignment=misalignment,
        gyroscope_g_sensitivity=g_sensitivity,
        accelerometer_scale_error=(0.0, 0.0, -0.01),
    )
    rec = simulate_imu(Still(0.05, omega=omega), rate_hz=200.0, params=p)
    M = np.diag([1.01, 0.98, 1.03]) @ (np.eye(3) + np.array(misalignment))
    f = np.array([0.0, 0.0, G])  # at rest, identity attitude: specific force straight up
    np.testing.assert_allclose(rec.gyro, np.tile(M @ omega + np.array(g_sensitivity) @ f, (len(rec), 1)), atol=1e-15)
    np.testing.assert_allclose(rec.accel, np.tile([0.0, 0.0, 0.99 * G], (len(rec), 1)), atol=1e-12)


def test_saturation_quantisation_and_jitter():
    p = params(
        gyroscope_saturation=0.25,
        gyroscope_quantisation=1e-3,
        accelerometer_quantisation=0.01,
        accelerometer_noise_density=1e-3,
        timestamp_jitter=1e-3,
    )
    rate = 200.0
    rec = simulate_imu(Still(10.0, omega=(0.1234567, -0.5, 0.3)), rate_hz=rate, params=p, seed=2)
    np.testing.assert_allclose(rec.gyro, np.tile([0.123, -0.25, 0.25], (len(rec), 1)), atol=1e-15)
    steps = rec.accel / 0.01
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    offsets = rec.timestamps - rec.truth.t_imu
    assert np.all(np.abs(offsets) <= 0.49 / rate + 1e-12)
    assert np.all(np.diff(rec.timestamps) > 0)
    # Jitter of 1 ms against a 5 ms period: clipping at ±2.45 ms (2.45 sigma) trims the std by ~1.3%.
    assert 0.95e-3 < offsets.std() < 1.0e-3


def test_bad_seed_is_an_input_error():
    with pytest.raises(ImuInputError, match="seed"):
        simulate_imu(Still(1.0), seed=-1)
    with pytest.raises(ImuInputError, match="seed"):
        simulate_imu(Still(1.0), seed="one")


@pytest.mark.parametrize("preset", ["euroc", "d435i", "d455"])
def test_allan_deviation_recovers_preset_noise(preset):
    # A static record, many crossover times long (the d435i gyro's crossover sqrt(3) N / K is ~6 min),
    # sampled at a low rate to keep the test fast: the densities are continuous-time, so the Allan
    # deviation does not depend on the rate (bench/imu.py has the 3 h, 200 Hz figures).
    p = load_imu_params(preset)
    rate, hours = 4.0, 30.0
    rec = simulate_imu(Still(hours * 3600), rate_hz=rate, params=p, seed=2024)
    for values, density, walk in (
        (rec.gyro, p.gyroscope_noise_density, p.gyroscope_random_walk),
        (rec.accel, p.accelerometer_noise_density, p.accelerometer_random_walk),
    ):
        fit = fit_allan(allan_deviation(values, rate))
        np.testing.assert_allclose(fit.noise_density, density, rtol=0.05)
        np.testing.assert_allclose(fit.random_walk, walk, rtol=0.2)


def test_allan_of_a_noise_free_signal_is_zero():
    rec = simulate_imu(Still(60.0), rate_hz=50.0, params="ideal")
    fit = fit_allan(allan_deviation(rec.gyro, 50.0))
    assert not fit.noise_density.any() and not fit.random_walk.any()


def test_noise_does_not_depend_on_the_block_size():
    p = params(**FULL, gyroscope_scale_error=(0.01, 0.0, 0.0), gyroscope_quantisation=1e-4)
    rng = np.random.default_rng(0)
    omega, force = rng.normal(size=(1000, 3)), rng.normal(size=(1000, 3))
    whole = apply_noise(omega, force, 0.005, p, NoiseStreams.from_seed(3))
    process = NoiseProcess(p, 0.005, NoiseStreams.from_seed(3))
    blocks = [process.apply(omega[lo:hi], force[lo:hi]) for lo, hi in ((0, 1), (1, 333), (333, 334), (334, 1000))]
    for field in ("gyro", "accel", "gyro_bias", "accel_bias", "stamp_offsets"):
        np.testing.assert_array_equal(np.concatenate([getattr(b, field) for b in blocks]), getattr(whole, field))
