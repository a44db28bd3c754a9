"""Epipolar Geometric Consistency (paper Sec. IV-B): the sparse epipolar error map of a stereo pair.

A real point seen by both cameras satisfies x1^T F x0 = 0; a virtual image (a reflection in, or
a refraction through, a moving water surface) does not, because the two views see it through
different surface points. SIFT matches between cam0 and cam1 at time t are scored by the distance
of the cam1 point to the epipolar line of its cam0 point, from the dataset's calibration.

Normalisation rule: E = min(d / saturation_px, 1). An error of `saturation_px` pixels or more
counts as fully inconsistent; real matches under an exact calibration land within about a pixel
(keypoint localisation), so they get small values. The map has cam0's size, holds E at each
matched keypoint's pixel (rounded position; the largest E where two land on one pixel) and 0
elsewhere, as Eq. 2 expects.

Epipolar lines are straight only in pinhole images: with a lens (the calibration's D0 and D1,
radial-tangential [k1, k2, p1, p2]) the keypoints are undistorted first, and the distance is
measured between the undistorted points (in pixels of the same K); the map still holds E at
the keypoint's pixel of the distorted image.
"""

import cv2
import numpy as np

LOWE_RATIO = 0.7
SATURATION_PX = 4.0
#: cv2.undistortPoints' default five iterations leave up to a pixel at the corners of a strong lens.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-10)


def fundamental_matrix(K0: np.ndarray, K1: np.ndarray, T_cam1_cam0: np.ndarray) -> np.ndarray:
    """F with x1^T F x0 = 0 for pixels x0 in cam0 and x1 in cam1 (homogeneous, OpenCV frames).

    T_cam1_cam0 maps cam0 coordinates to cam1 coordinates: X1 = R X0 + t.
    """
    K0, K1, T = (np.asarray(a, dtype=np.float64) for a in (K0, K1, T_cam1_cam0))
    if K0.shape != (3, 3) or K1.shape != (3, 3) or T.shape != (4, 4):
        raise ValueError(f"K0 and K1 must be 3x3 and T_cam1_cam0 4x4, got {K0.shape}, {K1.shape}, {T.shape}")
    rotation, translation = T[:3, :3], T[:3, 3]
    if not np.any(translation):
        raise ValueError("T_cam1_cam0 has no translation: a stereo pair needs a baseline for epipolar geometry")
    tx, ty, tz = translation
    translation_cross = np.array([[0, -tz, ty], [tz, 0, -tx], [-ty, tx, 0]])
    essential = translation_cross @ rotation
    return np.linalg.inv(K1).T @ essential @ np.linalg.inv(K0)


def match_stereo_keypoints(
    gray0: np.ndarray, gray1: np.ndarray, ratio: float = LOWE_RATIO
) -> tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints matched from cam0 to cam1 with Lowe's ratio test; two N x 2 float arrays (x, y)."""
    if not 0 < ratio <= 1:
        raise ValueError(f"ratio must be in (0, 1], got {ratio}")
    for name, image in (("gray0", gray0), ("gray1", gray1)):
        if image.ndim != 2 or image.dtype != np.uint8:
            raise ValueError(f"{name} must be an 8-bit grayscale image (H x W uint8), got {image.shape} {image.dtype}")
    sift = cv2.SIFT_create()
    keypoints0, descriptors0 = sift.detectAndCompute(gray0, None)
    keypoints1, descriptors1 = sift.detectAndCompute(gray1, None)
    empty = np.zeros((0, 2), dtype=np.float32)
    if descriptors0 is None or descriptors1 is None or len(keypoints1) < 2:
        return empty, empty.copy()
    candidates = cv2.BFMatcher(cv2.NORM_L2).knnMatch(descriptors0, descriptors1, k=2)
    matches = [pair[0] for pair in candidates if len(pair) == 2 and pair[0].distance < ratio * pair[1].distance]
    points0 = np.array([keypoints0[m.queryIdx].pt for m in matches], dtype=np.float32).reshape(-1, 2)
    points1 = np.array([keypoints1[m.trainIdx].pt for m in matches], dtype=np.float32).reshape(-1, 2)
    return points0, points1


def undistort_keypoints(points: np.ndarray, K: np.ndarray, D) -> np.ndarray:
    """N x 2 pixels where a pinhole with the same K would see the keypoints of a distorted image; D is
    [k1, k2, p1, p2] in OpenCV's convention, and None or all zero (a pinhole) leaves the points as they are."""
    if D is None or not np.any(D) or not len(points):  # OpenCV refuses an empty point list
        return points
    coefficients = np.asarray(D, dtype=np.float64)
    if coefficients.shape != (4,) or not np.all(np.isfinite(coefficients)):
        raise ValueError(f"distortion must be four finite numbers [k1, k2, p1, p2], got {D!r}")
    K = np.asarray(K, dtype=np.float64)
    pixels = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    undistorted = cv2.undistortPointsIter(pixels, K, coefficients, None, K, UNDISTORT_CRITERIA)
    return undistorted.reshape(-1, 2)


def epipolar_distances(points0: np.ndarray, points1: np.ndarray, fundamental: np.ndarray) -> np.ndarray:
    """Distance in pixels of each cam1 point to the epipolar line F x0 of its cam0 point."""
    ones = np.ones((len(points0), 1))
    lines = np.hstack([points0, ones]) @ fundamental.T  # each row (a, b, c): a x + b y + c = 0 in cam1
    residual = np.sum(lines * np.hstack([points1, ones]), axis=1)
    return np.abs(residual) / np.hypot(lines[:, 0], lines[:, 1])


def normalise_epipolar_errors(distances: np.ndarray, saturation_px: float = SATURATION_PX) -> np.ndarray:
    """The module's rule: E = min(d / saturation_px, 1)."""
    if not saturation_px > 0:
        raise ValueError(f"saturation_px must be > 0, got {saturation_px}")
    return np.minimum(np.asarray(distances) / saturation_px, 1.0)


def epipolar_error_map(
    gray0: np.ndarray,
    gray1: np.ndarray,
    K0: np.ndarray,
    K1: np.ndarray,
    T_cam1_cam0: np.ndarray,
    ratio: float = LOWE_RATIO,
    saturation_px: float = SATURATION_PX,
    D0=None,
    D1=None,
) -> np.ndarray:
    """The normalised epipolar error of the stereo matches at cam0's keypoint pixels, 0 elsewhere (H x W float32).

    D0 and D1 are the cameras' lens distortion (None: pinholes); the keypoints are undistorted before the distance.
    """
    points0, points1 = match_stereo_keypoints(gray0, gray1, ratio)
    distances = epipolar_distances(
        undistort_keypoints(points0, K0, D0),
        undistort_keypoints(points1, K1, D1),
        fundamental_matrix(K0, K1, T_cam1_cam0),
    )
    return sparse_error_map(points0, normalise_epipolar_errors(distances, saturation_px), gray0.shape)


def sparse_error_map(points: np.ndarray, errors: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Errors written at the points' nearest pixels (the largest where several share one), 0 elsewhere."""
    height, width = shape
    error_map = np.zeros((height, width), dtype=np.float32)
    columns = np.clip(np.rint(points[:, 0]).astype(int), 0, width - 1)
    rows = np.clip(np.rint(points[:, 1]).astype(int), 0, height - 1)
    np.maximum.at(error_map, (rows, columns), errors.astype(np.float32))
    return error_map
