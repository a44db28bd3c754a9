"""Lens distortion without Blender: the overscan, the remaps of every layer, scene-file keys, calibration files.

The truths here come from OpenCV's own lens model (cv2.undistortPointsIter, cv2.projectPoints) and from
3D points moved and projected, never from the module's remap tables.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import yaml

from aquasim.errors import AquaSimError
from aquasim.render import passes
from aquasim.render.distortion import distort_colour, distort_flow, distort_nearest, distorted_view, lens_remaps
from aquasim.render.jobs import calibration_yaml
from aquasim.scene.camera import PINHOLE, Intrinsics, StereoRig
from aquasim.scene.spec import load_scene, sample_scene

BARREL = (-0.4, 0.12, 0.002, -0.003)
PINCUSHION = (0.35, 0.15, -0.002, 0.002)
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 500, 1e-14)


def grid(width, height):
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.stack([u, v], axis=-1)


def undistorted(K, D, pixels):
    """Normalised undistorted coordinates of distorted pixels, straight from OpenCV."""
    points = pixels.reshape(-1, 1, 2).astype(np.float64)
    return cv2.undistortPointsIter(points, K, np.array(D), None, None, CRITERIA).reshape(pixels.shape)


def project_through(K, D, points):
    """Distorted pixels of camera-frame points, straight from OpenCV."""
    pixels, _ = cv2.projectPoints(points.reshape(-1, 3), np.zeros(3), np.zeros(3), K, np.array(D))
    return pixels.reshape(points.shape[:-1] + (2,))


@pytest.mark.parametrize("width, height, fov_deg", [(64, 36, 75.0), (160, 90, 70.0), (96, 96, 60.0)])
def test_overscan_holds_every_distorted_pixels_ray_for_barrel_and_pincushion(width, height, fov_deg):
    intr = Intrinsics(width, height, math.radians(fov_deg))
    render, remaps = lens_remaps(intr, (BARREL, PINCUSHION))
    K_render = render.K
    assert render.fx == pytest.approx(intr.fx, rel=1e-12)  # the same focal length
    assert (render.width - width) % 2 == 0 and (render.height - height) % 2 == 0
    np.testing.assert_allclose(
        K_render[:2, 2], intr.K[:2, 2] + [(render.width - width) / 2, (render.height - height) / 2]
    )
    reach = []
    for D, remap in zip((BARREL, PINCUSHION), remaps):
        rays = undistorted(intr.K, D, grid(width, height))
        in_render = rays * intr.fx + K_render[:2, 2]
        # Bilinear and nearest lookups read render pixels floor(p) .. floor(p) + 1: all of them exist.
        assert in_render[..., 0].min() >= 0 and in_render[..., 0].max() <= render.width - 1
        assert in_render[..., 1].min() >= 0 and in_render[..., 1].max() <= render.height - 1
        np.testing.assert_allclose(remap.source, in_render, atol=1e-3)
        reach.append((np.abs(rays[..., 0] * intr.fx).max(), np.abs(rays[..., 1] * intr.fx).max()))
    # No wasted border: the render is at most two pixels wider than the furthest ray (each side), or the image.
    half_x, half_y = max(r[0] for r in reach), max(r[1] for r in reach)
    assert render.width <= max(width, 2 * half_x + 1 + 4) + 1 and render.height <= max(height, 2 * half_y + 1 + 4) + 1
    assert render.width > width * 1.1  # the barrel lens really needs a larger render


def test_a_lens_that_folds_the_image_over_is_refused():
    with pytest.raises(AquaSimError, match=r"\[rig\] lens of cam1 .*not invertible .*allowed") as caught:
        lens_remaps(Intrinsics(64, 36, math.radians(120.0)), (PINHOLE, (-0.9, 0.0, 0.0, 0.0)))
    assert "\n" not in str(caught.value)


def moving_plane():
    """A tilted plane n . X = d in cam0's frame and a small rig motion (R, t): X_next = R X + t."""
    normal, d = np.array([0.1, -0.35, 1.0]), 4.0
    R, t = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0], np.array([0.05, -0.02, 0.08])
    return normal, d, R, t


def on_plane(rays, normal, d):
    """Camera-frame points where rays (x, y, 1) meet the plane."""
    rays3 = np.concatenate([rays, np.ones(rays.shape[:-1] + (1,))], axis=-1)
    return rays3 * (d / (rays3 @ normal))[..., None]


def test_flow_of_a_known_motion_becomes_the_flow_of_the_distorted_images():
    intr = Intrinsics(160, 90, math.radians(80.0))
    render, (remap,) = lens_remaps(intr, (BARREL,))
    normal, d, R, t = moving_plane()
    # The pinhole render's flow: its pixel rays, on the plane, moved, projected by the render's K.
    K_render = render.K
    pinhole = grid(render.width, render.height)
    points = on_plane((pinhole - K_render[:2, 2]) / render.fx, normal, d)
    moved = points @ R.T + t
    pinhole_flow = (moved[..., :2] / moved[..., 2:] * render.fx + K_render[:2, 2] - pinhole).astype(np.float32)
    # The distorted images' flow, independently: each distorted pixel's ray, on the plane, moved, projected
    # through the lens again.
    q = grid(intr.width, intr.height)
    seen = on_plane(undistorted(intr.K, BARREL, q), normal, d)
    expected = project_through(intr.K, BARREL, seen @ R.T + t) - q
    flow = distort_flow(pinhole_flow, remap)
    error = np.linalg.norm(flow - expected, axis=-1)
    assert np.abs(expected).max() > 5.0
    # The one approximation is flow(p) taken at the nearest render pixel: half a pixel of the flow's gradient.
    assert error.max() < 0.05 and np.median(error) < 0.02, (error.max(), np.median(error))
    # Looking the pinhole flow up without re-expressing it is wrong by pixels at the corners: the test can fail.
    assert np.abs(pinhole_flow[remap.nearest] - expected).max() > 1.0


def test_nearest_remap_keeps_ids_and_depths_exactly():
    intr = Intrinsics(96, 54, math.radians(75.0))
    render, (remap,) = lens_remaps(intr, (BARREL,))
    rng = np.random.default_rng(3)
    # Blocks of ids (with 0 and the largest uint16) in the pinhole render, as Blender's Object Index pass has them.
    blocks = (render.height // 4 + 1, render.width // 4 + 1)
    ids = rng.choice(np.array([0, 1, 2, 7, 300, 65535], np.float32), size=blocks)
    object_index = np.kron(ids, np.ones((4, 4), np.float32))[: render.height, : render.width]
    depth = rng.uniform(0.5, 50.0, (render.height, render.width)).astype(np.float32)
    depth[::7] = 1e10  # sky
    out = distort_nearest(object_index, remap)
    assert set(np.unique(out)) <= set(np.unique(object_index))
    # Each distorted pixel holds the value of the render pixel nearest to its ray (from OpenCV here).
    rays = undistorted(intr.K, BARREL, grid(intr.width, intr.height)) * render.fx + render.K[:2, 2]
    rows, cols = np.rint(rays[..., 1]).astype(int), np.rint(rays[..., 0]).astype(int)
    clear = np.all(np.abs(np.abs(rays - np.rint(rays)) - 0.5) > 1e-6, axis=-1)  # no tie between two pixels
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(out[clear], object_index[rows, cols][clear])
    view = distorted_view(
        {
            "rgb": np.zeros((render.height, render.width, 3), np.uint8),
            "depth": depth,
            "flow": np.zeros((render.height, render.width, 2), np.float32),
            "object_index": object_index,
            "virtual_source": object_index,
        },
        remap,
    )
    np.testing.assert_array_equal(view["depth"][clear], depth[rows, cols][clear])
    np.testing.assert_array_equal(
        passes.labels_from_object_index(view["object_index"])[clear], object_index[rows, cols][clear].astype(np.uint16)
    )
    assert view["rgb"].shape == (54, 96, 3) and view["flow"].shape == (54, 96, 2) and "vector" not in view


def test_colour_is_interpolated_at_each_pixels_undistorted_point():
    intr = Intrinsics(96, 54, math.radians(75.0))
    render, (remap,) = lens_remaps(intr, (PINCUSHION,))
    pinhole = grid(render.width, render.height)
    ramp = (0.7 * pinhole[..., 0] + 0.4 * pinhole[..., 1]).astype(np.float32)  # linear: bilinear is exact
    rays = undistorted(intr.K, PINCUSHION, grid(intr.width, intr.height)) * render.fx + render.K[:2, 2]
    expected = 0.7 * rays[..., 0] + 0.4 * rays[..., 1]
    # OpenCV's remap places samples on a 1/32 pixel grid.
    np.testing.assert_allclose(distort_colour(ramp, remap), expected, atol=(0.7 + 0.4) / 32)


def scene_with(tmp_path, rig_lines):
    """The harbor scene with [rig] lines added, as a scene file of its own."""
    (tmp_path / "harbor.toml").write_text(load_scene("harbor").path.read_text())
    (tmp_path / "lens.toml").write_text('extends = "harbor"\n[rig]\n' + rig_lines)
    return load_scene("lens", tmp_path)


def test_scene_keys_draw_each_cameras_lens_last_and_only_when_present(tmp_path):
    lens = sample_scene(scene_with(tmp_path, "k1 = [-0.3, -0.1]\nk2 = 0.05\np1 = [-0.002, 0.002]\n"), 5, 3, 64, 36)
    plain = sample_scene(load_scene("harbor"), 5, 3, 64, 36)
    assert plain.distortion == (PINHOLE, PINHOLE) and "k1" not in plain.parameters["drawn"]["rig"]
    (k1_0, k2_0, p1_0, p2_0), (k1_1, k2_1, p1_1, p2_1) = lens.distortion
    assert -0.3 <= k1_0 <= -0.1 and -0.3 <= k1_1 <= -0.1 and k1_0 != k1_1  # each camera draws its own
    assert k2_0 == k2_1 == 0.05 and p2_0 == p2_1 == 0.0 and abs(p1_0) <= 0.002 and p1_0 != p1_1
    assert lens.parameters["drawn"]["rig"]["k1"] == [k1_0, k1_1]
    # Drawn after everything else: the rest of the sequence is what the scene without a lens samples.
    drawn = {
        s: {k: v for k, v in t.items() if k not in ("k1", "k2", "p1", "p2")}
        for s, t in lens.parameters["drawn"].items()
    }
    assert drawn == plain.parameters["drawn"]
    np.testing.assert_array_equal(lens.cam_poses, plain.cam_poses)
    assert [o.summary() for o in lens.objects] == [o.summary() for o in plain.objects]
    assert lens.summary()["distortion"] == {"cam0": list(lens.distortion[0]), "cam1": list(lens.distortion[1])}


@pytest.mark.parametrize(
    "line, key", [("k1 = 1.5", "rig.k1"), ("p2 = [-0.1, 0.0]", "rig.p2"), ("k2 = [0.2, 0.1]", "rig.k2")]
)
def test_out_of_bounds_lens_keys_are_one_line_errors(tmp_path, line, key):
    with pytest.raises(AquaSimError, match=key) as caught:
        scene_with(tmp_path, line + "\n")
    assert "\n" not in str(caught.value)


def test_calibration_files_carry_each_cameras_coefficients():
    D0, D1 = (-0.21, 0.04, 0.001, -0.0005), (-0.19, 0.05, -0.0007, 0.0002)
    rig = StereoRig(Intrinsics(64, 36, math.radians(75.0)), 0.12, distortion=(D0, D1))
    chain = yaml.safe_load(calibration_yaml(rig, np.eye(4)))
    assert chain["cam0"]["distortion_coeffs"] == list(D0) and chain["cam1"]["distortion_coeffs"] == list(D1)
    calibration = rig.calibration()
    assert calibration["D0"] == list(D0) and calibration["D1"] == list(D1)
    assert "D0" not in StereoRig(rig.intrinsics, 0.12).calibration()  # a pinhole writes none
    with pytest.raises(AquaSimError, match="lens distortion"):
        StereoRig(rig.intrinsics, 0.12, distortion=(D0, (0.1, 0.2)))
