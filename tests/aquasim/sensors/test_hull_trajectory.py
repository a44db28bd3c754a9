"""A hull rig riding a wavy surface: the IMU integrates to its poses, its cameras stay under the hull's waterplane
at the drawn depth and pitch, and hull scenes draw and refuse what docs/scenes.md says."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from aquasim.errors import AquaSimError
from aquasim.scene.camera import Intrinsics
from aquasim.scene.floating import displaced_surface_height, hull_points, ride_hull, surface_height
from aquasim.scene.spec import load_scene, sample_scene
from aquasim.sensors.imu import imu_grade
from aquasim.sensors.streams import frame_timestamps_ns, write_sensor_streams
from aquasim.sensors.trajectory import HullTrajectory, camera_poses, default_T_cam0_imu
from tests.aquasim.sensors.test_strapdown import read_rows, strapdown

SIZE_M, STEP_M = 30.0, 0.25
#: Three travelling waves (amplitude m, wavelength m, direction rad, phase rad): a 0.5 m sea of 4 to 9 m waves.
WAVES = ((0.12, 9.0, 0.3, 0.0), (0.07, 5.5, 1.9, 1.0), (0.05, 4.0, -0.8, 2.0))


def surface(xy: np.ndarray, t: float) -> np.ndarray:
    """Deep-water travelling waves: z at world xy (k, 2) at time t."""
    z = np.zeros(len(xy))
    for amplitude, wavelength, direction, phase in WAVES:
        k = 2 * math.pi / wavelength
        omega = math.sqrt(9.81 * k)
        along = xy @ np.array([math.cos(direction), math.sin(direction)])
        z += amplitude * np.cos(k * along - omega * t + phase)
    return z


def grids(times) -> list[np.ndarray]:
    """The surface on the water grid's layout (row = y, col = x), as the renderer's displaced grid gives it."""
    coords = np.linspace(-SIZE_M / 2, SIZE_M / 2, round(SIZE_M / STEP_M) + 1)
    gx, gy = np.meshgrid(coords, coords)
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    return [surface(xy, t).reshape(gx.shape) for t in times]


def riding(frames=200, fps=20, **fields):
    hull = HullTrajectory(
        origin=(-4.0, -1.0), heading_rad=0.4, speed_m_s=0.8, pitch_rad=math.radians(-20), depth_m=0.08, **fields
    )
    times = frame_timestamps_ns(frames + 1, fps) / 1e9
    return ride_hull(hull, times, grids(times), SIZE_M), times


def integration_errors(hull, rate_hz: int, directory):
    """Largest position [m] and attitude [deg] errors of strapdown-integrating the true IMU over the sequence."""
    write_sensor_streams(directory, hull, imu_grade("mid", rate_hz), 200, 20, rng=np.random.default_rng(0))
    t_ns, imu = read_rows(directory / "imu0_gt.csv")
    _, gt = read_rows(directory / "groundtruth.csv")
    truth = Rotation.from_quat(gt[:, [4, 5, 6, 3]])
    positions, attitudes = strapdown(t_ns, imu[:, :3], imu[:, 3:], gt[0, 0:3], gt[0, 7:10], truth[0])
    errors = (
        np.linalg.norm(positions - gt[:, 0:3], axis=1).max(),
        np.degrees((truth.inv() * attitudes).magnitude()).max(),
    )
    return errors, gt


def test_integrating_a_riding_hulls_true_imu_reproduces_its_groundtruth(tmp_path):
    hull, _ = riding()
    (coarse_position, coarse_attitude), gt = integration_errors(hull, 200, tmp_path / "200")
    (fine_position, fine_attitude), _ = integration_errors(hull, 400, tmp_path / "400")
    # Measured: 0.047 mm and 2.3e-4 deg at 200 Hz over 10 s, 0.012 mm and 5.7e-5 deg at 400 Hz: the integrator's
    # own second-order error, a quarter at twice the rate (an IMU inconsistent with the poses would keep it).
    assert coarse_position < 0.5e-3 and coarse_attitude < 5e-4, (coarse_position, coarse_attitude)
    assert fine_attitude < coarse_attitude / 3 and fine_position < 0.5e-3, (fine_position, fine_attitude)
    # It is the integration that is right, not the motion that is small: the hull heaves, rolls and pitches.
    assert np.ptp(gt[:, 2]) > 0.1
    assert np.degrees(np.ptp(hull.roll_rad)) > 2 and np.degrees(np.ptp(hull.wave_pitch_rad)) > 2


def test_heights_are_read_where_choppy_waves_carry_them():
    """A Gerstner wave (rest x0 moves to x0 - c A sin(k x0), at height A cos(k x0)): its height at x is found by
    root-finding here, against the grid of its displaced points that the renderer would hand over."""
    amplitude, k, chop, size = 0.15, 2 * math.pi / 3.0, 0.8, 20.0
    rest = np.linspace(-size / 2, size / 2, 201)
    gx, gy = np.meshgrid(rest, rest)
    grid = np.stack([gx - chop * amplitude * np.sin(k * gx), gy, amplitude * np.cos(k * gx)], axis=-1)
    xy = np.random.default_rng(3).uniform(-6, 6, (200, 2))
    origins = [brentq(lambda x0, x=x: x0 - chop * amplitude * np.sin(k * x0) - x, x - 1, x + 1) for x in xy[:, 0]]
    truth = amplitude * np.cos(k * np.array(origins))
    # Measured: within 0.81 mm (the bilinear reading of a 0.1 m grid), where the z read at xy is 37 mm off.
    np.testing.assert_allclose(displaced_surface_height(grid, size, xy), truth, atol=1.5e-3)
    assert np.abs(surface_height(grid[..., 2], size, xy) - truth).max() > 0.02  # the grid's z read at xy is not


def test_between_frames_the_hull_follows_scipys_natural_spline_through_its_frame_samples():
    hull, times = riding(frames=40)
    t = np.linspace(times[0], times[-1], 997)
    state = hull.state(t)
    height = CubicSpline(hull.sample_times_s, hull.height_m, bc_type="natural")
    for order, got in enumerate((state.position[:, 2], state.velocity[:, 2], state.acceleration[:, 2])):
        np.testing.assert_allclose(got, height(t, order), atol=1e-9)
    np.testing.assert_allclose(hull.poses(times)[:, 2, 3], hull.height_m, atol=1e-12)  # through every frame's


def test_the_cameras_hang_at_the_drawn_depth_under_the_hulls_mean_surface_looking_at_the_drawn_pitch():
    hull, times = riding(frames=60)
    T_cam0_imu = default_T_cam0_imu(0.2, hull.rig_offset_m)
    T_cam1_imu = default_T_cam0_imu(0.2, hull.rig_offset_m)
    T_cam1_imu[0, 3] -= 0.2  # cam1 sits the baseline along cam0's +x
    for frame, t in enumerate(times):
        cam0, cam1 = camera_poses(hull, T_cam0_imu, [t])[0], camera_poses(hull, T_cam1_imu, [t])[0]
        # The mean surface under the hull, fitted here to the waves themselves (not to the grid the hull read).
        centre = hull.poses([t])[0, :2, 3]
        points = hull_points(hull, 0.1) + centre
        design = np.column_stack([np.ones(len(points)), points - centre])
        (height, slope_x, slope_y), *_ = np.linalg.lstsq(design, surface(points, t), rcond=None)
        midpoint = (cam0[:3, 3] + cam1[:3, 3]) / 2
        plane = height + np.array([slope_x, slope_y]) @ (midpoint[:2] - centre)
        assert plane - midpoint[2] == pytest.approx(0.08, abs=3e-3), frame  # the grid's bilinear reading: mm
        assert 0.05 <= plane - midpoint[2] <= 0.6
        # The optical axis' elevation over the waterplane is the look pitch (- up), up to the hull's few degrees
        # of roll mixing into it.
        normal = np.array([-slope_x, -slope_y, 1.0]) / np.linalg.norm([slope_x, slope_y, 1.0])
        elevation = math.degrees(math.asin(cam0[:3, 2] @ normal))
        assert elevation == pytest.approx(20.0, abs=0.5), frame


def horizontal_fov_deg(K: np.ndarray, D, width: int) -> float:
    """The angle between the rays of the image's left and right edges on the principal row, by inverting the
    radial polynomial x (1 + k1 x^2 + k2 x^4) with a root finder (a lens drawn without tangential terms)."""
    k1, k2, p1, p2 = D
    assert p1 == p2 == 0

    def ray_angle(u: float) -> float:
        distorted = abs(u - K[0, 2]) / K[0, 0]
        x = brentq(lambda x: x * (1 + k1 * x * x + k2 * x**4) - distorted, 0.0, 5.0)
        return math.degrees(math.atan(x))

    return ray_angle(-0.5) + ray_angle(width - 0.5)


def test_hull_scenes_draw_below_the_water_within_the_documented_ranges():
    spec = load_scene("hull_gopro")
    lenses, fields_of_view = set(), []
    for seed in range(12):
        desc = sample_scene(spec, seed, 2, 64, 36)
        rig = desc.parameters["drawn"]["rig"]
        assert rig["mount"] == "hull" and rig["camera"] == "below" and desc.trajectory.kind == "hull"
        assert 0.05 <= rig["hull_depth_m"] <= 0.6 and -25 <= rig["hull_pitch_deg"] <= 10
        assert 88 <= rig["fov_deg"] <= 99 and 0.1 <= rig["baseline_m"] <= 0.3 and 0 <= rig["speed_m_s"] <= 2
        assert all(-0.2 <= k1 <= -0.1 for k1 in rig["k1"])  # barrel, each camera its own
        fields_of_view.extend(horizontal_fov_deg(desc.intrinsics.K, D, 64) for D in desc.distortion)
        lenses.add(tuple(desc.distortion[0]))
        assert desc.distortion[0] != desc.distortion[1]
        midpoint = desc.cam_poses[:, 0, :3, 3].mean(axis=0)  # still water until the build puts it on the waves
        assert midpoint[2] == pytest.approx(-rig["hull_depth_m"], abs=1e-9)
    assert len(lenses) == 12  # drawn per sequence
    # A GoPro's horizontal field of view, 90 to 120 deg: every drawn lens inside it, and the corners of the
    # scene's ranges (the narrowest pinhole with the weakest barrel, the widest with the strongest) at its ends.
    assert all(90 <= fov <= 121 for fov in fields_of_view), fields_of_view
    narrowest = horizontal_fov_deg(Intrinsics(64, 36, math.radians(88.0)).K, (-0.1, 0.05, 0, 0), 64)
    widest = horizontal_fov_deg(Intrinsics(64, 36, math.radians(99.0)).K, (-0.2, 0.03, 0, 0), 64)
    assert 90 <= narrowest < 92 and 119 < widest <= 121, (narrowest, widest)
    above = sample_scene(spec, 0, 2, 64, 36, "above")  # --camera above: the scene's mast rig carries the cameras
    assert above.trajectory.kind == "vessel" and above.parameters["drawn"]["rig"]["mount"] == "path"


@pytest.mark.parametrize(
    "rig, message",
    [
        (
            'mount = "hull"\nhull_depth_m = 0.8',
            r"rig\.hull_depth_m = 0\.8 is not allowed; expected values in 0\.05\.\.0\.6",
        ),
        (
            'mount = "hull"\nhull_pitch_deg = [-40.0, 0.0]',
            r"rig\.hull_pitch_deg = \[-40\.0, 0\.0\] is not allowed; expected values in -25\.\.10",
        ),
        (
            'mount = "hull"\ncamera = "either"',
            r"rig\.camera = 'either' is not allowed with rig\.mount = \"hull\".*allowed: below",
        ),
        ('mount = "keel"', r"rig\.mount = 'keel' is not allowed; expected one of path, hull"),
    ],
)
def test_bad_hull_settings_are_refused_in_one_line_naming_the_key(tmp_path, rig, message):
    (tmp_path / "bad.toml").write_text(f'name = "bad"\n[rig]\n{rig}\n')
    with pytest.raises(AquaSimError, match=message) as error:
        sample_scene(load_scene("bad", tmp_path), 0, 2, 64, 36)
    assert "\n" not in str(error.value) and "bad.toml" in str(error.value)
