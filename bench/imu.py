"""Benchmark: IMU synthesis throughput, and the Allan-deviation figures of every noise preset.

    .venv/bin/python bench/imu.py [--hours 1] [--rate 400] [--allan-hours 3] [--allan-rate 200]
                                  [--long-hours 30] [--long-rate 4] [--skip-allan]

1. Samples/s of ``simulate_imu`` for ``--hours`` of a smooth 6-DoF motion at ``--rate`` with full noise
   (Kalibr white noise and random walks, turn-on bias, scale, misalignment, g-sensitivity, saturation,
   quantisation, timestamp jitter), beside the ideal-only rate (same motion and kinematics, no noise).
   Goal: >= 1e6 samples/s with full noise. Best and median of ``--repeats`` runs, and CPU time (the
   wall clock of a shared machine counts other processes' time too).
2. For each preset, a static ``--allan-hours`` record at ``--allan-rate``: the fitted white-noise density
   (τ = 1 s) and random walk (τ = 3 s) per axis against the preset's values; then the same for a
   ``--long-hours`` record at ``--long-rate`` (the record the tests use: a random walk is only seen past the
   crossover τc = √3·N/K, about 6 minutes for the d435i gyro, so 3 hours hold too few of them).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.base.cli import run_command
from visynth.imu_synth import ImuExtras, ImuParams, load_imu_params, simulate_imu
from visynth.imu_synth.allan import allan_deviation, fit_allan
from visynth.imu_synth.kinematics import MotionSample as Sample
from visynth.imu_synth.simulate import CHUNK


class SpinningOrbit:
    """Camera orbiting with a wobbling height, turning at a constant body rate (exact derivatives)."""

    def __init__(self, duration: float):
        self.t_start, self.t_end = 0.0, duration
        self.omega = np.array([0.05, -0.1, 0.3])

    def evaluate(self, t):
        w, n = 0.2, len(t)
        c, s = np.cos(w * t), np.sin(w * t)
        h, dh, ddh = 0.3 * np.sin(1.3 * t), 0.39 * np.cos(1.3 * t), -0.507 * np.sin(1.3 * t)
        p = np.stack([3 * c, 3 * s, 1.5 + h], axis=1)
        v = np.stack([-3 * w * s, 3 * w * c, dh], axis=1)
        a = np.stack([-3 * w * w * c, -3 * w * w * s, ddh], axis=1)
        R = Rotation.from_rotvec(np.outer(t, self.omega)).as_matrix()  # constant body rate
        return Sample(t, R, p, v, a, np.tile(self.omega, (n, 1)), np.zeros((n, 3)))


def full_noise() -> ImuParams:
    base = load_imu_params("d455")
    extras = ImuExtras(
        gyroscope_turn_on_bias=0.005,
        accelerometer_turn_on_bias=0.05,
        gyroscope_scale_error=(0.002, -0.001, 0.003),
        accelerometer_scale_error=(-0.002, 0.001, 0.002),
        gyroscope_misalignment=((0.0, 1e-3, -2e-3), (5e-4, 0.0, 1e-3), (-1e-3, 2e-3, 0.0)),
        accelerometer_misalignment=((0.0, -1e-3, 1e-3), (2e-3, 0.0, -5e-4), (1e-3, 1e-3, 0.0)),
        gyroscope_g_sensitivity=((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e-4)),
        gyroscope_saturation=34.9,  # ±2000 deg/s
        accelerometer_saturation=156.9,  # ±16 g
        gyroscope_quantisation=1.065e-3,  # 2000 deg/s over 2^15
        accelerometer_quantisation=7.66e-3,  # 16 g over 2^11 (12-bit)
        timestamp_jitter=2e-5,
        source="bench: every extra on",
    )
    return ImuParams(
        base.accelerometer_noise_density,
        base.accelerometer_random_walk,
        base.gyroscope_noise_density,
        base.gyroscope_random_walk,
        base.update_rate,
        extras=extras,
        name="bench-full",
    )


def T_cam_imu() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.02, -0.01, 1.57]).as_matrix()
    T[:3, 3] = [0.0203, -0.0051, -0.0112]
    return T


def _timed(function, repeats: int) -> tuple[float, float, float]:
    """Best and median wall-clock seconds, and best CPU (process) seconds, of ``function(i)`` over repeats.

    The best run is the one least disturbed by other processes on a shared machine.
    """
    walls, cpus = [], []
    for repeat in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        function(repeat)
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return float(np.min(walls)), float(np.median(walls)), float(np.min(cpus))


def throughput(hours: float, rate: float, repeats: int) -> None:
    motion = SpinningOrbit(hours * 3600.0)
    n = int(hours * 3600.0 * rate) + 1
    rows = []
    for label, params in (("full noise", full_noise()), ("ideal only", load_imu_params("ideal"))):

        def run(seed, params=params):
            assert len(simulate_imu(motion, T_cam_imu(), rate_hz=rate, params=params, seed=seed)) == n

        rows.append((label, *_timed(run, repeats)))
    t = np.arange(n) / rate
    block = CHUNK
    rows.append(
        ("motion only", *_timed(lambda _: [motion.evaluate(t[i : i + block]) for i in range(0, n, block)], repeats))
    )
    load = os.getloadavg()[0]
    print(
        f"IMU synthesis, simulate_imu end to end, {hours:g} h at {rate:g} Hz = {n} samples "
        f"({repeats} runs; {os.cpu_count()} CPUs, load average {load:.1f}):"
    )
    for label, best, median, cpu in rows:
        print(
            f"  {label:<11} best {best:6.3f} s = {n / best:9.3e} samples/s   median {median:6.3f} s = "
            f"{n / median:9.3e} samples/s   cpu {cpu:6.3f} s = {n / cpu:9.3e} samples/s"
        )
    print("  (motion only: the bench trajectory's own evaluate(), which simulate_imu includes)")
    best_rate = n / rows[0][1]
    print(
        f"  goal >= 1e6 samples/s with full noise (best run): {'met' if best_rate >= 1e6 else 'NOT met'} "
        f"({best_rate:.3e}; noise adds {rows[0][1] / rows[1][1]:.2f}x the ideal-only time)"
    )


def allan_figures(hours: float, rate: float) -> None:
    class Still:
        t_start, t_end = 0.0, hours * 3600.0

        def evaluate(self, t):
            n, zeros = len(t), np.zeros((len(t), 3))
            return Sample(t, np.broadcast_to(np.eye(3), (n, 3, 3)), zeros, zeros, zeros, zeros, zeros)

    print(
        f"\nAllan deviation of a static {hours:g} h record at {rate:g} Hz "
        "(fitted / preset, per axis x y z; N read at tau = 1 s, K at tau = 3 s):"
    )
    for preset in ("euroc", "d435i", "d455"):
        p = load_imu_params(preset)
        start = time.perf_counter()
        rec = simulate_imu(Still(), rate_hz=rate, params=p, seed=2024)
        gyro, accel = fit_allan(allan_deviation(rec.gyro, rate)), fit_allan(allan_deviation(rec.accel, rate))
        seconds = time.perf_counter() - start
        crossover = np.sqrt(3) * np.array(
            [
                p.gyroscope_noise_density / p.gyroscope_random_walk,
                p.accelerometer_noise_density / p.accelerometer_random_walk,
            ]
        )
        print(
            f"  {preset:<6} ({seconds:4.1f} s; crossover sqrt(3) N/K: gyro {crossover[0]:.0f} s, "
            f"accel {crossover[1]:.0f} s)"
        )
        for name, fit, n_true, k_true in (
            ("gyro", gyro, p.gyroscope_noise_density, p.gyroscope_random_walk),
            ("accel", accel, p.accelerometer_noise_density, p.accelerometer_random_walk),
        ):
            n_ratio, k_ratio = fit.noise_density / n_true, fit.random_walk / k_true
            verdict = "N within 5%" if np.all(np.abs(n_ratio - 1) < 0.05) else "N OFF by > 5%"
            verdict += ", K within 20%" if np.all(np.abs(k_ratio - 1) < 0.2) else ", K off by > 20%"
            print(
                f"    {name:<5} N {n_true:.4e}: {' '.join(f'{r:.3f}' for r in n_ratio)}   "
                f"K {k_true:.4e}: {' '.join(f'{r:.3f}' for r in k_ratio)}   ({verdict})"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--rate", type=float, default=400.0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--allan-hours", type=float, default=3.0)
    parser.add_argument("--allan-rate", type=float, default=200.0)
    parser.add_argument(
        "--long-hours",
        type=float,
        default=30.0,
        help="a second, longer static record (0 = none): the random walk needs many crossover times",
    )
    parser.add_argument("--long-rate", type=float, default=4.0)
    parser.add_argument("--skip-allan", action="store_true")
    args = parser.parse_args()
    throughput(args.hours, args.rate, args.repeats)
    if not args.skip_allan:
        allan_figures(args.allan_hours, args.allan_rate)
        if args.long_hours > 0:
            allan_figures(args.long_hours, args.long_rate)


if __name__ == "__main__":
    sys.exit(run_command("bench/imu.py", main))
