"""Strapdown integration of imu0_gt.csv (an integrator written here, on scipy rotations) reproduces groundtruth.csv."""

import csv

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aquasim.sensors.imu import imu_grade
from aquasim.sensors.streams import write_sensor_streams
from aquasim.sensors.trajectory import KINDS, make_trajectory

GRAVITY = np.array([0.0, 0.0, -9.81])  # z-up world; the IMU measures f = R^T (a - g)


def read_rows(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if not r[0].startswith("#")]
    return np.array([int(r[0]) for r in rows]), np.array([[float(v) for v in r[1:]] for r in rows])


def strapdown(t_ns, gyro, accel, position, velocity, attitude):
    """Second-order strapdown: rotation by the mean rate, trapezoidal velocity, exact position for linear accel."""
    positions, attitudes = [position.copy()], [attitude]
    for k in range(len(t_ns) - 1):
        dt = (t_ns[k + 1] - t_ns[k]) * 1e-9
        next_attitude = attitude * Rotation.from_rotvec(0.5 * (gyro[k] + gyro[k + 1]) * dt)
        a0 = attitude.apply(accel[k]) + GRAVITY
        a1 = next_attitude.apply(accel[k + 1]) + GRAVITY
        position = position + velocity * dt + (2 * a0 + a1) / 6 * dt * dt
        velocity = velocity + 0.5 * (a0 + a1) * dt
        attitude = next_attitude
        positions.append(position.copy())
        attitudes.append(attitude)
    return np.array(positions), Rotation.concatenate(attitudes)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_integrating_true_imu_reproduces_groundtruth(kind, tmp_path):
    traj = make_trajectory(kind, None, np.random.default_rng(21))
    # 200 frames at 20 fps = 10 s of 200 Hz IMU.
    write_sensor_streams(tmp_path, traj, imu_grade("mid"), frame_count=200, fps=20, rng=np.random.default_rng(0))
    t_ns, imu = read_rows(tmp_path / "imu0_gt.csv")
    gt_ns, gt = read_rows(tmp_path / "groundtruth.csv")
    np.testing.assert_array_equal(t_ns, gt_ns)
    assert (t_ns[-1] - t_ns[0]) * 1e-9 == pytest.approx(10.0)

    truth_att = Rotation.from_quat(gt[:, [4, 5, 6, 3]])  # scipy wants x, y, z, w
    positions, attitudes = strapdown(t_ns, imu[:, :3], imu[:, 3:], gt[0, 0:3], gt[0, 7:10], truth_att[0])

    position_error = np.linalg.norm(positions - gt[:, 0:3], axis=1).max()
    attitude_error_deg = np.degrees((truth_att.inv() * attitudes).magnitude()).max()
    # Measured at worst (bobbing): 0.327 mm and 1.09e-4 deg (rov 0.018 mm, 5e-6 deg; vessel 0.14 mm, 3e-5 deg):
    # the integrator's own second-order error at 200 Hz. docs/sensors.md promises 0.5 mm and 2e-4 deg over 10 s.
    assert position_error < 0.5e-3, position_error
    assert attitude_error_deg < 2e-4, attitude_error_deg
    # It is the integration that is right, not the motion that is small.
    assert np.linalg.norm(gt[-1, 0:3] - gt[0, 0:3]) > 0.2
