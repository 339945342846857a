"""``visynth imu ...`` subcommands that act on IMU files alone (``imu allan``).

``register(subparsers)`` adds the ``imu`` command and returns its own subparsers, so the sequence-level
subcommands (``imu synth SEQ``, ``imu check SEQ``), wired where sequences are known, can join it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from visynth.base.cli import add_command, add_command_group
from visynth.imu_synth.errors import ImuInputError

MIN_SAMPLES = 100


def register(subparsers) -> argparse._SubParsersAction:
    imu_commands = add_command_group(
        subparsers, "imu", "IMU tools: synth and check on sequences, allan on IMU files", "imu_command", "COMMAND"
    )
    allan = add_command(
        imu_commands,
        "allan",
        allan_command,
        help="Allan deviation of an EuRoC imu0 csv, with the fitted Kalibr noise densities and random walks",
        description="Reads an EuRoC imu0 data.csv (visynth's imu/imu0.csv), prints the white-noise density "
        "(the -1/2 line at tau = 1 s) and random walk (the +1/2 line at tau = 3 s) per axis, in Kalibr "
        "imu.yaml units, and writes a log-log plot.",
    )
    allan.add_argument("file", type=Path, metavar="FILE", help="EuRoC imu0 csv")
    allan.add_argument(
        "--out", type=Path, default=None, metavar="PNG", help="plot path (default: FILE with the suffix .allan.png)"
    )
    allan.add_argument(
        "--bias-instability",
        action="store_true",
        help="also fit a flat bias-instability floor (real sensors), so it does not leak into N, K",
    )
    return imu_commands


def allan_command(args: argparse.Namespace) -> int:
    from visynth.base.io import claim_output
    from visynth.imu_synth.allan import allan_deviation, fit_allan, plot_allan
    from visynth.imu_synth.formats import read_euroc_imu_csv

    out = args.out if args.out is not None else args.file.with_suffix(".allan.png")
    claim_output(out, "--out", kind="file", suffixes=(".png", ".pdf", ".svg"))
    data = read_euroc_imu_csv(args.file)
    n = len(data.timestamps_ns)
    if n < MIN_SAMPLES:
        raise ImuInputError(f"{args.file}: {n} samples; an Allan deviation needs at least {MIN_SAMPLES}")
    steps = np.diff(data.timestamps_ns)  # all > 0: the reader refuses a stream whose clock goes back
    period_ns = float(np.median(steps))
    rate = 1e9 / period_ns
    gaps = int(np.sum(steps > 1.5 * period_ns))
    duration = n / rate
    print(f"{args.file}: {n} samples at {rate:.6g} Hz ({duration:.1f} s); {gaps} gap(s) longer than 1.5 periods")
    if gaps:
        print("  note: the Allan deviation treats the samples as evenly spaced at the median period")

    results = {}
    for name, values in (("gyro", data.gyro), ("accel", data.accel)):
        curve = allan_deviation(values, rate)
        results[name] = (curve, fit_allan(curve, with_floor=args.bias_instability))

    units = {
        "gyro": ("rad/s/sqrt(Hz)", "rad/s^2/sqrt(Hz)", "rad/s"),
        "accel": ("m/s^2/sqrt(Hz)", "m/s^3/sqrt(Hz)", "m/s^2"),
    }
    header = f"{'sensor':<7}{'axis':<6}{'noise density (tau=1 s)':>26}{'random walk (tau=3 s)':>26}"
    if args.bias_instability:
        header += f"{'bias instability':>20}"
    print(header)
    for name, (_, fit) in results.items():
        n_unit, k_unit, b_unit = units[name]
        for axis in range(3):
            line = (
                f"{name:<7}{'xyz'[axis]:<6}{fit.noise_density[axis]:>11.4e} {n_unit:<14}"
                f"{fit.random_walk[axis]:>11.4e} {k_unit:<14}"
            )
            if args.bias_instability:
                line += f"{fit.bias_instability[axis]:>11.4e} {b_unit}"
            print(line)
    gyro_fit, accel_fit = results["gyro"][1], results["accel"][1]
    print("Kalibr imu.yaml (mean over axes):")
    print(f"  accelerometer_noise_density: {accel_fit.noise_density.mean():.4e}")
    print(f"  accelerometer_random_walk: {accel_fit.random_walk.mean():.4e}")
    print(f"  gyroscope_noise_density: {gyro_fit.noise_density.mean():.4e}")
    print(f"  gyroscope_random_walk: {gyro_fit.random_walk.mean():.4e}")
    print(f"  update_rate: {rate:.6g}")

    try:
        plot_allan(results, out, title=f"{args.file.name}: {n} samples at {rate:.6g} Hz")
    except OSError as err:
        raise ImuInputError(f"{out}: cannot write the plot ({err.strerror})") from None
    print(f"plot: {out}")
    return 0
