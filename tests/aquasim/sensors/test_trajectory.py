"""Trajectories: exact derivatives (finite differences, scipy rotations), sensible motion, rig mounting."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aquasim.errors import AquaSimError
from aquasim.sensors.trajectory import (
    KINDS,
    BobbingParams,
    camera_poses,
    default_T_cam0_imu,
    make_trajectory,
)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_derivatives_match_finite_differences(kind):
    traj = make_trajectory(kind, None, np.random.default_rng(3))
    t = np.linspace(0.3, 9.7, 41)
    h = 1e-5
    now, before, after = traj.state(t), traj.state(t - h), traj.state(t + h)
    np.testing.assert_allclose(now.velocity, (after.position - before.position) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(now.acceleration, (after.velocity - before.velocity) / (2 * h), atol=1e-6)
    # Body rate from the rotation itself: R(t-h)^T R(t+h) = exp(2h [w_body]x) to second order.
    relative = Rotation.from_matrix(before.rotation).inv() * Rotation.from_matrix(after.rotation)
    np.testing.assert_allclose(now.angular_velocity, relative.as_rotvec() / (2 * h), atol=1e-6)
    # Quaternion and matrix describe the same rotation, z-y-x as documented.
    scipy_q = Rotation.from_matrix(now.rotation).as_quat()  # x, y, z, w
    dots = np.abs(np.sum(scipy_q[:, [3, 0, 1, 2]] * now.quaternion, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_motion_is_visible_and_stays_in_the_patch(kind):
    traj = make_trajectory(kind, None, np.random.default_rng(11))
    T_cam0_imu = default_T_cam0_imu()
    clip = camera_poses(traj, T_cam0_imu, np.arange(120) / 30.0)  # 120 frames at 30 fps
    spread = np.ptp(clip[:, :3, 3], axis=0).max()
    turned = Rotation.from_matrix(clip[0, :3, :3]).inv() * Rotation.from_matrix(clip[:, :3, :3])
    rotation_deg = np.degrees(turned.magnitude()).max()
    assert 0.1 <= spread <= 3.0, spread
    assert 2.0 <= rotation_deg <= 20.0, rotation_deg

    ten_s = camera_poses(traj, T_cam0_imu, np.linspace(0.0, 10.0, 1001))[:, :3, 3]
    assert np.all(np.abs(ten_s[:, :2]) < 20.0)
    heights = ten_s[:, 2]
    if kind == "rov":
        assert np.all((heights < -1.0) & (heights > -3.0)), (heights.min(), heights.max())
    else:
        assert np.all((heights > 0.3) & (heights < 1.5)), (heights.min(), heights.max())


def test_phases_come_from_the_generator_only():
    a = make_trajectory("vessel", None, np.random.default_rng(5))
    b = make_trajectory("vessel", None, np.random.default_rng(5))
    c = make_trajectory("vessel", None, np.random.default_rng(6))
    assert a == b and a != c
    assert all(o.phase_rad == 0.0 for o in make_trajectory("vessel").heave)


def test_parameters_shape_the_motion():
    traj = make_trajectory(
        "rov",
        {
            "depth_m": 2.5,
            "speed_m_s": 0.5,
            "heading_rad": math.pi / 2,
            "start_xy": [1.0, -2.0],
            "heave_amplitude_m": 0.0,
            "sway_amplitude_m": 0.0,
        },
    )
    s = traj.state(np.array([0.0, 4.0]))
    np.testing.assert_allclose(s.position, [[1.0, -2.0, -2.5], [1.0, 0.0, -2.5]], atol=1e-12)
    bob = make_trajectory("bobbing", BobbingParams(heave_amplitude_m=0.2, speed_m_s=0.0, heave_period_s=2.0))
    z = bob.state(np.linspace(0.0, 2.0, 2001)).position
    assert np.ptp(z[:, 2]) == pytest.approx(0.4, rel=1e-6)
    assert np.ptp(z[:, 0]) == pytest.approx(0.4, rel=1e-6)  # orbital surge, same amplitude


def test_default_mount_looks_forward_with_cam0_on_the_left():
    T_cam0_imu = default_T_cam0_imu(0.2)
    ahead_up_left = np.array([5.0, 1.0, 1.0, 1.0])  # body FLU: ahead, left, up
    x, y, z, _ = T_cam0_imu @ ahead_up_left
    assert z == pytest.approx(4.95) and x < 0 and y < 0  # in front, left of centre (x<0), above (y<0)
    cam0_in_body = np.linalg.inv(T_cam0_imu)[:3, 3]
    np.testing.assert_allclose(cam0_in_body, [0.05, 0.1, 0.0])
    T_cam1_cam0 = np.eye(4)
    T_cam1_cam0[0, 3] = -0.2  # cam1 sits 0.2 m along +x of cam0
    np.testing.assert_allclose(np.linalg.inv(T_cam1_cam0 @ T_cam0_imu)[:3, 3], [0.05, -0.1, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: make_trajectory("submarine"), ["submarine", "vessel"]),
        (lambda: make_trajectory("vessel", {"hieght_m": 1.0}), ["hieght_m", "height_m"]),
        (lambda: make_trajectory("vessel", {"roll_period_s": -1.0}), ["roll_period_s", "-1.0"]),
        (lambda: make_trajectory("vessel", {"height_m": 0.05}), ["height_m", "0.05"]),
        (lambda: make_trajectory("rov", {"depth_m": -2.0}), ["depth_m", "-2.0"]),
        (lambda: make_trajectory("bobbing", {"pitch_amplitude_rad": 2.0}), ["pitch_amplitude_rad", "2.0"]),
        (lambda: camera_poses(make_trajectory("rov"), np.eye(4) * 2, np.zeros(1)), ["T_cam_imu"]),
    ],
)
def test_bad_input_names_the_field(call, words):
    with pytest.raises(AquaSimError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and all(w in message for w in words), message
