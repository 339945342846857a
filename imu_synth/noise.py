"""Sensor errors on top of the ideal IMU: Kalibr's noise model plus visynth's optional extras.

Kalibr's model (continuous time, discretised as docs/design.md §3 says), per axis, sample period Δt::

    white noise   n_k ~ N(0, (σ_n / √Δt)²)                σ_n: noise density
    bias          b_0 ~ N(0, σ_turn_on²)                  turn-on bias (0 unless the parameters set it)
                  b_{k+1} = b_k + σ_b √Δt · w_k, w_k ~ N(0, 1)   σ_b: bias random walk

so the bias's variance grows as σ_b² t and sample k carries bias b_k. Measurement model, with the
extras of :class:`imu_synth.params.ImuExtras` (each off by default)::

    gyro_k  = Q(clip(M_g ω_k + G f_k + b_g,k + n_g,k))
    accel_k = Q(clip(M_a f_k + b_a,k + n_a,k))

(M: scale and misalignment, G: g-sensitivity acting on the true specific force f, clip: saturation,
Q: quantisation). Recorded timestamps may carry jitter.

Randomness: every error draws from its own generator (:class:`NoiseStreams`), so changing one setting,
say the accelerometer noise, leaves every other draw, say the gyro's, exactly as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.params import ImuParams


@dataclass(frozen=True)
class NoiseStreams:
    """One independent numpy Generator per error source.

    The field order is the spawn order (append-only, so existing streams never change): built from a
    seed, stream i is the generator of ``np.random.SeedSequence(seed).spawn(n)[i]``.
    """

    gyro_white: np.random.Generator
    accel_white: np.random.Generator
    gyro_bias: np.random.Generator
    accel_bias: np.random.Generator
    gyro_turn_on: np.random.Generator
    accel_turn_on: np.random.Generator
    timestamp_jitter: np.random.Generator

    @classmethod
    def from_seed(cls, seed: "int | np.random.SeedSequence | NoiseStreams") -> "NoiseStreams":
        """From an int seed, a caller's SeedSequence (e.g. ``base.seeding.seed_sequence(seed, "imu")``),
        or ready-made streams (returned as they are)."""
        if isinstance(seed, NoiseStreams):
            return seed
        if isinstance(seed, np.random.SeedSequence):
            root = seed
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
            root = np.random.SeedSequence(int(seed))
        else:
            raise ImuInputError(f"IMU seed must be a non-negative integer or a numpy SeedSequence, got {seed!r}")
        # The children SeedSequence.spawn would make, built without mutating the caller's object, so
        # the same SeedSequence always gives the same streams.
        children = [
            np.random.SeedSequence(root.entropy, spawn_key=tuple(root.spawn_key) + (i,), pool_size=root.pool_size)
            for i in range(len(fields(cls)))
        ]
        return cls(*(np.random.Generator(np.random.PCG64(child)) for child in children))


@dataclass(frozen=True)
class NoisyImu:
    """Measured samples (IMU axes) and the true biases that went into them."""

    gyro: np.ndarray  # (N,3) rad/s
    accel: np.ndarray  # (N,3) m/s^2
    gyro_bias: np.ndarray  # (N,3) rad/s, b_g,k
    accel_bias: np.ndarray  # (N,3) m/s^2, b_a,k
    stamp_offsets: np.ndarray  # (N,) s, recorded stamp minus true sampling instant


def white_noise_std(noise_density: float, dt: float) -> float:
    """Discrete white-noise standard deviation σ/√Δt (Kalibr)."""
    return noise_density / math.sqrt(dt)


def bias_step_std(random_walk: float, dt: float) -> float:
    """Standard deviation of one bias step σ·√Δt (Kalibr)."""
    return random_walk * math.sqrt(dt)


class NoiseProcess:
    """The measurement model applied block by block, in time order, carrying the biases across blocks.

    Every stream is drawn in sample order, so any split into blocks gives exactly the draws, and the
    result, of one call on the whole record (numpy Generators fill arrays sequentially).
    """

    def __init__(self, params: ImuParams, dt: float, streams: NoiseStreams):
        if not (math.isfinite(dt) and dt > 0):
            raise ImuInputError(f"IMU sample period must be > 0 s, got {dt!r}")
        self.params, self.dt, self.streams = params, dt, streams
        x = params.extras
        self.M_g, self.M_a = x.gyro_matrix(), x.accel_matrix()
        self.G = np.asarray(x.gyroscope_g_sensitivity, dtype=float)
        self.gyro_white_std = white_noise_std(params.gyroscope_noise_density, dt)
        self.accel_white_std = white_noise_std(params.accelerometer_noise_density, dt)
        self.gyro_step_std = bias_step_std(params.gyroscope_random_walk, dt)
        self.accel_step_std = bias_step_std(params.accelerometer_random_walk, dt)
        self.jitter_limit = 0.49 * dt  # truncation below half a period keeps stamps strictly increasing
        self.samples_done = 0
        self.gyro_turn_on = self._turn_on(x.gyroscope_turn_on_bias, streams.gyro_turn_on)
        self.accel_turn_on = self._turn_on(x.accelerometer_turn_on_bias, streams.accel_turn_on)
        # Running sums of the bias steps so far (the walk without its turn-on value).
        self.gyro_walk, self.accel_walk = np.zeros(3), np.zeros(3)

    @staticmethod
    def _turn_on(sigma: float, rng: np.random.Generator) -> np.ndarray:
        return rng.standard_normal(3) * sigma if sigma > 0 else np.zeros(3)

    def _bias_block(
        self, n: int, walk: np.ndarray, turn_on: np.ndarray, step_std: float, rng: np.random.Generator
    ) -> np.ndarray:
        """Biases of the next n samples, b_{k+1} = b_k + step_std · w_k; sample 0 of the record has b_0.

        The steps are summed in one running sequence (continued from ``walk``, updated in place) and the
        turn-on bias added last, so every block split rounds exactly as a single pass would.
        """
        bias = np.zeros((n, 3))
        if step_std > 0 and n:
            first_step = 1 if self.samples_done == 0 else 0  # sample 0 has no step before it
            rng.standard_normal(out=bias[first_step:])
            bias[first_step:] *= step_std
            bias[0] += walk
            np.cumsum(bias, axis=0, out=bias)
            walk[:] = bias[-1]
        bias += turn_on
        return bias

    def apply(self, omega_imu: np.ndarray, specific_force_imu: np.ndarray) -> NoisyImu:
        """The next block of samples (ideal gyro rad/s and specific force m/s², IMU axes)."""
        n = len(omega_imu)
        x, s = self.params.extras, self.streams
        gyro_bias = self._bias_block(n, self.gyro_walk, self.gyro_turn_on, self.gyro_step_std, s.gyro_bias)
        accel_bias = self._bias_block(n, self.accel_walk, self.accel_turn_on, self.accel_step_std, s.accel_bias)

        gyro = omega_imu @ self.M_g.T if not np.array_equal(self.M_g, np.eye(3)) else np.array(omega_imu, dtype=float)
        if np.any(self.G):
            gyro += specific_force_imu @ self.G.T
        gyro += gyro_bias
        _add_white(gyro, self.gyro_white_std, s.gyro_white)

        accel = (
            specific_force_imu @ self.M_a.T
            if not np.array_equal(self.M_a, np.eye(3))
            else np.array(specific_force_imu, dtype=float)
        )
        accel += accel_bias
        _add_white(accel, self.accel_white_std, s.accel_white)

        _clip_and_quantise(gyro, x.gyroscope_saturation, x.gyroscope_quantisation)
        _clip_and_quantise(accel, x.accelerometer_saturation, x.accelerometer_quantisation)

        offsets = np.zeros(n)
        if x.timestamp_jitter > 0:
            s.timestamp_jitter.standard_normal(out=offsets)
            offsets *= x.timestamp_jitter
            np.clip(offsets, -self.jitter_limit, self.jitter_limit, out=offsets)

        self.samples_done += n
        return NoisyImu(gyro, accel, gyro_bias, accel_bias, offsets)


def _add_white(out: np.ndarray, std: float, rng: np.random.Generator) -> None:
    if std > 0:
        noise = rng.standard_normal(out.shape)
        noise *= std
        out += noise


def _clip_and_quantise(values: np.ndarray, saturation: float, step: float) -> np.ndarray:
    if math.isfinite(saturation):
        np.clip(values, -saturation, saturation, out=values)
    if step > 0:
        values /= step
        np.round(values, out=values)
        values *= step
    return values


def apply_noise(
    omega_imu: np.ndarray, specific_force_imu: np.ndarray, dt: float, params: ImuParams, streams: NoiseStreams
) -> NoisyImu:
    """The measurement model of the module doc on a whole record at once."""
    return NoiseProcess(params, dt, streams).apply(omega_imu, specific_force_imu)
