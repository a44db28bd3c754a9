"""The candidate cues of marvis.nn.cues against independent truths: synthetic rectified pairs with a known disparity,
known rotations (scipy's exponential map, the pinhole and radial-tangential formulas written out), known homographies.
"""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from marvis.nn import cues

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])
SIZE = (320, 240)  # width, height
BASELINE = np.eye(4)
BASELINE[0, 3] = -0.12  # cam1 is 12 cm to the right of cam0: X1 = X0 - (0.12, 0, 0)
D = np.array([-0.08, 0.02, 0.001, -0.0005])


def texture(seed: int, shape=(240, 360)) -> np.ndarray:
    """Band-limited noise: SGBM and SIFT find structure everywhere in it."""
    noise = np.random.default_rng(seed).random(shape).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 1.5)
    return cv2.normalize(smooth, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def rectified_pair(disparity: int, vertical_shift_rows: slice | None = None, shift_px: int = 0):
    """Left and right 320x240 views of a fronto-parallel plane at `disparity` px: right(x) = left(x + disparity)."""
    wide = texture(1)
    left = wide[:, 20:340].copy()
    right = wide[:, 20 + disparity : 340 + disparity].copy()
    if vertical_shift_rows is not None:
        right[vertical_shift_rows] = np.roll(wide, shift_px, axis=0)[
            vertical_shift_rows, 20 + disparity : 340 + disparity
        ]
    return left, right


def distort_radtan(rays: np.ndarray, camera: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """Pixels of N x 3 rays through a radial-tangential lens, the formula written out."""
    k1, k2, p1, p2 = coefficients
    x, y = rays[:, 0] / rays[:, 2], rays[:, 1] / rays[:, 2]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([camera[0, 0] * xd + camera[0, 2], camera[1, 1] * yd + camera[1, 2]], axis=1)


def distort_image(image: np.ndarray) -> np.ndarray:
    """What a lens with D would record of a pinhole image: each distorted pixel samples the pinhole image
    where its undistorted ray lands."""
    height, width = image.shape
    columns, rows = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([columns, rows], axis=-1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    ideal = cv2.undistortPointsIter(pixels, K, D, None, K, criteria).reshape(height, width, 2).astype(np.float32)
    return cv2.remap(image, ideal[..., 0], ideal[..., 1], cv2.INTER_LINEAR)


def test_disparity_disagreement_follows_the_left_disparity_into_the_right_image():
    d_left = np.full((4, 10), 2.0, dtype=np.float32)
    d_right = np.full((4, 10), 2.0, dtype=np.float32)
    d_right[1, 5] = 5.0  # seen from left pixel (1, 7)
    d_left[3, 4] = np.nan
    result = cues.disparity_disagreement(d_left, d_right, unmatched=9.0)
    expected = np.zeros((4, 10))
    expected[:, :2] = 9.0  # x - d leaves the image
    expected[1, 7] = 3.0
    expected[3, 4] = 9.0
    assert np.array_equal(result, expected)


def test_sgbm_recovers_a_known_disparity_and_agrees_with_itself_both_ways():
    left, right = rectified_pair(disparity=6)
    d_left, d_right = cues.sgbm_disparities(left, right)
    interior = (slice(20, -20), slice(40, -20))
    assert np.nanmedian(d_left[interior]) == pytest.approx(6.0, abs=0.25)
    assert np.nanmedian(d_right[interior]) == pytest.approx(6.0, abs=0.25)
    disagreement = cues.left_right_disagreement(left, right)
    assert np.median(disagreement[interior]) < 0.5


def test_a_patch_the_other_camera_sees_differently_disagrees():
    left, right = rectified_pair(disparity=6)
    right[80:160, 120:220] = texture(2, (80, 100))  # an image only the right camera sees there
    disagreement = cues.left_right_disagreement(left, right)
    inside = disagreement[90:150, 135:215]
    outside = np.concatenate([disagreement[20:70, 40:-20].ravel(), disagreement[170:-20, 40:-20].ravel()])
    assert np.median(outside) < 0.5
    assert inside.mean() > 2.0
    assert inside.mean() > 5 * outside.mean()


def test_rectification_through_the_lens_restores_the_known_disparity():
    left, right = rectified_pair(disparity=6)
    distorted_left, distorted_right = distort_image(left), distort_image(right)
    rectification = cues.stereo_rectification(K, K, BASELINE, D, D, SIZE)
    through_the_lens = cues.left_right_disagreement(distorted_left, distorted_right, rectification)
    as_if_pinhole = cues.left_right_disagreement(distorted_left, distorted_right)
    interior = (slice(30, -30), slice(50, -30))
    assert np.median(through_the_lens[interior]) < 0.5
    assert through_the_lens[interior].mean() < as_if_pinhole[interior].mean()


def test_rectification_without_a_lens_brings_each_pixel_back_to_itself():
    rectification = cues.stereo_rectification(K, K, BASELINE, None, None, SIZE)
    back = rectification["back0"]
    columns, rows = np.meshgrid(np.arange(SIZE[0]), np.arange(SIZE[1]))
    assert np.abs(back[..., 0] - columns).max() < 1e-3
    assert np.abs(back[..., 1] - rows).max() < 1e-3


def test_spread_to_pixels_gives_each_pixel_its_nearest_point():
    rng = np.random.default_rng(3)
    points = rng.integers(0, [40, 30], size=(25, 2)).astype(np.float64)
    points = np.unique(points, axis=0)
    values = rng.random(len(points))
    spread = cues.spread_to_pixels(points, values, (30, 40), empty=-1.0)
    columns, rows = np.meshgrid(np.arange(40), np.arange(30))
    distances = np.hypot(columns[..., None] - points[:, 0], rows[..., None] - points[:, 1])
    ordered = np.sort(distances, axis=-1)
    unique = ordered[..., 1] - ordered[..., 0] > 1e-9
    nearest = values[np.argmin(distances, axis=-1)]
    assert np.allclose(spread[unique], nearest[unique])
    assert np.all(cues.spread_to_pixels(np.zeros((0, 2)), np.zeros(0), (3, 4), empty=-1.0) == -1.0)


def test_dense_epipolar_residual_is_the_vertical_offset_that_breaks_the_epipolar_lines():
    left, right = rectified_pair(disparity=6, vertical_shift_rows=slice(120, 240), shift_px=3)
    residual = cues.dense_epipolar_residual(left, right, K, K, BASELINE)
    assert residual.shape == left.shape
    assert np.median(residual[20:100, 30:-30]) < 0.3
    assert np.median(residual[140:-20, 30:-30]) == pytest.approx(3.0, abs=0.3)


def test_gyroscope_integration_matches_the_exponential_of_a_rate_linear_in_time():
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    times = np.arange(0, 11) * 3_333_333  # 300 Hz over one 30 fps frame
    speed = 0.4 + 2.0 * times * 1e-9  # rad/s, linear in time: the midpoint rule is exact
    rates = speed[:, None] * axis
    R_b1_b0 = cues.integrate_gyroscope(times, rates, int(times[0]), int(times[-1]))
    T = times[-1] * 1e-9
    angle = 0.4 * T + T * T
    assert np.allclose(R_b1_b0, Rotation.from_rotvec(-angle * axis).as_matrix(), atol=1e-12)
    with pytest.raises(ValueError, match="do not span"):
        cues.integrate_gyroscope(times, rates, 1, int(times[-1]))


def test_rotation_flow_is_the_motion_of_points_at_infinity():
    R = Rotation.from_rotvec([0.01, -0.02, 0.015]).as_matrix()
    flow = cues.rotation_flow(R, K, SIZE)
    rng = np.random.default_rng(4)
    pixels = rng.integers(0, [SIZE[0], SIZE[1]], size=(50, 2))
    rays = np.linalg.inv(K) @ np.vstack([pixels.T, np.ones(50)]) * 1e6  # a million metres away
    moved = K @ (R @ rays)
    truth = (moved[:2] / moved[2]).T - pixels
    assert np.allclose(flow[pixels[:, 1], pixels[:, 0]], truth, atol=1e-3)


def test_rotation_flow_through_a_lens_moves_distorted_pixels_as_their_rays_turn():
    R = Rotation.from_rotvec([0.0, 0.03, 0.0]).as_matrix()
    flow = cues.rotation_flow(R, K, SIZE, D)
    rng = np.random.default_rng(5)
    rays = np.column_stack([rng.uniform(-0.4, 0.4, 40), rng.uniform(-0.3, 0.3, 40), np.ones(40)])
    start = distort_radtan(rays, K, D)
    end = distort_radtan(rays @ R.T, K, D)
    sampled = cv2.remap(
        flow, start[:, 0].astype(np.float32)[None], start[:, 1].astype(np.float32)[None], cv2.INTER_LINEAR
    )
    assert np.allclose(sampled[0], end - start, atol=0.02)


def test_a_camera_turning_left_moves_the_view_ahead_to_the_right():
    # the default rig: camera z along body x (forward), camera x along body -y, camera y along body -z (FLU body)
    T_cam_imu = np.eye(4)
    T_cam_imu[:3, :3] = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    times = np.arange(0, 11) * 3_333_333
    yaw_rate = 0.6  # rad/s about body z (up): turning left
    rates = np.tile([0.0, 0.0, yaw_rate], (len(times), 1))
    R_c1_c0 = cues.camera_rotation(cues.integrate_gyroscope(times, rates, 0, int(times[-1])), T_cam_imu)
    flow = cues.rotation_flow(R_c1_c0, K, SIZE)
    angle = yaw_rate * times[-1] * 1e-9
    assert flow[120, 160, 0] == pytest.approx(K[0, 0] * np.tan(angle), rel=1e-4)
    assert abs(flow[120, 160, 1]) < 1e-4


def test_homography_flow_fits_the_camera_and_leaves_the_moving_patch_as_residual():
    H = np.array([[1.01, 0.004, 1.5], [-0.003, 0.995, -0.8], [2e-5, -1e-5, 1.0]])
    columns, rows = np.meshgrid(np.arange(SIZE[0], dtype=np.float64), np.arange(SIZE[1], dtype=np.float64))
    pixels = np.stack([columns, rows], axis=-1)
    mapped = pixels @ H[:, :2].T + H[:, 2]
    camera_flow = mapped[..., :2] / mapped[..., 2:] - pixels
    flow = camera_flow.astype(np.float32).copy()
    flow[60:120, 80:160] += [3.0, -2.0]  # what the surface shows moves on its own
    fitted = cues.homography_flow(flow)
    assert np.abs(fitted - camera_flow).max() < 0.02
    residual = cues.magnitude(cues.flow_residual(flow, fitted))
    assert np.allclose(residual[60:120, 80:160], np.hypot(3.0, 2.0), atol=0.02)
    assert residual[130:, :].max() < 0.02


def test_temporal_mean_averages_the_pairs_and_needs_one():
    maps = [np.full((2, 3), v, dtype=np.float32) for v in (1.0, 2.0, 6.0)]
    assert np.all(cues.temporal_mean(maps) == 3.0)
    with pytest.raises(ValueError):
        cues.temporal_mean([])
