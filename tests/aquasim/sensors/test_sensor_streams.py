"""Sensor files: EuRoC headers, one clock with the frames, camera poses equal to groundtruth composed with T_cam_imu."""

import csv
import math

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from aquasim.sensors.imu import imu_grade
from aquasim.sensors.streams import frame_timestamps_ns, write_sensor_streams
from aquasim.sensors.trajectory import camera_poses, default_T_cam0_imu, make_trajectory

IMU_COLUMNS = [
    "#timestamp [ns]",
    "w_RS_S_x [rad s^-1]",
    "w_RS_S_y [rad s^-1]",
    "w_RS_S_z [rad s^-1]",
    "a_RS_S_x [m s^-2]",
    "a_RS_S_y [m s^-2]",
    "a_RS_S_z [m s^-2]",
]
GROUNDTRUTH_COLUMNS = [
    "#timestamp",
    "p_RS_R_x [m]",
    "p_RS_R_y [m]",
    "p_RS_R_z [m]",
    "q_RS_w []",
    "q_RS_x []",
    "q_RS_y []",
    "q_RS_z []",
    "v_RS_R_x [m s^-1]",
    "v_RS_R_y [m s^-1]",
    "v_RS_R_z [m s^-1]",
    "b_w_RS_S_x [rad s^-1]",
    "b_w_RS_S_y [rad s^-1]",
    "b_w_RS_S_z [rad s^-1]",
    "b_a_RS_S_x [m s^-2]",
    "b_a_RS_S_y [m s^-2]",
    "b_a_RS_S_z [m s^-2]",
]
FPS, FRAMES, RATE = 30, 120, 300


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [c.strip() for c in rows[0]]
    return header, np.array([int(r[0]) for r in rows[1:]]), np.array([[float(v) for v in r[1:]] for r in rows[1:]])


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq")
    traj = make_trajectory("vessel", None, np.random.default_rng(4))
    files = write_sensor_streams(out, traj, imu_grade("low", rate_hz=RATE), FRAMES, FPS, np.random.default_rng(5))
    return out, traj, files


def test_files_have_euroc_columns_on_the_frame_clock(sequence):
    out, _, files = sequence
    assert files == {
        "imu": "imu0.csv",
        "imu_gt": "imu0_gt.csv",
        "groundtruth": "groundtruth.csv",
        "imu_calib": "imu.yaml",
    }
    assert sorted(p.name for p in out.iterdir()) == sorted(files.values())  # no temporary files left behind
    imu_header, imu_ns, _ = read(out / "imu0.csv")
    gt_header, gt_ns, gt = read(out / "groundtruth.csv")
    assert imu_header == IMU_COLUMNS and read(out / "imu0_gt.csv")[0] == IMU_COLUMNS
    assert gt_header == GROUNDTRUTH_COLUMNS
    np.testing.assert_array_equal(imu_ns, gt_ns)
    # 10 samples per frame interval, covering the whole 4 s sequence, timestamps exact nanoseconds.
    assert len(imu_ns) == FRAMES * RATE // FPS + 1 and imu_ns[0] == 0 and imu_ns[-1] == 4 * 10**9
    np.testing.assert_array_equal(imu_ns, [round(k * 1e9 / RATE) for k in range(len(imu_ns))])
    frames_ns = frame_timestamps_ns(FRAMES, FPS)
    assert frames_ns[1] == 33333333 and frames_ns[2] == 66666667
    np.testing.assert_array_equal(frames_ns, [round(i * 1e9 / FPS) for i in range(FRAMES)])
    assert set(frames_ns) <= set(imu_ns)
    np.testing.assert_allclose(np.linalg.norm(gt[:, 3:7], axis=1), 1.0, atol=1e-10)


def test_noisy_minus_true_is_bias_plus_white_noise(sequence):
    out, _, _ = sequence
    _, _, noisy = read(out / "imu0.csv")
    _, _, true = read(out / "imu0_gt.csv")
    _, _, gt = read(out / "groundtruth.csv")
    residual = noisy - true - gt[:, 10:16]  # bias columns b_w, b_a
    low = imu_grade("low")
    expected = [low.gyro.noise_density * math.sqrt(RATE)] * 3 + [low.accel.noise_density * math.sqrt(RATE)] * 3
    np.testing.assert_allclose(residual.std(axis=0), expected, rtol=0.08)
    assert np.abs(gt[:, 10:16]).max() > 0  # the drift is really there and reported


def test_imu_yaml_is_kalibr_and_matches_the_grade(sequence):
    out, _, _ = sequence
    values = yaml.safe_load((out / "imu.yaml").read_text())
    assert values["update_rate"] == RATE and values["rostopic"] == "/imu0"
    assert values["gyroscope_noise_density"] == pytest.approx(0.75 * math.pi / 180 / 60)
    assert values["accelerometer_noise_density"] == pytest.approx(0.05 / 60)
    assert values["gyroscope_random_walk"] == pytest.approx(10 * math.pi / 180 / 3600 * math.sqrt(0.02))
    assert values["accelerometer_random_walk"] == pytest.approx(2e-4 * math.sqrt(0.02))


def test_camera_poses_equal_groundtruth_composed_with_T_cam_imu(sequence):
    out, traj, _ = sequence
    _, gt_ns, gt = read(out / "groundtruth.csv")
    frames_ns = frame_timestamps_ns(FRAMES, FPS)
    rows = np.searchsorted(gt_ns, frames_ns)
    T_world_imu = np.tile(np.eye(4), (FRAMES, 1, 1))
    T_world_imu[:, :3, :3] = Rotation.from_quat(gt[rows][:, [4, 5, 6, 3]]).as_matrix()
    T_world_imu[:, :3, 3] = gt[rows, 0:3]
    T_cam0_imu = default_T_cam0_imu(0.12)
    T_cam1_cam0 = np.eye(4)
    T_cam1_cam0[0, 3] = -0.12
    for T_cam_imu in (T_cam0_imu, T_cam1_cam0 @ T_cam0_imu):
        expected = T_world_imu @ np.linalg.inv(T_cam_imu)
        np.testing.assert_allclose(camera_poses(traj, T_cam_imu, frames_ns / 1e9), expected, atol=1e-6, rtol=0)


def test_same_seed_same_bytes(sequence, tmp_path):
    out, traj, _ = sequence
    write_sensor_streams(tmp_path / "a", traj, imu_grade("low", rate_hz=RATE), FRAMES, FPS, np.random.default_rng(5))
    write_sensor_streams(tmp_path / "b", traj, imu_grade("low", rate_hz=RATE), FRAMES, FPS, np.random.default_rng(6))
    for name in ("imu0.csv", "imu0_gt.csv", "groundtruth.csv", "imu.yaml"):
        assert (tmp_path / "a" / name).read_bytes() == (out / name).read_bytes()
    assert (tmp_path / "b" / "imu0.csv").read_bytes() != (out / "imu0.csv").read_bytes()
    assert (tmp_path / "b" / "imu0_gt.csv").read_bytes() == (out / "imu0_gt.csv").read_bytes()
