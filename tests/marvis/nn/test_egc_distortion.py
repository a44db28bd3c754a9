"""EGC through a lens: a distorted stereo pair's real matches are consistent only once their keypoints are undistorted.

The pair is made here from first principles: a textured fronto-parallel plane seen by a rectified rig (a
constant disparity in pinhole pixels), each distorted pixel taking the texture at its undistorted point
(OpenCV's own undistortion, iterated to convergence).
"""

import json

import cv2
import numpy as np
import pytest

from marvis.data.features import FeatureExtractor, FeatureSettings, compute_features
from marvis.data.manifest import read_manifest
from marvis.nn.egc import (
    epipolar_distances,
    epipolar_error_map,
    fundamental_matrix,
    match_stereo_keypoints,
    undistort_keypoints,
)
from tests.marvis.synthetic_dataset import write_exr

WIDTH, HEIGHT, DISPARITY = 320, 240, 6.0
K = np.array([[190.0, 0, (WIDTH - 1) / 2], [0, 190.0, (HEIGHT - 1) / 2], [0, 0, 1]])  # 80 deg across
RECTIFIED = np.array([[1, 0, 0, -0.12], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
D0, D1 = (-0.28, 0.07, 0.002, -0.001), (-0.22, 0.05, -0.0015, 0.001)
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
MARGIN = 200  # the texture reaches this far beyond the pinhole frame, which a barrel lens looks past


def distorted_stereo_pair():
    rng = np.random.default_rng(7)
    texture = np.zeros((HEIGHT + 2 * MARGIN, WIDTH + 2 * MARGIN), np.uint8)
    for _ in range(2500):
        centre = tuple(int(c) for c in rng.integers(0, texture.shape[::-1]))
        cv2.circle(texture, centre, int(rng.integers(2, 7)), int(rng.integers(40, 255)), -1)
    texture = cv2.GaussianBlur(texture, (0, 0), 1.0)
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    images = []
    for D, shift in ((D0, 0.0), (D1, DISPARITY)):  # cam1's pinhole pixel u shows what cam0's u + disparity shows
        pinhole = cv2.undistortPointsIter(np.stack([u, v], -1).reshape(-1, 1, 2), K, np.array(D), None, K, CRITERIA)
        pinhole = pinhole.reshape(HEIGHT, WIDTH, 2)
        map_x = (pinhole[..., 0] + shift + MARGIN).astype(np.float32)
        map_y = (pinhole[..., 1] + MARGIN).astype(np.float32)
        images.append(cv2.remap(texture, map_x, map_y, cv2.INTER_CUBIC))
    return images


@pytest.fixture(scope="module")
def pair():
    return distorted_stereo_pair()


def test_undistorted_real_matches_lie_on_their_epipolar_lines_and_distorted_ones_do_not(pair):
    gray0, gray1 = pair
    points0, points1 = match_stereo_keypoints(gray0, gray1)
    F = fundamental_matrix(K, K, RECTIFIED)
    undistorted = epipolar_distances(undistort_keypoints(points0, K, D0), undistort_keypoints(points1, K, D1), F)
    distorted = epipolar_distances(points0, points1, F)
    assert len(points0) > 100
    # The pinhole tolerance of tests/marvis/test_egc.py: real matches land within half a pixel.
    assert np.median(undistorted) < 0.5 and np.percentile(undistorted, 90) < 1.0, np.percentile(undistorted, [50, 90])
    assert np.median(distorted) > 1.0 and np.mean(distorted > 2.0) > 0.25, np.percentile(distorted, [50, 90])


def test_pinhole_and_bad_coefficients():
    points = np.array([[10.0, 20.0], [300.5, 7.25]])
    assert undistort_keypoints(points, K, None) is points
    assert undistort_keypoints(points, K, [0.0, 0.0, 0.0, 0.0]) is points
    with pytest.raises(ValueError, match=r"\[k1, k2, p1, p2\]"):
        undistort_keypoints(points, K, [0.1, 0.2])


def test_a_featureless_distorted_pair_gives_an_empty_error_map():
    """A frame with no keypoint (dark turbid water from under a hull) through a barrel lens: no match, no error."""
    flat = np.full((36, 64), 40, np.uint8)
    assert undistort_keypoints(np.zeros((0, 2), np.float32), K, D0).shape == (0, 2)
    error = epipolar_error_map(flat, flat, K, K, RECTIFIED, D0=D0, D1=D1)
    assert error.shape == (36, 64) and not error.any()


def write_stereo_dataset(root, gray0, gray1, calibration):
    """One sequence of two identical frames in the contract's layout, the cameras' lens in its calibration."""
    frames = []
    for index in range(2):
        entry = {"index": index, "timestamp_ns": index * 33_333_333}
        for camera, image in (("cam0", gray0), ("cam1", gray1)):
            names = {
                layer: f"s/seq_0000/{camera}/{layer}/{index:06d}.{ext}"
                for layer, ext in (
                    ("rgb", "png"),
                    ("mask", "png"),
                    ("labels", "png"),
                    ("depth", "exr"),
                    ("flow", "exr"),
                )
            }
            for name in names.values():
                (root / name).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / names["rgb"]), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
            cv2.imwrite(str(root / names["mask"]), np.zeros_like(image))
            cv2.imwrite(str(root / names["labels"]), np.zeros(image.shape, np.uint16))
            write_exr(root / names["depth"], {"Z": np.full(image.shape, 10.0)})
            write_exr(root / names["flow"], {"u": np.zeros(image.shape), "v": np.zeros(image.shape)})
            entry[camera] = names
        frames.append(entry)
    (root / "s/seq_0000/scene.json").write_text("{}")
    sequence = {
        "id": "s/seq_0000",
        "scene": "s",
        "split": "train",
        "seed": 0,
        "fps": 30,
        "resolution": [WIDTH, HEIGHT],
        "calibration": calibration,
        "files": {"scene": "s/seq_0000/scene.json"},
        "frames": frames,
    }
    manifest = {
        "format": "aquasim.dataset",
        "version": 1,
        "generator": {"aquasim": "test"},
        "classes": {"0": "real", "1": "virtual"},
        "sequences": [sequence],
    }
    (root / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize("resolution", [None, (160, 120)])
def test_marvis_reads_the_manifests_lens_into_its_egc_map(pair, tmp_path, resolution):
    base = {"K0": K.tolist(), "K1": K.tolist(), "T_cam1_cam0": RECTIFIED.tolist(), "baseline_m": 0.12}
    extractor = FeatureExtractor(FeatureSettings(lme_windows=(), egc=True, resolution=resolution))
    medians = {}
    for name, calibration in (("lens", base | {"D0": list(D0), "D1": list(D1)}), ("pinhole", base)):
        write_stereo_dataset(tmp_path / name, *pair, calibration)
        dataset = read_manifest(tmp_path / name)
        egc = compute_features(dataset, dataset.sequences[0], 1, extractor)["egc"].astype(np.float32)
        medians[name] = float(np.median(egc[egc > 0]))
    # Read with the lens, the (all real) matches score about 0 (measured: 0.013 as rendered, 0.011 at half size);
    # read as pinholes, they look inconsistent (0.31 and 0.14: the pixel errors halve with the image).
    assert medians["lens"] < 0.05 and medians["pinhole"] > max(0.1, 5 * medians["lens"]), medians
