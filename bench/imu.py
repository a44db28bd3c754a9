"""How long the sensor streams take to write, and how closely each grade's Allan deviation meets its datasheet.

Run: .venv/bin/python bench/imu.py  (needs allantools; about 10 s on one core)
"""

import math
import tempfile
import time
from pathlib import Path

import allantools
import numpy as np

from aquasim.sensors.imu import imu_grade, simulate_imu
from aquasim.sensors.streams import write_sensor_streams
from aquasim.sensors.trajectory import make_trajectory


def time_streams() -> None:
    traj = make_trajectory("vessel", None, np.random.default_rng(0))
    for frames, fps, rate in ((120, 30, 300), (18_000, 30, 300)):
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            write_sensor_streams(Path(out), traj, imu_grade("mid", rate), frames, fps, np.random.default_rng(1))
            elapsed = time.perf_counter() - start
            size = sum(p.stat().st_size for p in Path(out).iterdir()) / 1e6
        print(f"write_sensor_streams {frames} frames @ {fps} fps, IMU {rate} Hz: {elapsed:.2f} s, {size:.1f} MB")


def allan_summary(rate_hz: int = 20, seconds: int = 40_000) -> None:
    n = rate_hz * seconds
    for grade in ("low", "mid", "high"):
        config = imu_grade(grade, rate_hz)
        readings = simulate_imu(config, np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)), np.random.default_rng(2))
        _, gyro_adev, _, _ = allantools.oadev(readings.gyro[:, 0], rate=rate_hz, data_type="freq", taus=[0.05, 190.0])
        _, accel_adev, _, _ = allantools.oadev(readings.accel[:, 0], rate=rate_hz, data_type="freq", taus=[0.05, 190.0])
        arw = gyro_adev[0] * math.sqrt(0.05) * 180 / math.pi * 60
        vrw = accel_adev[0] * math.sqrt(0.05) * 60
        gyro_floor = gyro_adev[1] * 180 / math.pi * 3600
        print(
            f"{grade:>4}: ARW {arw:.4g} deg/sqrt(h), gyro ADEV(190 s) {gyro_floor:.3g} deg/h, "
            f"VRW {vrw:.3g} m/s/sqrt(h), accel ADEV(190 s) {accel_adev[1]:.3g} m/s^2"
        )


if __name__ == "__main__":
    time_streams()
    allan_summary()
