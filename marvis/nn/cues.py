"""Candidate cues for "virtual", each a dense per-pixel map at the frame's size, higher where a pixel is more
likely a virtual image (a reflection in, or a refraction through, the water surface).

Why these: the LME (marvis.nn.lme) measures how chaotic the apparent motion is, which a rigid scene can also be.
The cues below test the two physical facts a virtual image breaks, at inference, without a learned weight:

- stereo: a real point lies on its epipolar line in the other camera; a virtual image is seen through two
  different surface points, so its two views disagree. `left_right_disagreement` compares the disparities of
  semi-global matching run both ways; `dense_epipolar_residual` spreads the EGC's keypoint errors to pixels.
- the camera's own motion: a rigid far scene moves as the camera's rotation says; what a moving surface shows
  does not. `rotation_flow` is the flow a rotation (from the gyroscope) would give, `homography_flow` the best
  single homography of the flow itself (no IMU); `flow_residual` is what the camera does not explain.
- time: `temporal_mean` averages any of these over consecutive pairs.

Frames may carry lens distortion (D: [k1, k2, p1, p2], OpenCV's radial-tangential model, as the dataset's
calibration gives it): the stereo cues rectify through it and the rotation flow is computed on undistorted rays.
"""

from collections.abc import Sequence

import cv2
import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.spatial.transform import Rotation

from marvis.nn.egc import epipolar_distances, fundamental_matrix, match_stereo_keypoints, undistort_keypoints

#: SGBM's search range in pixels at 960x540, scaled with the width (a multiple of 16, OpenCV's rule).
MAX_DISPARITY_AT_960 = 96
SGBM_BLOCK = 5
#: Where a pixel has no match both ways its disagreement is this many pixels: unmatched is suspect.
UNMATCHED_DISAGREEMENT_PX = 8.0
#: The homography is fitted to the flow on a grid of this many points per side, RANSAC threshold in pixels.
HOMOGRAPHY_GRID = 32
HOMOGRAPHY_RANSAC_PX = 1.0
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)


def _pixel_grid(height: int, width: int) -> np.ndarray:
    """H x W x 2 float64 pixel coordinates (x, y)."""
    columns, rows = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([columns, rows], axis=-1)


def _distortion(D) -> np.ndarray:
    """D as OpenCV wants it: four coefficients, zeros for a pinhole (None)."""
    return np.zeros(4) if D is None else np.asarray(D, dtype=np.float64).reshape(4)


def sgbm_disparities(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Disparities of a rectified 8-bit gray pair, left-to-right and right-to-left, in pixels (NaN: no match).

    d_L(x) > 0 maps a left pixel x to x - d_L(x) in the right image; d_R(x) > 0 maps a right pixel to x + d_R(x).
    The right-to-left search runs on the mirrored pair, which turns it into a left-to-right one."""
    width = left.shape[1]
    disparities = max(16, int(round(MAX_DISPARITY_AT_960 * width / 960 / 16)) * 16)
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=disparities,
        blockSize=SGBM_BLOCK,
        P1=8 * SGBM_BLOCK**2,
        P2=32 * SGBM_BLOCK**2,
        uniquenessRatio=5,
        mode=cv2.STEREO_SGBM_MODE_SGBM,
    )
    d_left = matcher.compute(left, right).astype(np.float32) / 16.0
    d_right = matcher.compute(right[:, ::-1].copy(), left[:, ::-1].copy())[:, ::-1].astype(np.float32) / 16.0
    d_left[d_left < 0] = np.nan
    d_right[d_right < 0] = np.nan
    return d_left, d_right


def disparity_disagreement(d_left: np.ndarray, d_right: np.ndarray, unmatched: float) -> np.ndarray:
    """|d_L(x) - d_R(x - d_L(x))| at every left pixel; `unmatched` where either has no match or x - d_L leaves."""
    height, width = d_left.shape
    columns = np.arange(width)[None, :] - np.nan_to_num(d_left, nan=-1.0)
    target = np.rint(columns).astype(int)
    inside = np.isfinite(d_left) & (target >= 0) & (target < width)
    rows = np.broadcast_to(np.arange(height)[:, None], (height, width))
    seen = np.full((height, width), np.nan, dtype=np.float32)
    seen[inside] = d_right[rows[inside], target[inside]]
    disagreement = np.abs(d_left - seen)
    return np.where(np.isfinite(disagreement), disagreement, unmatched).astype(np.float32)


def stereo_rectification(K0, K1, T_cam1_cam0, D0, D1, size: tuple[int, int]) -> dict:
    """The maps that rectify both cameras (OpenCV's stereoRectify, no scaling), and for each cam0 pixel its
    place in cam0's rectified image, to bring a rectified map back to cam0's own pixels."""
    width, height = size
    K0, K1, T = (np.asarray(a, dtype=np.float64) for a in (K0, K1, T_cam1_cam0))
    D0, D1 = _distortion(D0), _distortion(D1)
    R0, R1, P0, P1, *_ = cv2.stereoRectify(K0, D0, K1, D1, size, T[:3, :3], T[:3, 3], flags=0, alpha=0)
    maps0 = cv2.initUndistortRectifyMap(K0, D0, R0, P0, size, cv2.CV_32FC1)
    maps1 = cv2.initUndistortRectifyMap(K1, D1, R1, P1, size, cv2.CV_32FC1)
    pixels = _pixel_grid(height, width).reshape(-1, 1, 2)
    rectified = cv2.undistortPointsIter(pixels, K0, D0, R0, P0, UNDISTORT_CRITERIA).reshape(height, width, 2)
    return {"maps0": maps0, "maps1": maps1, "back0": rectified.astype(np.float32)}


def left_right_disagreement(
    gray0: np.ndarray,
    gray1: np.ndarray,
    rectification: dict | None = None,
    unmatched: float = UNMATCHED_DISAGREEMENT_PX,
) -> np.ndarray:
    """The left-right consistency of semi-global matching at cam0's pixels (H x W float32, pixels).

    `rectification` (stereo_rectification) first rectifies a calibrated pair and brings the map back to cam0's
    distorted pixels; None takes the pair as already rectified."""
    if rectification is not None:
        gray0 = cv2.remap(gray0, *rectification["maps0"], cv2.INTER_LINEAR)
        gray1 = cv2.remap(gray1, *rectification["maps1"], cv2.INTER_LINEAR)
    disagreement = disparity_disagreement(*sgbm_disparities(gray0, gray1), unmatched)
    if rectification is None:
        return disagreement
    back = rectification["back0"]
    return cv2.remap(disagreement, back[..., 0], back[..., 1], cv2.INTER_NEAREST, borderValue=unmatched)


def spread_to_pixels(points: np.ndarray, values: np.ndarray, shape: tuple[int, int], empty: float) -> np.ndarray:
    """Each pixel takes the value of its nearest point (a Voronoi fill); `empty` everywhere when no point."""
    height, width = shape
    if len(points) == 0:
        return np.full(shape, empty, dtype=np.float32)
    columns = np.clip(np.rint(points[:, 0]).astype(int), 0, width - 1)
    rows = np.clip(np.rint(points[:, 1]).astype(int), 0, height - 1)
    value_at = np.zeros(shape, dtype=np.float32)
    np.maximum.at(value_at, (rows, columns), np.asarray(values, dtype=np.float32))
    empty_pixels = np.ones(shape, dtype=bool)
    empty_pixels[rows, columns] = False
    nearest = distance_transform_edt(empty_pixels, return_distances=False, return_indices=True)
    return value_at[nearest[0], nearest[1]]


def dense_epipolar_residual(gray0: np.ndarray, gray1: np.ndarray, K0, K1, T_cam1_cam0, D0=None, D1=None) -> np.ndarray:
    """The EGC's epipolar distance (pixels) of SIFT stereo matches, spread to every cam0 pixel by its nearest
    match (H x W float32); 0 everywhere when nothing matches."""
    points0, points1 = match_stereo_keypoints(gray0, gray1)
    distances = epipolar_distances(
        undistort_keypoints(points0, K0, D0),
        undistort_keypoints(points1, K1, D1),
        fundamental_matrix(K0, K1, T_cam1_cam0),
    )
    return spread_to_pixels(points0, distances, gray0.shape, empty=0.0)


def integrate_gyroscope(timestamps_ns: np.ndarray, rates: np.ndarray, start_ns: int, end_ns: int) -> np.ndarray:
    """R_b1_b0, the rotation from the body at start_ns to the body at end_ns, from gyroscope samples (N x 3,
    rad/s, body frame) by the midpoint rule: R_w_b1 = R_w_b0 * exp(w dt) * ... ."""
    timestamps_ns = np.asarray(timestamps_ns, dtype=np.int64)
    inside = (timestamps_ns >= start_ns) & (timestamps_ns <= end_ns)
    times, omega = timestamps_ns[inside], np.asarray(rates, dtype=np.float64)[inside]
    if len(times) < 2 or times[0] != start_ns or times[-1] != end_ns:
        raise ValueError(f"the gyroscope samples do not span {start_ns} .. {end_ns} ns with samples at both ends")
    steps = np.diff(times)[:, None] * 1e-9 * 0.5 * (omega[1:] + omega[:-1])
    delta = Rotation.identity()
    for step in steps:
        delta = delta * Rotation.from_rotvec(step)
    return delta.inv().as_matrix()


def camera_rotation(R_b1_b0: np.ndarray, T_cam_imu) -> np.ndarray:
    """R_c1_c0 of a camera rigidly mounted on the body: R_c_b R_b1_b0 R_b_c."""
    R_c_b = np.asarray(T_cam_imu, dtype=np.float64)[:3, :3]
    return R_c_b @ R_b1_b0 @ R_c_b.T


def rotation_flow(R_c1_c0: np.ndarray, K, size: tuple[int, int], D=None) -> np.ndarray:
    """H x W x 2 flow (u right, v down) of a static scene at infinity when the camera turns by R_c1_c0:
    x1 ~ K R_c1_c0 K^-1 x0 on undistorted rays, distorted again where the lens distorts."""
    width, height = size
    K, D = np.asarray(K, dtype=np.float64), _distortion(D)
    pixels = _pixel_grid(height, width).reshape(-1, 1, 2)
    if not np.any(D):  # a pinhole: the homography K R K^-1 alone
        moved = cv2.perspectiveTransform(pixels, K @ np.asarray(R_c1_c0, dtype=np.float64) @ np.linalg.inv(K))
        return (moved - pixels).reshape(height, width, 2).astype(np.float32)
    rays = cv2.undistortPointsIter(pixels, K, D, None, None, UNDISTORT_CRITERIA).reshape(-1, 2)
    turned = np.hstack([rays, np.ones((len(rays), 1))]) @ np.asarray(R_c1_c0, dtype=np.float64).T
    moved, _ = cv2.projectPoints(turned, np.zeros(3), np.zeros(3), K, D)
    return (moved.reshape(height, width, 2) - pixels.reshape(height, width, 2)).astype(np.float32)


def homography_flow(flow: np.ndarray, grid: int = HOMOGRAPHY_GRID, threshold_px: float = HOMOGRAPHY_RANSAC_PX):
    """The flow of the homography RANSAC fits to `flow` sampled on a grid: what one plane, or a turning camera,
    would move like; zero flow when no homography fits."""
    height, width = flow.shape[:2]
    rows = np.linspace(0, height - 1, grid).round().astype(int)
    columns = np.linspace(0, width - 1, grid).round().astype(int)
    row_grid, column_grid = np.meshgrid(rows, columns, indexing="ij")
    source = np.stack([column_grid.ravel(), row_grid.ravel()], axis=1).astype(np.float64)
    target = source + flow[row_grid.ravel(), column_grid.ravel()].astype(np.float64)
    homography, _ = cv2.findHomography(source, target, cv2.RANSAC, threshold_px)
    if homography is None:
        return np.zeros_like(flow, dtype=np.float32)
    pixels = _pixel_grid(height, width).reshape(-1, 1, 2)
    moved = cv2.perspectiveTransform(pixels, homography)
    return (moved - pixels).reshape(height, width, 2).astype(np.float32)


def flow_residual(flow: np.ndarray, explained: np.ndarray) -> np.ndarray:
    """H x W x 2: the flow the camera's motion does not explain."""
    return (np.asarray(flow, dtype=np.float32) - explained).astype(np.float32)


def magnitude(vectors: np.ndarray) -> np.ndarray:
    """H x W length of an H x W x 2 field."""
    return np.hypot(vectors[..., 0], vectors[..., 1]).astype(np.float32)


def temporal_mean(maps: Sequence[np.ndarray]) -> np.ndarray:
    """The mean of one cue over consecutive pairs at the first frame's pixels (unwarped: at the dataset's
    resolution a frame's motion is mostly under a pixel, so the maps of neighbouring pairs stay aligned)."""
    if not maps:
        raise ValueError("temporal_mean needs at least one map")
    return np.mean(np.stack([np.asarray(m, dtype=np.float32) for m in maps]), axis=0)
