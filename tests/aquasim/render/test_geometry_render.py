"""Intrinsics and flow on real renders: pixels land where K and the poses say."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from aquasim.render.blender import build_scene
from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import look_at, project
from aquasim.scene.description import Floor, SceneDescription
from aquasim.scene.objects import make_object
from tests.analytic import boundary_band
from tests.aquasim.helpers import intrinsics, read_frame, stereo_poses, still

pytestmark = pytest.mark.render

SHARP = RenderSettings(width=160, height=90, samples=1, denoise=False, max_bounces=1, transmission_bounces=1)


def _ball(instance_id, centre, radius):
    pose = np.eye(4)
    pose[:3, 3] = centre
    return make_object("sphere", instance_id, "flying", pose[None], np.random.default_rng(0), scale=(radius,) * 3)


def test_small_spheres_render_where_K_projects_them(render_scene):
    intr = intrinsics(SHARP.width, SHARP.height, fov_deg=60.0)
    poses = still((0.3, -0.2, 0.5), (1.0, 6.0, 0.9))
    T_world_cam = poses[0, 0]
    points_cam = np.array([[0.0, 0.0, 4.0], [0.9, -0.4, 3.5], [-1.1, 0.5, 4.5], [0.6, 0.55, 3.0]])
    points_world = points_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    balls = [_ball(2 + i, p, 0.08) for i, p in enumerate(points_world)]
    desc = SceneDescription("dots", 3, 30.0, intr, poses, water=None, floor=None, objects=tuple(balls))
    entry, root = render_scene(desc, SHARP)
    labels = read_frame(root, "dots/seq_0000")["labels"]
    expected, _ = project(intr.K, T_world_cam, points_world)
    np.testing.assert_allclose(entry["calibration"]["K0"], intr.K)
    for i, (u, v) in enumerate(expected):
        rows, cols = np.nonzero(labels == 2 + i)
        assert len(rows) > 10
        assert math.hypot(cols.mean() - u, rows.mean() - v) < 0.5, (i, cols.mean(), rows.mean(), u, v)


def test_manifest_K_matches_blenders_camera():
    intr = intrinsics(200, 120, fov_deg=68.0)
    desc = SceneDescription("k", 0, 30.0, intr, still((0, 0, 1), (0, 5, 1)), water=None, floor=None)
    built = build_scene(desc, RenderSettings(width=200, height=120))
    cam = built.cameras[0].data
    render = bpy.context.scene.render
    # BlenderProc's formula for sensor_fit HORIZONTAL, square pixels, OpenCV pixel centres.
    f_px = cam.lens / cam.sensor_width * render.resolution_x
    cx = (render.resolution_x - 1) / 2 - cam.shift_x * render.resolution_x
    cy = (render.resolution_y - 1) / 2 + cam.shift_y * render.resolution_x
    np.testing.assert_allclose(intr.K, [[f_px, 0, cx], [0, f_px, cy], [0, 0, 1]], rtol=1e-6)


def test_forward_flow_of_a_static_scene_follows_depth_and_camera_motion(render_scene):
    intr = intrinsics(SHARP.width, SHARP.height, fov_deg=70.0)
    start = look_at((0.0, -3.0, 1.5), (0.0, 3.0, -2.0))
    moved = look_at((0.12, -2.9, 1.53), (0.1, 3.0, -1.9))  # translation and a small rotation
    poses = stereo_poses([start, moved])
    balls = (_ball(2, (0.5, 1.0, -1.2), 0.8), _ball(3, (-1.2, 2.5, -1.0), 1.0))
    desc = SceneDescription("flow", 5, 30.0, intr, poses, water=None, floor=Floor(depth_m=2.0), objects=balls)
    _, root = render_scene(desc, SHARP)
    frame = read_frame(root, "flow/seq_0000")
    depth, flow, labels = frame["depth"], frame["flow"], frame["labels"]
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(float)
    valid = np.isfinite(depth) & ~boundary_band(labels, 2) & ~boundary_band(np.isfinite(depth).astype(int), 2)
    assert valid.mean() > 0.5
    pix = np.stack([u[valid], v[valid], np.ones(valid.sum())], axis=1)
    cam_points = (pix @ np.linalg.inv(intr.K).T) * depth[valid][:, None]
    world = cam_points @ start[:3, :3].T + start[:3, 3]
    predicted, _ = project(intr.K, moved, world)
    expected_flow = predicted - pix[:, :2]
    assert np.abs(expected_flow).max() > 3.0  # the motion is large enough for a sign error to show
    error = np.linalg.norm(flow[valid] - expected_flow, axis=1)
    # Measured: median 1.9e-5 px, max 5.3e-5 px over 13 539 pixels (float32 EXR and Blender's own vector pass);
    # docs/dataset.md: "matches depth and camera motion to 1e-4 px".
    assert error.max() < 1e-4 and np.median(error) < 4e-5, (np.median(error), error.max())


def test_flow_of_a_turning_camera_is_its_rotation_on_objects_and_sky_alike(render_scene):
    """A camera that only turns sees no parallax: every pixel, near or at infinity, moves by K R K^-1. Blender's
    Vector pass gives that on the sphere (an independent truth for the sky's flow, which the pass leaves at 0)."""
    intr = intrinsics(SHARP.width, SHARP.height, fov_deg=70.0)
    eye = (0.0, 0.0, 1.0)
    start, turned = look_at(eye, (0.0, 6.0, 1.0)), look_at(eye, (0.35, 6.0, 1.2))
    poses = stereo_poses([start, turned])
    desc = SceneDescription("turn", 5, 30.0, intr, poses, water=None, floor=None, objects=(_ball(2, (0.5, 4, 0.8), 2),))
    _, root = render_scene(desc, SHARP)
    frame = read_frame(root, "turn/seq_0000")
    flow, sky = frame["flow"], ~np.isfinite(frame["depth"])
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(float)
    pixels = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    moved = intr.K @ turned[:3, :3].T @ start[:3, :3] @ np.linalg.inv(intr.K) @ pixels
    expected = (moved[:2] / moved[2] - pixels[:2]).T.reshape(flow.shape)
    assert np.abs(expected).max() > 3.0 and 0.2 < sky.mean() < 0.9
    error = np.linalg.norm(flow - expected, axis=-1)
    sphere = ~sky & ~boundary_band(sky.astype(int), 1)
    assert error[sphere].max() < 1e-3, error[sphere].max()  # Blender's own Vector pass
    assert error[sky].max() < 1e-3, error[sky].max()


def test_blender_cameras_follow_groundtruth_composed_with_T_cam_imu(tmp_path):
    from aquasim.render.jobs import _write_sensor_streams
    from aquasim.scene.camera import CV_TO_BLENDER_CAMERA
    from aquasim.scene.spec import load_scene, sample_scene
    from aquasim.sensors.rotations import matrix_from_quat, pose_matrix
    from aquasim.sensors.streams import frame_timestamps_ns, read_groundtruth_csv

    desc = sample_scene(load_scene("harbor"), seed=11, n_frames=5, width=32, height=18)
    _write_sensor_streams(desc, tmp_path)
    truth = read_groundtruth_csv(tmp_path / "groundtruth.csv")
    built = build_scene(desc, RenderSettings(width=32, height=18))
    rows = np.searchsorted(truth.timestamps_ns, frame_timestamps_ns(desc.n_frames, desc.fps))
    for c, name in enumerate(("T_cam0_imu", "T_cam1_imu")):
        T_cam_imu = np.asarray(desc.parameters[name])
        for frame, row in enumerate(rows):
            T_world_imu = pose_matrix(matrix_from_quat(truth.quaternion[row]), truth.position[row])
            bpy.context.scene.frame_set(frame + 1)
            T_world_cam = np.array(built.cameras[c].matrix_world) @ CV_TO_BLENDER_CAMERA
            np.testing.assert_allclose(T_world_cam, T_world_imu @ np.linalg.inv(T_cam_imu), atol=1e-6)


def test_cam0_pixels_reproject_into_cam1_onto_the_same_instance(render_scene):
    """Back-project cam0's real pixels with depth and K0, move them by T_cam1_cam0, project with K1."""
    from aquasim.contract.files import read_png
    from aquasim.scene.spec import load_scene, sample_scene

    desc = sample_scene(load_scene("harbor"), seed=4, n_frames=1, width=SHARP.width, height=SHARP.height)
    entry, root = render_scene(desc, SHARP)
    calib = entry["calibration"]
    K0, K1, T_cam1_cam0 = (np.asarray(calib[k]) for k in ("K0", "K1", "T_cam1_cam0"))
    files = entry["frames"][0]
    labels0, labels1 = (read_png(root / files[c]["labels"]) for c in ("cam0", "cam1"))
    depth0 = read_frame(root, f"{desc.name}/seq_0000")["depth"]
    real = (labels0 != 1) & np.isfinite(depth0)
    v, u = np.nonzero(real)
    points0 = (np.stack([u, v, np.ones_like(u)], axis=1) @ np.linalg.inv(K0).T) * depth0[real][:, None]
    points1 = points0 @ T_cam1_cam0[:3, :3].T + T_cam1_cam0[:3, 3]
    uv1 = points1 @ K1.T
    uv1 = np.rint(uv1[:, :2] / uv1[:, 2:3]).astype(int)
    inside = (uv1[:, 0] >= 0) & (uv1[:, 0] < SHARP.width) & (uv1[:, 1] >= 0) & (uv1[:, 1] < SHARP.height)
    assert inside.mean() > 0.8 and len(set(np.unique(labels0[real]))) >= 3  # objects, not just sky
    same = labels1[uv1[inside, 1], uv1[inside, 0]] == labels0[real][inside]
    # Pixels hidden in cam1 behind a nearer surface are not "visible in both views": leave them out
    # by requiring cam1's depth there to agree with the moved point's depth.
    depth1 = read_frame(root, f"{desc.name}/seq_0000", cam="cam1")["depth"]
    seen = np.abs(depth1[uv1[inside, 1], uv1[inside, 0]] - points1[inside, 2]) < 0.05 * points1[inside, 2]
    assert seen.mean() > 0.8
    assert same[seen].mean() >= 0.99, same[seen].mean()
