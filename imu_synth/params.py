"""IMU parameters: Kalibr's imu.yaml (read and written here, nowhere else) and the built-in presets.

A parameter file has the shape of Kalibr's ``imu.yaml`` so that a user's own Kalibr output drops in::

    accelerometer_noise_density: 2.0e-3   # m/s^2/sqrt(Hz)   white noise of the accelerometer
    accelerometer_random_walk: 3.0e-3     # m/s^3/sqrt(Hz)   accelerometer bias diffusion
    gyroscope_noise_density: 1.6968e-4   # rad/s/sqrt(Hz)   white noise of the gyroscope
    gyroscope_random_walk: 1.9393e-5     # rad/s^2/sqrt(Hz) gyroscope bias diffusion
    update_rate: 200.0                   # Hz
    rostopic: /imu0                      # optional here (Kalibr needs it; default /imu0)
    visynth:                             # optional visynth extras, all off by default
      gyroscope_turn_on_bias: 0.0        # rad/s, std of each axis' bias at switch-on
      ...

The four noise values are continuous-time, in Kalibr's units; ``imu_synth.noise`` discretises them
(docs/design.md §3). Kalibr's chain files (``imu0: {...}``) and OpenCV's ``%YAML:1.0`` first line, as OpenVINS
writes them, are accepted too. Every extra is listed in :class:`ImuExtras`.

Presets are the YAML files in ``imu_synth/presets/``; each states where its figures come from:

- ``ideal``: all zero (400 Hz).
- ``euroc``: ADIS16448 of the EuRoC MAV dataset, from its ``mav0/imu0/sensor.yaml`` (200 Hz).
- ``d455``: RealSense D455 (BMI055) as OpenVINS uses it, ``config/rs_d455/kalibr_imu_chain.yaml`` (Allan
  values of the rpng ar_table_dataset, white noise x2 and random walk x10; 400 Hz).
- ``d435i``: RealSense D435i (BMI055), the camera VOID was recorded with (400 Hz). No public Kalibr
  calibration of a D435i was found, so the noise densities are the BMI055 datasheet's typical values
  (gyro 0.014 °/s/√Hz, accel 150 µg/√Hz, BST-BMI055-DS000-08) and the random walks, which the datasheet
  does not give, are the un-inflated Allan values of the same BMI055 in a D455 (the figures OpenVINS's
  rs_d455 config quotes before inflating them).
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from visynth.base.io import atomic_write
from visynth.imu_synth.errors import ImuInputError

PRESET_DIR = Path(__file__).with_name("presets")
STANDARD_GRAVITY = 9.80665  # m/s^2

KALIBR_NOISE_KEYS = (
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
)
REQUIRED_KEYS = KALIBR_NOISE_KEYS + ("update_rate",)


@dataclass(frozen=True)
class ImuExtras:
    """visynth's optional sensor errors beyond Kalibr's model. Every default means "off".

    Turn-on bias: each axis' bias at t = 0 is drawn from N(0, sigma^2) (then it random-walks).
    Scale and misalignment: measured = (I + diag(scale_error)) (I + misalignment) · true, where
    ``misalignment`` is a 3x3 matrix with a zero diagonal (cross-axis coupling, dimensionless).
    g-sensitivity: the gyro reads ``G · f`` extra (G 3x3, rad/s per m/s^2, f the true specific force).
    Saturation: readings are clipped to ±limit (``inf`` = no limit).
    Quantisation: readings are rounded to a multiple of the step (0 = none).
    Timestamp jitter: each recorded stamp is the true sampling instant plus N(0, sigma^2) seconds,
    truncated to ±half a sample period so stamps stay in order.
    ``gravity``: magnitude of gravity in m/s^2 along world -z (docs/design.md §3).
    ``source``: free text saying where the figures come from.
    """

    gyroscope_turn_on_bias: float = 0.0
    accelerometer_turn_on_bias: float = 0.0
    gyroscope_scale_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accelerometer_scale_error: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyroscope_misalignment: tuple[tuple[float, ...], ...] = ((0.0,) * 3,) * 3
    accelerometer_misalignment: tuple[tuple[float, ...], ...] = ((0.0,) * 3,) * 3
    gyroscope_g_sensitivity: tuple[tuple[float, ...], ...] = ((0.0,) * 3,) * 3
    gyroscope_saturation: float = math.inf
    accelerometer_saturation: float = math.inf
    gyroscope_quantisation: float = 0.0
    accelerometer_quantisation: float = 0.0
    timestamp_jitter: float = 0.0
    gravity: float = STANDARD_GRAVITY
    source: str = ""

    def gyro_matrix(self) -> np.ndarray:
        """(I + diag(scale)) (I + misalignment) for the gyroscope."""
        return _scale_misalignment(self.gyroscope_scale_error, self.gyroscope_misalignment)

    def accel_matrix(self) -> np.ndarray:
        return _scale_misalignment(self.accelerometer_scale_error, self.accelerometer_misalignment)


def _scale_misalignment(scale, misalignment) -> np.ndarray:
    return (np.eye(3) + np.diag(scale)) @ (np.eye(3) + np.asarray(misalignment, dtype=float))


@dataclass(frozen=True)
class ImuParams:
    """One IMU's noise parameters (Kalibr units) and visynth extras.

    Densities: gyro rad/s/√Hz, accel m/s²/√Hz. Random walks: gyro rad/s²/√Hz, accel m/s³/√Hz.
    ``update_rate`` (Hz) is the sensor's native rate, used when no other rate is asked for.
    ``name`` is the preset name or the file it was read from (for messages).
    """

    accelerometer_noise_density: float
    accelerometer_random_walk: float
    gyroscope_noise_density: float
    gyroscope_random_walk: float
    update_rate: float
    rostopic: str = "/imu0"
    extras: ImuExtras = field(default_factory=ImuExtras)
    name: str = ""

    def __post_init__(self) -> None:
        where = self.name or "IMU parameters"
        for key in KALIBR_NOISE_KEYS:
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ImuInputError(f"{where}: {key} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.update_rate) and self.update_rate > 0):
            raise ImuInputError(f"{where}: update_rate must be a positive number of Hz, got {self.update_rate!r}")

    @property
    def is_ideal(self) -> bool:
        """True when the model adds nothing at all to the ideal measurements."""
        return dataclasses.replace(self.extras, gravity=STANDARD_GRAVITY, source="") == ImuExtras() and not any(
            getattr(self, key) for key in KALIBR_NOISE_KEYS
        )

    def to_mapping(self) -> dict[str, Any]:
        """The imu.yaml content: Kalibr's keys, then the extras that differ from their defaults."""
        out: dict[str, Any] = {key: float(getattr(self, key)) for key in KALIBR_NOISE_KEYS}
        out["update_rate"] = float(self.update_rate)
        out["rostopic"] = self.rostopic
        extras = {}
        defaults = ImuExtras()
        for f in dataclasses.fields(ImuExtras):
            value = getattr(self.extras, f.name)
            if value != getattr(defaults, f.name):
                extras[f.name] = _plain(value)
        if extras:
            out["visynth"] = extras
        return out


def _plain(value):
    # YAML-friendly: tuples to lists, inf to a string YAML reads back as inf.
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return value  # PyYAML writes .inf and reads it back as float('inf')
    return value


def params_from_mapping(data: Any, where: str) -> ImuParams:
    """Validate a parsed imu.yaml (``where`` names the file in every message)."""
    if isinstance(data, Mapping) and len(data) == 1:
        ((only_key, only_value),) = data.items()
        if str(only_key).startswith("imu") and isinstance(only_value, Mapping):
            data = only_value  # a Kalibr / OpenVINS chain file: imu0: {...}
    if not isinstance(data, Mapping):
        raise ImuInputError(f"{where}: expected a YAML mapping in Kalibr's imu.yaml shape, got {type(data).__name__}")
    values: dict[str, Any] = {}
    for key in REQUIRED_KEYS:
        if key not in data:
            raise ImuInputError(f"{where}: missing key {key!r} (a Kalibr imu.yaml needs {', '.join(REQUIRED_KEYS)})")
        values[key] = _number(data[key], where, key)
        if key in KALIBR_NOISE_KEYS and values[key] < 0:
            raise ImuInputError(f"{where}: {key} must be >= 0, got {values[key]!r}")
    if values["update_rate"] <= 0:
        raise ImuInputError(f"{where}: update_rate must be > 0 Hz, got {values['update_rate']!r}")
    rostopic = str(data.get("rostopic", "/imu0"))
    extras = _extras_from_mapping(data.get("visynth", {}) or {}, where)
    return ImuParams(**values, rostopic=rostopic, extras=extras, name=where)


def _number(value: Any, where: str, key: str) -> float:
    if isinstance(value, bool):
        raise ImuInputError(f"{where}: {key} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ImuInputError(f"{where}: {key} must be a number, got {value!r}") from None
    if math.isnan(number):
        raise ImuInputError(f"{where}: {key} must be a number, got NaN")
    return number


def _extras_from_mapping(data: Any, where: str) -> ImuExtras:
    if not isinstance(data, Mapping):
        raise ImuInputError(f"{where}: 'visynth' must be a mapping of extras, got {type(data).__name__}")
    known = {f.name: f for f in dataclasses.fields(ImuExtras)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ImuInputError(f"{where}: unknown visynth extra(s) {unknown}; known: {sorted(known)}")
    values: dict[str, Any] = {}
    for key, raw in data.items():
        name = f"visynth.{key}"
        if key == "source":
            values[key] = str(raw)
        elif key.endswith("scale_error"):
            values[key] = tuple(_vector(raw, where, name, (3,)))
        elif key.endswith("misalignment") or key.endswith("g_sensitivity"):
            matrix = _vector(raw, where, name, (3, 3))
            if key.endswith("misalignment") and np.any(np.diag(matrix) != 0):
                raise ImuInputError(f"{where}: {name} must have a zero diagonal (use *_scale_error for scale)")
            values[key] = tuple(tuple(row) for row in matrix.tolist())
        else:
            number = _number(raw, where, name)
            positive = key.endswith("saturation") or key == "gravity"
            if number < 0 or (positive and number == 0):
                raise ImuInputError(f"{where}: {name} must be {'> 0' if positive else '>= 0'}, got {number!r}")
            if math.isinf(number) and not key.endswith("saturation"):
                raise ImuInputError(f"{where}: {name} must be finite, got {number!r}")
            values[key] = number
    return ImuExtras(**values)


def _vector(raw: Any, where: str, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ImuInputError(f"{where}: {name} must be numbers of shape {shape}, got {raw!r}") from None
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise ImuInputError(f"{where}: {name} must be finite numbers of shape {shape}, got {raw!r}")
    return array


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def read_imu_yaml(path: str | os.PathLike) -> ImuParams:
    """Read and validate a Kalibr-style imu.yaml."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ImuInputError(f"{path}: cannot read the IMU parameter file ({err.strerror})") from None
    if text.lstrip().startswith("%YAML:"):
        text = text.split("\n", 1)[1] if "\n" in text else ""  # OpenCV's header, not YAML 1.1
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ImuInputError(f"{path}: not valid YAML ({err})") from None
    return params_from_mapping(data, str(path))


def write_imu_yaml(path: str | os.PathLike, params: ImuParams) -> None:
    """Write ``params`` as a Kalibr imu.yaml (atomically: temporary file in the same folder, then rename)."""
    path = Path(path)
    text = yaml.safe_dump(params.to_mapping(), sort_keys=False)
    header = f"# IMU parameters used by visynth ({params.name or 'custom'}); Kalibr imu.yaml units\n"
    atomic_write(path, header + text)


def load_imu_params(name_or_path: str | os.PathLike) -> ImuParams:
    """A preset by name (``ideal``, ``euroc``, ``d435i``, ``d455``) or a path to a Kalibr imu.yaml."""
    text = str(name_or_path)
    if text in preset_names():
        params = read_imu_yaml(PRESET_DIR / f"{text}.yaml")
        return dataclasses.replace(params, name=text)
    path = Path(text)
    if path.is_file():
        return read_imu_yaml(path)
    raise ImuInputError(
        f"IMU parameters {text!r}: neither a preset ({', '.join(preset_names())}) nor an existing imu.yaml file"
    )
