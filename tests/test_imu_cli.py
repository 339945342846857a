"""``visynth imu allan FILE`` through the parser its register() builds."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from visynth.imu_synth import ImuInputError, load_imu_params, simulate_imu
from visynth.imu_synth.cli import register
from visynth.imu_synth.formats import EUROC_IMU_HEADER, write_euroc_imu_csv
from visynth.imu_synth.kinematics import MotionSample as Sample


class Still:
    def __init__(self, duration):
        self.t_start, self.t_end = 0.0, duration

    def evaluate(self, t):
        n, zeros = len(t), np.zeros((len(t), 3))
        return Sample(t, np.broadcast_to(np.eye(3), (n, 3, 3)), zeros, zeros, zeros, zeros, zeros)


def _parser():
    parser = argparse.ArgumentParser(prog="visynth")
    imu_commands = register(parser.add_subparsers(dest="command", required=True))
    return parser, imu_commands


def _run(argv):
    parser, _ = _parser()
    args = parser.parse_args(argv)
    return args.func(args)


def test_allan_prints_fitted_densities_and_writes_plot(tmp_path, capsys):
    params = load_imu_params("euroc")
    rec = simulate_imu(Still(600.0), rate_hz=100.0, params=params, seed=8)
    csv = tmp_path / "imu0.csv"
    write_euroc_imu_csv(csv, rec.timestamps, rec.gyro, rec.accel)
    png = tmp_path / "plots" / "allan.png"
    assert _run(["imu", "allan", str(csv), "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert "60001 samples at 100 Hz" in out
    rows = {tuple(line.split()[:2]): line.split() for line in out.splitlines() if line.startswith(("gyro ", "accel "))}
    assert len(rows) == 6
    for axis in "xyz":
        assert float(rows[("gyro", axis)][2]) == pytest.approx(params.gyroscope_noise_density, rel=0.05)
        assert float(rows[("accel", axis)][2]) == pytest.approx(params.accelerometer_noise_density, rel=0.05)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Default plot path: next to the csv.
    assert _run(["imu", "allan", str(csv), "--bias-instability"]) == 0
    assert (tmp_path / "imu0.allan.png").exists()
    assert "bias instability" in capsys.readouterr().out


def test_allan_reports_gaps(tmp_path, capsys):
    rec = simulate_imu(Still(60.0), rate_hz=100.0, params="d455", seed=1)
    keep = np.ones(len(rec), bool)
    keep[1000:1010] = False  # a 0.1 s dropout
    csv = tmp_path / "imu0.csv"
    write_euroc_imu_csv(csv, rec.timestamps[keep], rec.gyro[keep], rec.accel[keep])
    assert _run(["imu", "allan", str(csv), "--out", str(tmp_path / "a.png")]) == 0
    assert "1 gap(s)" in capsys.readouterr().out


def test_allan_bad_input_is_an_input_error(tmp_path):
    with pytest.raises(ImuInputError, match="cannot read"):
        _run(["imu", "allan", str(tmp_path / "absent.csv")])
    short = tmp_path / "short.csv"
    short.write_text(EUROC_IMU_HEADER + "\n" + "".join(f"{i * 5_000_000},0,0,0,0,0,9.8\n" for i in range(20)))
    with pytest.raises(ImuInputError, match="at least"):
        _run(["imu", "allan", str(short)])


def test_register_leaves_room_for_sequence_subcommands():
    parser, imu_commands = _parser()
    imu_commands.add_parser("synth").set_defaults(func=lambda args: 0)
    args = parser.parse_args(["imu", "synth"])
    assert args.func(args) == 0
