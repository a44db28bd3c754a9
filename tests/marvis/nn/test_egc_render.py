"""EGC's premise on a real AquaSim render: matches in virtual regions break the epipolar constraint more.

Renders a tiny harbor sequence (stereo, waves) through the `aquasim render` command line once per
module, then reads only the dataset on disk (manifest.json and PNGs), as marvis always does.
"""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from marvis.nn.egc import epipolar_distances, epipolar_error_map, fundamental_matrix, match_stereo_keypoints

# make test-all only (a 192x108 render, about 50 s): test_egc.py checks the same premise on a synthetic pair.
pytestmark = [pytest.mark.render, pytest.mark.slow]


@pytest.fixture(scope="module")
def harbor(tmp_path_factory):
    root = tmp_path_factory.mktemp("harbor")
    command = [
        sys.executable,
        "-m",
        "aquasim.cli",
        "render",
        "--scene",
        "harbor",
        "--n",
        "4",
        "--resolution",
        "192x108",
        "--samples",
        "4",
        "--out",
        str(root),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"aquasim render failed ({result.returncode}):\n{result.stderr}"
    manifest = json.loads((root / "manifest.json").read_text())
    return root, manifest["sequences"][0]


def read_gray(path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)


def test_virtual_matches_have_larger_epipolar_error_than_real_ones(harbor):
    root, sequence = harbor
    calibration = sequence["calibration"]
    fundamental = fundamental_matrix(calibration["K0"], calibration["K1"], calibration["T_cam1_cam0"])
    errors = {"real": [], "virtual": []}
    for frame in sequence["frames"]:
        gray0, gray1 = read_gray(root / frame["cam0"]["rgb"]), read_gray(root / frame["cam1"]["rgb"])
        mask = cv2.imread(str(root / frame["cam0"]["mask"]), cv2.IMREAD_UNCHANGED)
        points0, points1 = match_stereo_keypoints(gray0, gray1)
        distances = epipolar_distances(points0, points1, fundamental)
        rows = np.clip(np.rint(points0[:, 1]).astype(int), 0, mask.shape[0] - 1)
        columns = np.clip(np.rint(points0[:, 0]).astype(int), 0, mask.shape[1] - 1)
        is_virtual = mask[rows, columns] == 255
        errors["virtual"] += list(distances[is_virtual])
        errors["real"] += list(distances[~is_virtual])
    medians = {kind: float(np.median(values)) for kind, values in errors.items()}
    print(
        f"median epipolar error over {len(errors['real'])} real and {len(errors['virtual'])} virtual matches: "
        f"real {medians['real']:.3f} px, virtual {medians['virtual']:.3f} px"
    )
    assert len(errors["real"]) >= 3 and len(errors["virtual"]) >= 3
    assert medians["virtual"] > medians["real"]


def test_error_map_of_a_render_has_cam0_size_and_values_in_unit_range(harbor):
    root, sequence = harbor
    frame, calibration = sequence["frames"][0], sequence["calibration"]
    gray0, gray1 = read_gray(root / frame["cam0"]["rgb"]), read_gray(root / frame["cam1"]["rgb"])
    error_map = epipolar_error_map(gray0, gray1, calibration["K0"], calibration["K1"], calibration["T_cam1_cam0"])
    assert error_map.shape == tuple(sequence["resolution"][::-1])
    assert 0 < np.count_nonzero(error_map) <= len(match_stereo_keypoints(gray0, gray1)[0])
    assert error_map.min() >= 0 and error_map.max() <= 1
