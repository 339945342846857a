"""Presets and Kalibr imu.yaml: values, validation, round trip."""

from __future__ import annotations

import math

import pytest
import yaml

from visynth.imu_synth import ImuInputError, load_imu_params, preset_names
from visynth.imu_synth.params import ImuExtras, ImuParams, read_imu_yaml, write_imu_yaml

KALIBR = {
    "accelerometer_noise_density": 2.0e-3,
    "accelerometer_random_walk": 3.0e-3,
    "gyroscope_noise_density": 1.6968e-4,
    "gyroscope_random_walk": 1.9393e-5,
    "update_rate": 200.0,
    "rostopic": "/imu0",
}


def test_presets_exist_and_carry_their_sources():
    assert {"ideal", "euroc", "d435i", "d455"} <= set(preset_names())
    for name in preset_names():
        params = load_imu_params(name)
        assert params.name == name
        assert params.extras.source, f"preset {name} must say where its values come from"


def test_preset_values_match_design_reference_facts():
    euroc = load_imu_params("euroc")
    assert (euroc.gyroscope_noise_density, euroc.gyroscope_random_walk) == (1.6968e-4, 1.9393e-5)
    assert (euroc.accelerometer_noise_density, euroc.accelerometer_random_walk) == (2.0e-3, 3.0e-3)
    assert euroc.update_rate == 200.0
    d455 = load_imu_params("d455")
    assert (d455.gyroscope_noise_density, d455.gyroscope_random_walk) == (2.0544e-4, 1.1106e-5)
    assert (d455.accelerometer_noise_density, d455.accelerometer_random_walk) == (2.07649e-3, 4.1328e-4)
    assert d455.update_rate == 400.0
    d435i = load_imu_params("d435i")
    # BMI055 datasheet: 0.014 deg/s/sqrt(Hz) and 150 ug/sqrt(Hz).
    assert d435i.gyroscope_noise_density == pytest.approx(0.014 * math.pi / 180, rel=1e-4)
    assert d435i.accelerometer_noise_density == pytest.approx(150e-6 * 9.80665, rel=1e-4)
    assert d435i.update_rate == 400.0
    assert load_imu_params("ideal").is_ideal and not euroc.is_ideal


def _write(tmp_path, data, name="imu.yaml", header=""):
    path = tmp_path / name
    path.write_text(header + yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "missing",
    [
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "update_rate",
    ],
)
def test_missing_key_names_file_and_key(tmp_path, missing):
    path = _write(tmp_path, {k: v for k, v in KALIBR.items() if k != missing})
    with pytest.raises(ImuInputError) as err:
        load_imu_params(path)
    assert str(path) in str(err.value) and missing in str(err.value)


@pytest.mark.parametrize("key", ["accelerometer_noise_density", "gyroscope_random_walk"])
def test_negative_density_is_rejected(tmp_path, key):
    path = _write(tmp_path, {**KALIBR, key: -1e-3})
    with pytest.raises(ImuInputError, match=key) as err:
        load_imu_params(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("rate", [0, -200.0])
def test_non_positive_rate_is_rejected(tmp_path, rate):
    path = _write(tmp_path, {**KALIBR, "update_rate": rate})
    with pytest.raises(ImuInputError, match="update_rate"):
        load_imu_params(path)


@pytest.mark.parametrize(
    "content, match",
    [
        ({**KALIBR, "gyroscope_noise_density": "loud"}, "gyroscope_noise_density"),
        ({**KALIBR, "update_rate": True}, "update_rate"),
        ({**KALIBR, "visynth": {"gyro_noise": 1.0}}, "unknown visynth extra"),
        ({**KALIBR, "visynth": {"gyroscope_misalignment": [[0.1, 0, 0], [0, 0, 0], [0, 0, 0]]}}, "zero diagonal"),
        ({**KALIBR, "visynth": {"accelerometer_scale_error": [0.1, 0.2]}}, "shape"),
        ({**KALIBR, "visynth": {"gyroscope_saturation": 0.0}}, "saturation"),
        ({**KALIBR, "visynth": {"timestamp_jitter": -1e-3}}, "timestamp_jitter"),
        ([1, 2, 3], "mapping"),
    ],
)
def test_bad_values_are_rejected(tmp_path, content, match):
    with pytest.raises(ImuInputError, match=match):
        load_imu_params(_write(tmp_path, content))


def test_unknown_name_and_bad_yaml(tmp_path):
    with pytest.raises(ImuInputError, match="neither a preset"):
        load_imu_params("adis99999")
    broken = tmp_path / "broken.yaml"
    broken.write_text("accelerometer_noise_density: [1, 2\n")
    with pytest.raises(ImuInputError, match="not valid YAML"):
        load_imu_params(broken)


def test_kalibr_chain_file_with_opencv_header_loads(tmp_path):
    # OpenVINS-style kalibr_imu_chain.yaml: %YAML:1.0 first line, parameters under imu0.
    path = _write(tmp_path, {"imu0": {**KALIBR, "time_offset": 0.0, "model": "kalibr"}}, header="%YAML:1.0\n")
    params = load_imu_params(path)
    assert params.gyroscope_noise_density == KALIBR["gyroscope_noise_density"]
    assert params.update_rate == 200.0


def test_imu_yaml_round_trip_with_extras(tmp_path):
    extras = ImuExtras(
        gyroscope_turn_on_bias=0.01,
        gyroscope_scale_error=(0.01, 0.0, -0.02),
        accelerometer_misalignment=((0.0, 0.01, 0.0), (0.0, 0.0, 0.0), (0.02, 0.0, 0.0)),
        gyroscope_saturation=8.7,
        accelerometer_quantisation=0.002,
        timestamp_jitter=1e-4,
        gravity=9.81,
        source="unit test",
    )
    params = ImuParams(**{k: v for k, v in KALIBR.items() if k != "rostopic"}, rostopic="/cam/imu", extras=extras)
    path = tmp_path / "out" / "imu0.yaml"
    write_imu_yaml(path, params)
    back = read_imu_yaml(path)
    assert back.extras == extras
    assert back.to_mapping() == params.to_mapping()
    # Kalibr's own keys sit at the top level, as Kalibr reads them.
    data = yaml.safe_load(path.read_text())
    assert {k: data[k] for k in KALIBR} == {**KALIBR, "rostopic": "/cam/imu"}
    # An ideal preset written out carries no extras but its source.
    write_imu_yaml(tmp_path / "ideal.yaml", load_imu_params("ideal"))
    assert set(yaml.safe_load((tmp_path / "ideal.yaml").read_text())) == set(KALIBR) | {"visynth"}


def test_params_dataclass_validates_directly():
    with pytest.raises(ImuInputError, match="update_rate"):
        ImuParams(0.0, 0.0, 0.0, 0.0, update_rate=0.0)
    with pytest.raises(ImuInputError, match="gyroscope_noise_density"):
        ImuParams(0.0, 0.0, -1.0, 0.0, update_rate=100.0)
