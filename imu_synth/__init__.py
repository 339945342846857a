"""imu_synth: the inertial sensor of visynth (a leaf library: it imports no other visynth package).

Trajectory samples in (:class:`MotionSource`, the camera's motion), IMU measurements, ground truth and IMU
files out. Modules: ``kinematics`` (ideal IMU, frames and clocks), ``noise`` (Kalibr noise model and
extras), ``params`` (Kalibr imu.yaml, presets), ``simulate`` (:func:`simulate_imu`), ``formats`` (EuRoC
csv files), ``allan`` (Allan deviation), ``check`` (GTSAM preintegration check), ``cli`` (``imu allan``).
"""

from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.kinematics import MotionSample, MotionSource
from visynth.imu_synth.noise import NoiseStreams
from visynth.imu_synth.params import ImuExtras, ImuParams, load_imu_params, preset_names
from visynth.imu_synth.simulate import ImuRecording, ImuTruth, simulate_imu

__all__ = [
    "ImuInputError",
    "MotionSample",
    "MotionSource",
    "NoiseStreams",
    "ImuExtras",
    "ImuParams",
    "load_imu_params",
    "preset_names",
    "ImuRecording",
    "ImuTruth",
    "simulate_imu",
]
