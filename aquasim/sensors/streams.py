"""Sensor files of a sequence: imu0.csv, imu0_gt.csv, groundtruth.csv (EuRoC columns) and imu.yaml (Kalibr).

Timestamps are integer nanoseconds on the camera clock: frame i is at round(i * 1e9 / fps)
and IMU sample k at round(k * 1e9 / rate_hz). The IMU rate must be a whole multiple of the
frame rate, so every frame timestamp is also an IMU and ground-truth timestamp and camera
poses can be read off groundtruth.csv without interpolation.
"""

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from aquasim.contract.files import write_bytes
from aquasim.errors import AquaSimError
from aquasim.sensors.imu import ImuConfig, kalibr_imu_parameters, simulate_imu, true_imu
from aquasim.sensors.trajectory import WaveTrajectory, check_field, is_finite_number

IMU_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
GROUNDTRUTH_HEADER = (
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
    "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
    "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
    "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
)
NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class ImuSamples:
    """Rows of an EuRoC imu0/data.csv: (N,) int64 ns, (N,3) rad/s, (N,3) m/s^2."""

    timestamps_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray


@dataclass(frozen=True)
class GroundTruth:
    """Rows of an EuRoC state_groundtruth_estimate0/data.csv; R = world, S = IMU."""

    timestamps_ns: np.ndarray
    position: np.ndarray  # (N,3) p_RS_R
    quaternion: np.ndarray  # (N,4) q_RS, w first
    velocity: np.ndarray  # (N,3) v_RS_R
    gyro_bias: np.ndarray  # (N,3) b_w_RS_S
    accel_bias: np.ndarray  # (N,3) b_a_RS_S


def _whole_number(value: object, field: str) -> int:
    ok = is_finite_number(value) and value > 0 and float(value).is_integer()
    check_field(ok, field, value, "a whole number > 0")
    return int(value)


def _round_div(numerator: np.ndarray, denominator: int) -> np.ndarray:
    """Exact round(numerator / denominator) on integers, ties to even like Python's round."""
    q, r = np.divmod(numerator, denominator)
    up = (2 * r > denominator) | ((2 * r == denominator) & (q % 2 == 1))
    return q + up


def frame_timestamps_ns(frame_count: int, fps: float) -> np.ndarray:
    """(frame_count,) int64 timestamps round(i * 1e9 / fps) of the camera frames."""
    fps = _whole_number(fps, "fps")
    frame_count = _whole_number(frame_count, "frame_count")
    return _round_div(np.arange(frame_count, dtype=np.int64) * NS_PER_S, fps)


def imu_timestamps_ns(frame_count: int, fps: float, rate_hz: int) -> np.ndarray:
    """IMU timestamps covering frame_count frame intervals: k = 0 .. frame_count * rate_hz / fps inclusive."""
    fps = _whole_number(fps, "fps")
    frame_count = _whole_number(frame_count, "frame_count")
    example = fps * math.ceil(200 / fps)
    check_field(
        rate_hz % fps == 0,
        "imu rate_hz",
        rate_hz,
        f"a whole multiple of fps={fps} so that every frame has an IMU sample (e.g. {example})",
    )
    count = frame_count * (rate_hz // fps) + 1
    return _round_div(np.arange(count, dtype=np.int64) * NS_PER_S, rate_hz)


def _csv_text(header: str, timestamps_ns: np.ndarray, columns: np.ndarray) -> str:
    body = io.StringIO()
    np.savetxt(body, columns, fmt="%.12g", delimiter=",")
    rows = body.getvalue().splitlines()
    return "\n".join([header] + [f"{int(t)},{row}" for t, row in zip(timestamps_ns, rows)]) + "\n"


def _read_csv(path: Path, columns: int) -> tuple[np.ndarray, np.ndarray]:
    path = Path(path)
    if not path.is_file():
        raise AquaSimError(f"{path} is missing; allowed: an EuRoC-style CSV written by aquasim")
    values = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
    if values.shape[1] != columns:
        raise AquaSimError(f"{path} has {values.shape[1]} columns; allowed: {columns}")
    timestamps = np.loadtxt(path, delimiter=",", comments="#", usecols=0, dtype=np.int64, ndmin=1)
    return timestamps, values[:, 1:]


def write_imu_csv(path: Path, samples: ImuSamples) -> None:
    """imu0.csv / imu0_gt.csv in EuRoC imu0/data.csv columns."""
    columns = np.hstack([samples.gyro, samples.accel])
    write_bytes(path, _csv_text(IMU_HEADER, samples.timestamps_ns, columns).encode())


def read_imu_csv(path: Path) -> ImuSamples:
    timestamps, values = _read_csv(path, 7)
    return ImuSamples(timestamps_ns=timestamps, gyro=values[:, 0:3], accel=values[:, 3:6])


def write_groundtruth_csv(path: Path, truth: GroundTruth) -> None:
    """groundtruth.csv in EuRoC state_groundtruth_estimate0/data.csv columns."""
    columns = np.hstack([truth.position, truth.quaternion, truth.velocity, truth.gyro_bias, truth.accel_bias])
    write_bytes(path, _csv_text(GROUNDTRUTH_HEADER, truth.timestamps_ns, columns).encode())


def read_groundtruth_csv(path: Path) -> GroundTruth:
    timestamps, values = _read_csv(path, 17)
    return GroundTruth(
        timestamps_ns=timestamps,
        position=values[:, 0:3],
        quaternion=values[:, 3:7],
        velocity=values[:, 7:10],
        gyro_bias=values[:, 10:13],
        accel_bias=values[:, 13:16],
    )


IMU_YAML_COMMENT = """\
# Kalibr IMU noise model of the simulated sensor (grade: {grade}); continuous-time, SI units.
# *_noise_density: the white-noise density the simulator used
#   gyro [rad/s/sqrt(Hz)] = ARW [deg/sqrt(h)] * pi/180 / 60; accel [m/s^2/sqrt(Hz)] = VRW [m/s/sqrt(h)] / 60.
# *_random_walk: bias_instability * sqrt(2 / correlation_time_s), the random walk that matches the
#   Gauss-Markov drift for times much shorter than its correlation time. Vibration is not included.
"""


def write_imu_yaml(path: Path, config: ImuConfig) -> None:
    """imu.yaml in Kalibr's IMU format, consistent with the simulated errors."""
    values = dict(kalibr_imu_parameters(config), rostopic="/imu0")
    text = IMU_YAML_COMMENT.format(grade=config.grade) + yaml.safe_dump(values, sort_keys=False)
    write_bytes(path, text.encode())


def read_imu_yaml(path: Path) -> dict[str, object]:
    path = Path(path)
    if not path.is_file():
        raise AquaSimError(f"{path} is missing; allowed: a Kalibr imu.yaml written by aquasim")
    return yaml.safe_load(path.read_text())


SENSOR_FILES = {"imu": "imu0.csv", "imu_gt": "imu0_gt.csv", "groundtruth": "groundtruth.csv", "imu_calib": "imu.yaml"}


def write_sensor_streams(
    sequence_dir: Path,
    trajectory: WaveTrajectory,
    imu_config: ImuConfig,
    frame_count: int,
    fps: float,
    rng: np.random.Generator,
) -> dict[str, str]:
    """Simulate the IMU along the trajectory for frame_count frames and write the four sensor files.

    Returns the written names relative to sequence_dir, keyed like the manifest's "files".
    """
    timestamps = imu_timestamps_ns(frame_count, fps, imu_config.rate_hz)
    state = trajectory.state(timestamps / NS_PER_S)
    gyro, accel = true_imu(state)
    readings = simulate_imu(imu_config, gyro, accel, rng)

    sequence_dir = Path(sequence_dir)
    sequence_dir.mkdir(parents=True, exist_ok=True)
    write_imu_csv(sequence_dir / SENSOR_FILES["imu"], ImuSamples(timestamps, readings.gyro, readings.accel))
    write_imu_csv(sequence_dir / SENSOR_FILES["imu_gt"], ImuSamples(timestamps, gyro, accel))
    truth = GroundTruth(
        timestamps, state.position, state.quaternion, state.velocity, readings.gyro_bias, readings.accel_bias
    )
    write_groundtruth_csv(sequence_dir / SENSOR_FILES["groundtruth"], truth)
    write_imu_yaml(sequence_dir / SENSOR_FILES["imu_calib"], imu_config)
    return dict(SENSOR_FILES)
