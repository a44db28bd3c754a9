"""Lens distortion on real tiny renders: every written layer agrees with the written lens.

Points are taken through the files a user reads (calib.yaml's K and distortion_coeffs, scene.json's camera
poses, the depth, labels and flow EXR/PNGs) with OpenCV's own lens model, never through aquasim's remap.
"""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest
import yaml

from aquasim.render.settings import RenderSettings
from aquasim.scene.description import INTERFACE_ID, SceneDescription
from aquasim.scene.spec import load_scene, sample_scene
from tests.analytic import Box, HorizontalRect, _first_hit, boundary_band
from tests.aquasim.helpers import intrinsics, read_frame, still
from tests.aquasim.render.test_masks_render import FLOOR, WATER, box

pytestmark = pytest.mark.render

TINY = RenderSettings(width=64, height=36, samples=1, denoise=False, max_bounces=1, transmission_bounces=1)
D0, D1 = (-0.3, 0.08, 0.002, -0.0015), (-0.25, 0.06, -0.001, 0.002)  # strong barrel lenses, not alike
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)


def written_camera(root, seq, cam):
    """(K, D, T_world_cam at each frame) of one camera, from calib.yaml and scene.json as written."""
    calib = yaml.safe_load((root / seq / "calib.yaml").read_text())[cam]
    fx, fy, cx, cy = calib["intrinsics"]
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    poses = json.loads((root / seq / "scene.json").read_text())["camera_poses_T_world_cam"][cam]
    return K, np.array(calib["distortion_coeffs"]), np.array(poses)


def rays_of(K, D, pixels):
    """Undistorted normalised (x, y, 1) of distorted pixels (N, 2)."""
    xy = cv2.undistortPointsIter(pixels.reshape(-1, 1, 2).astype(np.float64), K, D, None, None, CRITERIA)
    return np.hstack([xy.reshape(-1, 2), np.ones((len(pixels), 1))])


def project_into(K, D, T_world_cam, points_world):
    """Distorted pixels and camera depths of world points."""
    T_cam_world = np.linalg.inv(T_world_cam)
    cam = points_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    pixels, _ = cv2.projectPoints(cam, np.zeros(3), np.zeros(3), K, D)
    return pixels.reshape(-1, 2), cam[:, 2]


def test_distorted_sequence_reprojects_through_its_written_lens(render_scene, tmp_path):
    from aquasim.sensors.euroc import export_euroc
    from aquasim.sensors.rosbag import camera_info_matrices

    desc = sample_scene(load_scene("harbor"), seed=4, n_frames=1, width=TINY.width, height=TINY.height)
    # The rig turns 3 degrees and moves 0.15 m by the next frame, so the flow is pixels, not tenths.
    turn = np.eye(4)
    turn[:3, :3] = cv2.Rodrigues(np.array([0.0, 0.0, np.radians(3.0)]))[0]
    turn[:3, 3] = desc.cam_poses[0, 0, :3, 3] - turn[:3, :3] @ desc.cam_poses[0, 0, :3, 3] + [0.1, 0.1, 0.05]
    cam_poses = desc.cam_poses.copy()
    cam_poses[:, 1] = turn @ cam_poses[:, 0]
    desc = replace(desc, cam_poses=cam_poses, distortion=(D0, D1))
    entry, root = render_scene(desc, TINY)
    seq = f"{desc.name}/seq_0000"
    (K0, written_D0, poses0), (K1, written_D1, poses1) = (written_camera(root, seq, c) for c in ("cam0", "cam1"))
    np.testing.assert_array_equal(written_D0, D0)
    np.testing.assert_array_equal(written_D1, D1)
    assert entry["calibration"]["D0"] == list(D0) and entry["calibration"]["D1"] == list(D1)
    frame0, frame1 = read_frame(root, seq), read_frame(root, seq, cam="cam1")
    labels0, depth0 = frame0["labels"], frame0["depth"]
    assert labels0.shape == (TINY.height, TINY.width)
    real = (labels0 != INTERFACE_ID) & np.isfinite(depth0)
    v, u = np.nonzero(real)
    world = (rays_of(K0, written_D0, np.stack([u, v], 1)) * depth0[real][:, None]) @ poses0[0][:3, :3].T + poses0[0][
        :3, 3
    ]
    assert len(set(np.unique(labels0[real]))) >= 3  # objects, not just sky

    def agreement(K, D):
        uv1, z1 = project_into(K, D, poses1[0], world)
        uv1 = np.rint(uv1).astype(int)
        inside = (uv1[:, 0] >= 0) & (uv1[:, 0] < TINY.width) & (uv1[:, 1] >= 0) & (uv1[:, 1] < TINY.height)
        rows, cols = uv1[inside, 1], uv1[inside, 0]
        # Pixels hidden in cam1 behind a nearer surface are not seen by both: cam1's depth must agree.
        seen = np.abs(frame1["depth"][rows, cols] - z1[inside]) < 0.05 * z1[inside]
        same = frame1["labels"][rows, cols] == labels0[real][inside]
        return inside.mean(), seen.mean(), same[seen].mean()

    inside, seen, same = agreement(K1, written_D1)
    assert inside > 0.8 and seen > 0.8 and same >= 0.99, (inside, seen, same)
    # The same points projected as if cam1 were a pinhole miss: the lens in the files is what makes them agree.
    assert agreement(K1, np.zeros(4))[1] < seen - 0.1

    # Forward flow of the static shore, in distorted pixels: the next frame's pose through the same lens.
    static = [o["id"] for o in json.loads((root / seq / "scene.json").read_text())["objects"] if len(o["poses"]) == 1]
    still_pixels = np.isin(labels0[real], static) & ~boundary_band(labels0, 1)[real]
    assert still_pixels.sum() > 30
    expected = project_into(K0, written_D0, poses0[1], world[still_pixels])[0] - np.stack([u, v], 1)[still_pixels]
    error = np.linalg.norm(frame0["flow"][real][still_pixels] - expected, axis=1)
    assert np.abs(expected).max() > 1.5
    # Measured: median 0.010 px, largest 0.027 px, for flows up to 2.5 px.
    assert np.median(error) < 0.02 and error.max() < 0.1, (np.median(error), error.max())

    # The EuRoC and ROS exports carry each camera's coefficients.
    mav0 = export_euroc(root / seq, tmp_path / "euroc")
    for cam, D in (("cam0", D0), ("cam1", D1)):
        sensor = yaml.safe_load((mav0 / cam / "sensor.yaml").read_text())
        assert sensor["distortion_model"] == "radial-tangential" and sensor["distortion_coefficients"] == list(D)
        calib = yaml.safe_load((root / seq / "calib.yaml").read_text())
        assert camera_info_matrices(calib, cam, root / seq / "calib.yaml")["d"] == [*D, 0.0]


def test_analytic_labels_and_depth_of_a_crate_hold_through_the_lens(render_scene):
    """The mask test of the crate above calm water (test_masks_render.py), through a strong lens."""
    intr = intrinsics()
    poses = still((0, -5.0, 3.0), (0, 0, 0))
    crate = box(2, (0, 0, 0), (1.2, 1.2, 1.0))
    desc = SceneDescription(
        "lens_crate", 7, 30.0, intr, poses, water=WATER, floor=FLOOR, objects=(crate,), distortion=(D0, D1)
    )
    _, root = render_scene(desc)
    frame = read_frame(root, "lens_crate/seq_0000")
    K, D, T = written_camera(root, "lens_crate/seq_0000", "cam0")
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    surfaces = [HorizontalRect(z=0.0, half_size=20.0, label=INTERFACE_ID), Box((0, 0, 0), (1.2, 1.2, 1.0), 2)]

    def truth(D):
        rays = rays_of(K, D, np.stack([u.ravel(), v.ravel()], 1)) @ T[0][:3, :3].T  # camera z = 1: t is depth
        labels, depth = _first_hit(T[0][:3, 3], rays.reshape(intr.height, intr.width, 3), surfaces)
        return labels, depth

    labels, depth = truth(D)
    keep = ~boundary_band(labels)
    water, dry = (labels == INTERFACE_ID) & keep, (labels == 2) & keep
    assert water.sum() > 1000 and dry.sum() > 50
    assert np.mean(frame["labels"][keep] == labels[keep]) >= 0.995
    assert np.all(frame["mask"][water] == 255) and np.all(frame["mask"][dry] == 0)
    # Depth is the nearest render pixel's, whose ray is up to half a pixel from the pixel's own: measured, a
    # median 0.56 % and a largest 4.4 % from the analytic depth, the largest on the water near the horizon,
    # where the planar depth changes most from one row to the next.
    hit = keep & np.isfinite(depth)
    relative = np.abs(frame["depth"][hit] - depth[hit]) / depth[hit]
    assert np.median(relative) < 0.01 and relative.max() < 0.06, (np.median(relative), relative.max())
    # Truth computed for a pinhole (the lens ignored) disagrees: the test sees the lens.
    pinhole_labels, _ = truth(np.zeros(4))
    assert np.mean(frame["labels"][keep] == pinhole_labels[keep]) < 0.97
