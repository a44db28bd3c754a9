"""EGC on constructed geometry: the fundamental matrix, the distance, the ratio test and the sparse map."""

import cv2
import numpy as np
import pytest

from marvis.nn.egc import (
    epipolar_distances,
    epipolar_error_map,
    fundamental_matrix,
    match_stereo_keypoints,
    normalise_epipolar_errors,
    sparse_error_map,
)

K = np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])
RECTIFIED = np.array([[1, 0, 0, -0.12], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])  # cam1 0.12 m right of cam0


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    return cv2.Rodrigues(np.array([rx, ry, rz]))[0]


def project(K: np.ndarray, points: np.ndarray) -> np.ndarray:
    pixels = points @ K.T
    return pixels[:, :2] / pixels[:, 2:]


def test_projections_of_3d_points_satisfy_the_epipolar_constraint():
    rng = np.random.default_rng(0)
    K1 = np.array([[280.0, 0, 150.0], [0, 290.0, 125.0], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotation(0.02, -0.05, 0.01), [-0.2, 0.01, 0.03]
    points_cam0 = rng.uniform([-2, -1, 3], [2, 1, 12], (50, 3))
    points_cam1 = points_cam0 @ T[:3, :3].T + T[:3, 3]
    x0, x1 = project(K, points_cam0), project(K1, points_cam1)
    F = fundamental_matrix(K, K1, T)
    assert np.max(epipolar_distances(x0, x1, F)) < 1e-6
    # Moving the cam1 point by 3 px along the line's normal puts it 3 px off the line.
    lines = np.hstack([x0, np.ones((50, 1))]) @ F.T
    normals = lines[:, :2] / np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    np.testing.assert_allclose(epipolar_distances(x0, x1 + 3 * normals, F), 3.0, atol=1e-6)


def test_rectified_rig_error_is_the_row_difference():
    F = fundamental_matrix(K, K, RECTIFIED)
    x0 = np.array([[10.0, 20.0], [100.0, 50.0], [300.0, 200.0]])
    x1 = np.array([[4.0, 20.0], [90.0, 52.5], [280.0, 196.0]])
    np.testing.assert_allclose(epipolar_distances(x0, x1, F), [0.0, 2.5, 4.0], atol=1e-9)


def test_calibration_without_baseline_is_refused():
    with pytest.raises(ValueError, match="baseline"):
        fundamental_matrix(K, K, np.eye(4))
    with pytest.raises(ValueError, match="4x4"):
        fundamental_matrix(K, K, np.eye(3))


def test_normalisation_rule():
    np.testing.assert_allclose(
        normalise_epipolar_errors(np.array([0.0, 1.0, 2.0, 4.0, 50.0]), 4.0), [0, 0.25, 0.5, 1, 1]
    )
    with pytest.raises(ValueError, match="saturation_px"):
        normalise_epipolar_errors(np.array([1.0]), 0.0)


def test_sparse_map_holds_errors_at_keypoint_pixels_only():
    points = np.array([[3.4, 1.6], [2.6, 2.4], [0.0, 0.0], [9.7, 4.2]])
    errors = np.array([0.2, 0.7, 0.5, 1.0])
    error_map = sparse_error_map(points, errors, (5, 10))
    expected = np.zeros((5, 10), np.float32)
    expected[2, 3] = 0.7  # the first two share pixel (3, 2): the larger error wins
    expected[0, 0] = 0.5
    expected[4, 9] = 1.0  # (9.7, 4.2) rounds to column 10, which is clipped into the image
    np.testing.assert_array_equal(error_map, expected)


def synthetic_stereo_pair(disparity: float = 6.0, virtual_shift: float = 4.0):
    """A textured fronto-parallel plane seen by a rectified rig, with a 'virtual' lower third.

    The plane gives every real point the same horizontal disparity; in the lower third the cam1
    content is also moved down by virtual_shift pixels, as a wavy surface would move a reflection.
    Returns the cam0 and cam1 images; the seam is at two thirds of the height.
    """
    rng = np.random.default_rng(42)
    height, width = 240, 320
    texture = np.zeros((height + 40, width + 40), np.uint8)
    for _ in range(400):
        centre = tuple(int(c) for c in rng.integers(0, [width + 40, height + 40]))
        cv2.circle(texture, centre, int(rng.integers(2, 7)), int(rng.integers(40, 255)), -1)
    texture = cv2.GaussianBlur(texture, (0, 0), 1.0)
    gray0 = texture[20 : 20 + height, 20 : 20 + width].copy()
    real1 = cv2.warpAffine(
        texture, np.float32([[1, 0, -disparity - 20], [0, 1, -20]]), (width, height), flags=cv2.INTER_CUBIC
    )
    virtual1 = cv2.warpAffine(
        texture,
        np.float32([[1, 0, -disparity - 20], [0, 1, virtual_shift - 20]]),
        (width, height),
        flags=cv2.INTER_CUBIC,
    )
    seam = 2 * height // 3
    gray1 = np.vstack([real1[:seam], virtual1[seam:]])
    return gray0, gray1


def test_virtual_region_of_a_synthetic_pair_has_larger_epipolar_error():
    gray0, gray1 = synthetic_stereo_pair(disparity=6.0, virtual_shift=4.0)
    points0, points1 = match_stereo_keypoints(gray0, gray1)
    distances = epipolar_distances(points0, points1, fundamental_matrix(K, K, RECTIFIED))
    # Away from the seam, where SIFT windows see one kind of content only.
    seam = 2 * gray0.shape[0] // 3
    real, in_virtual = points0[:, 1] < seam - 12, points0[:, 1] > seam + 12
    assert real.sum() > 50 and in_virtual.sum() > 20
    assert np.median(distances[real]) < 0.5
    assert abs(np.median(distances[in_virtual]) - 4.0) < 0.5

    error_map = epipolar_error_map(gray0, gray1, K, K, RECTIFIED)
    assert error_map.shape == gray0.shape and error_map.dtype == np.float32
    assert error_map.min() >= 0 and error_map.max() <= 1
    assert 0 < np.count_nonzero(error_map) <= len(points0)
    # With the 4 px saturation, the virtual keypoints' pixels hold about 1, the real ones about 0.
    rows, columns = np.rint(points0[:, 1]).astype(int), np.rint(points0[:, 0]).astype(int)
    assert np.median(error_map[rows[in_virtual], columns[in_virtual]]) > 0.9
    assert np.median(error_map[rows[real], columns[real]]) < 0.1


def test_ratio_test_keeps_exactly_the_unambiguous_nearest_neighbours():
    gray0, gray1 = synthetic_stereo_pair()
    sift = cv2.SIFT_create()
    keypoints0, descriptors0 = sift.detectAndCompute(gray0, None)
    keypoints1, descriptors1 = sift.detectAndCompute(gray1, None)
    a, b = descriptors0.astype(np.float64), descriptors1.astype(np.float64)
    distances = np.sqrt(np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2 * a @ b.T, 0))
    nearest = np.argsort(distances, axis=1)[:, :2]
    rows = np.arange(len(distances))
    keep = distances[rows, nearest[:, 0]] < 0.7 * distances[rows, nearest[:, 1]]
    expected0 = np.array([keypoints0[i].pt for i in rows[keep]])
    expected1 = np.array([keypoints1[j].pt for j in nearest[keep, 0]])
    points0, points1 = match_stereo_keypoints(gray0, gray1, ratio=0.7)
    assert len(points0) == keep.sum() > 50
    np.testing.assert_allclose(points0, expected0, atol=1e-4)
    np.testing.assert_allclose(points1, expected1, atol=1e-4)
    assert len(match_stereo_keypoints(gray0, gray1, ratio=0.5)[0]) < len(points0)


def test_featureless_images_give_an_empty_map():
    flat = np.full((60, 80), 128, np.uint8)
    error_map = epipolar_error_map(flat, flat, K, K, RECTIFIED)
    assert error_map.shape == (60, 80) and not error_map.any()
