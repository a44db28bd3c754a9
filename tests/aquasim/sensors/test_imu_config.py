"""IMU configuration: grade units, the specific-force sign, scene-data parsing and one-line errors for bad input."""

import math

import numpy as np
import pytest

from aquasim.errors import AquaSimError
from aquasim.sensors.imu import (
    ImuConfig,
    PsdVibration,
    SensorErrors,
    SineVibration,
    imu_config_from_mapping,
    imu_grade,
    kalibr_imu_parameters,
    true_imu,
)
from aquasim.sensors.streams import imu_timestamps_ns
from aquasim.sensors.trajectory import make_trajectory


def test_level_static_imu_reads_gravity_upward():
    still = make_trajectory(
        "rov",
        {
            "speed_m_s": 0.0,
            "heave_amplitude_m": 0.0,
            "sway_amplitude_m": 0.0,
            "roll_amplitude_rad": 0.0,
            "pitch_amplitude_rad": 0.0,
            "yaw_amplitude_rad": 0.0,
            "heading_rad": 1.0,
        },
    )
    gyro, accel = true_imu(still.state(np.linspace(0.0, 1.0, 5)))
    np.testing.assert_allclose(accel, np.tile([0.0, 0.0, 9.81], (5, 1)), atol=1e-12)
    np.testing.assert_allclose(gyro, 0.0, atol=1e-15)
    # Nose down by 90 deg would be singular; 30 deg nose down (positive pitch in FLU) tips gravity onto -x.
    tilted = make_trajectory(
        "rov",
        {
            "speed_m_s": 0.0,
            "heave_amplitude_m": 0.0,
            "sway_amplitude_m": 0.0,
            "roll_amplitude_rad": 0.0,
            "pitch_amplitude_rad": 0.0,
            "yaw_amplitude_rad": 0.0,
            "pitch_rad": math.radians(30),
        },
    )
    _, accel = true_imu(tilted.state(np.zeros(1)))
    np.testing.assert_allclose(accel[0], [-9.81 * 0.5, 0.0, 9.81 * math.cos(math.radians(30))], atol=1e-12)


def test_grades_convert_datasheet_units_to_kalibr():
    mid = kalibr_imu_parameters(imu_grade("mid", rate_hz=400))
    assert mid["gyroscope_noise_density"] == pytest.approx(0.25 * math.pi / 180 / 60)  # 7.27e-5 rad/s/sqrt(Hz)
    assert mid["accelerometer_noise_density"] == pytest.approx(0.03 / 60)
    assert mid["gyroscope_random_walk"] == pytest.approx(3.5 * math.pi / 180 / 3600 * math.sqrt(2 / 100))
    assert mid["accelerometer_random_walk"] == pytest.approx(5e-5 * math.sqrt(2 / 100))
    assert mid["update_rate"] == 400.0
    high = imu_grade("high")
    assert high.gyro.bias_instability == pytest.approx(0.1 * math.pi / 180 / 3600)
    assert high.accel.noise_density == pytest.approx(2.5e-5 / 60) and high.rate_hz == 200


def test_scene_mapping_overrides_a_grade_or_builds_a_custom_sensor():
    config = imu_config_from_mapping(
        {
            "grade": "low",
            "rate_hz": 400,
            "accel": {
                "constant_bias": [0.01, 0.0, -0.02],
                "vibration": {"kind": "psd", "table": [[1, 1e-4, 1e-4, 1e-4], [150, 1e-4, 1e-4, 1e-4]]},
            },
        }
    )
    assert config.gyro == imu_grade("low").gyro
    assert config.accel.noise_density == imu_grade("low").accel.noise_density
    assert config.accel.constant_bias == (0.01, 0.0, -0.02)
    assert config.accel.vibration.table[-1] == (150, 1e-4, 1e-4, 1e-4)
    custom = imu_config_from_mapping(
        {
            "grade": "custom",
            "gyro": {
                "noise_density": 1e-4,
                "bias_instability": 1e-5,
                "correlation_time_s": 30.0,
                "vibration": {"kind": "sine", "amplitude": [0.1, 0.1, 0.1], "frequency_hz": 40},
            },
            "accel": {"noise_density": 2e-3, "bias_instability": 1e-4},
        }
    )
    assert custom.gyro.correlation_time_s == 30.0 and custom.accel.correlation_time_s == 100.0
    assert custom.grade == "custom" and custom.rate_hz == 200


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: imu_grade("consumer"), ["consumer", "low", "mid", "high"]),
        (lambda: SensorErrors(noise_density=-1e-3, bias_instability=0.0), ["noise_density", "-0.001", ">= 0"]),
        (lambda: SensorErrors(1e-3, 1e-4, correlation_time_s=0.0), ["correlation_time_s", "> 0"]),
        (
            lambda: ImuConfig(
                imu_grade("low").gyro,
                SensorErrors(1e-3, 0.0, vibration=PsdVibration(((10, 1, 1, 1), (150, 1, 1, 1)))),
                rate_hz=200,
            ),
            ["accel vibration frequency_hz", "150", "Nyquist", "100"],
        ),
        (
            lambda: ImuConfig(
                SensorErrors(1e-3, 0.0, vibration=SineVibration((1, 1, 1), 100.0)), imu_grade("low").accel
            ),
            ["gyro vibration frequency_hz", "100"],
        ),
        (lambda: PsdVibration(((10, 1, 1, 1), (5, 1, 1, 1))), ["frequencies", "increasing"]),
        (lambda: ImuConfig(imu_grade("low").gyro, imu_grade("low").accel, rate_hz=199.5), ["rate_hz", "199.5"]),
        (lambda: imu_timestamps_ns(120, 30, 200), ["rate_hz", "200", "fps=30", "210"]),
        (lambda: imu_config_from_mapping({"grade": "custom", "accel": {"noise_density": 1e-3}}), ["noise_density"]),
        (lambda: imu_config_from_mapping({"grade": "mid", "gyro": {"arw": 0.1}}), ["arw", "noise_density"]),
        (lambda: imu_config_from_mapping({"gyro": {"vibration": {"kind": "chirp"}}}), ["kind", "chirp", "psd"]),
    ],
)
def test_bad_input_gives_a_one_line_error_naming_the_field(call, words):
    with pytest.raises(AquaSimError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and all(w in message for w in words), message
