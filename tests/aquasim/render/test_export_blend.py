"""`aquasim export blend` reopened by bpy in a fresh process: frames, objects, cameras and a render, against
`aquasim render`."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from aquasim.contract.files import read_png
from aquasim.render.image_noise import recorded_image
from aquasim.scene.description import ImageNoise
from aquasim.sensors.streams import read_groundtruth_csv
from tests.aquasim.dataset_helpers import HARBOR, aquasim, aquasim_here, one_line_error

pytestmark = pytest.mark.render

N = int(HARBOR[HARBOR.index("--n") + 1])
ARGS = HARBOR  # the options of the shared render (conftest.py's harbor_render): the file must draw that sequence
#: OpenCV camera axes (x right, y down, z forward) to Blender's (x right, y up, looking down -z).
OPENCV_TO_BLENDER = np.diag([1.0, -1.0, -1.0, 1.0])

# Runs in a fresh Python: opens the file, reports what it holds, renders frame RENDERED (both views, as saved).
REOPEN = textwrap.dedent("""
    import json, sys
    import bpy
    blend, out, rendered = sys.argv[1], sys.argv[2], int(sys.argv[3])
    bpy.ops.wm.open_mainfile(filepath=blend)
    scene = bpy.context.scene
    report = {"frame_range": [scene.frame_start, scene.frame_end], "active_camera": scene.camera.name,
              "resolution": [scene.render.resolution_x, scene.render.resolution_y], "samples": scene.cycles.samples,
              "fps": scene.render.fps, "paths": sorted(bpy.utils.blend_paths(absolute=False)),
              "objects": {}, "matrices": {}}
    for obj in bpy.data.objects:
        report["objects"][obj.name] = {"type": obj.type, "category": obj.get("aquasim_category"),
                                       "id": obj.get("aquasim_instance_id"), "pass_index": obj.pass_index,
                                       "modifiers": [m.type for m in obj.modifiers]}
    water = bpy.data.objects["water"]
    curves = water.animation_data.action.layers[0].strips[0].channelbag(water.animation_data.action_slot).fcurves
    report["ocean_time_keys"] = [list(k.co) for c in curves if c.data_path.endswith(".time") for k in c.keyframe_points]
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        report["matrices"][frame] = {o.name: [list(row) for row in o.matrix_world] for o in bpy.data.objects}
    report["views"] = [v.name for v in scene.render.views if v.use] if scene.render.use_multiview else []
    scene.frame_set(rendered + 1)
    scene.render.filepath = f"{out}/cam"  # the views' suffixes name the files: cam0.png and cam1.png
    bpy.ops.render.render(write_still=True)
    with open(f"{out}/report.json", "w") as f:
        json.dump(report, f)
""")


@pytest.fixture(scope="module")
def exported(harbor_render, tmp_path_factory):
    """(dataset sequence dir, report of the reopened file, folder of its renders of frame 1)."""
    dataset, sequence = harbor_render
    root = tmp_path_factory.mktemp("export_blend")
    assert aquasim_here("export", "blend", *ARGS, "--out", str(root / "harbor.blend")).returncode == 0
    subprocess.run(
        [sys.executable, "-c", REOPEN, str(root / "harbor.blend"), str(root), "1"],
        check=True,
        capture_output=True,
        timeout=600,
    )
    return dataset / sequence["id"], json.loads((root / "report.json").read_text()), root


def _quaternion_matrix(w, x, y, z) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_frame_range_settings_and_objects_match_the_render(exported):
    seq, report, _ = exported
    scene = json.loads((seq / "scene.json").read_text())
    assert report["frame_range"] == [1, N]  # dataset frame i is Blender frame i + 1
    assert report["active_camera"] == "cam0" and report["resolution"] == [32, 18] and report["samples"] == 1
    assert report["views"] == ["cam0", "cam1"]  # one render gives both cameras, as aquasim renders them
    assert report["fps"] == scene["fps"]
    assert all(p.startswith("//") and ".." not in p for p in report["paths"]), report["paths"]  # opens anywhere
    objects = report["objects"]
    assert {"cam0", "cam1", "sun", "water", "floor"} <= set(objects)
    assert objects["cam0"]["type"] == objects["cam1"]["type"] == "CAMERA" and objects["sun"]["type"] == "LIGHT"
    assert objects["water"]["modifiers"] == ["OCEAN"]
    by_id = {o["id"]: o for o in objects.values() if o["category"] not in (None, "water", "floor")}
    assert {i: o["category"] for i, o in by_id.items()} == {o["id"]: o["category"] for o in scene["objects"]}
    assert all(o["pass_index"] == i for i, o in by_id.items())


def test_ocean_time_is_keyed_over_every_frame(exported):
    seq, report, _ = exported
    fps = json.loads((seq / "scene.json").read_text())["fps"]
    keys = {round(frame): time for frame, time in report["ocean_time_keys"]}
    assert set(range(1, N + 1)) <= set(keys)
    time_scale = json.loads((seq / "scene.json").read_text())["water"]["waves"]["time_scale"]
    for frame in range(1, N + 1):  # the waves' clock: seconds since dataset frame 0, times the scene's time scale
        assert keys[frame] == pytest.approx((frame - 1) / fps * time_scale, abs=1e-6)


def test_camera_matrices_equal_groundtruth_composed_with_T_cam_imu(exported):
    seq, report, _ = exported
    truth = read_groundtruth_csv(seq / "groundtruth.csv")
    calib = yaml.safe_load((seq / "calib.yaml").read_text())
    fps = json.loads((seq / "scene.json").read_text())["fps"]
    for i in range(N):
        row = int(np.flatnonzero(truth.timestamps_ns == round(i * 1e9 / fps))[0])
        T_world_imu = np.eye(4)
        T_world_imu[:3, :3] = _quaternion_matrix(*truth.quaternion[row])
        T_world_imu[:3, 3] = truth.position[row]
        for cam in ("cam0", "cam1"):
            expected = T_world_imu @ np.linalg.inv(np.asarray(calib[cam]["T_cam_imu"])) @ OPENCV_TO_BLENDER
            np.testing.assert_allclose(report["matrices"][str(i + 1)][cam], expected, atol=1e-6, err_msg=f"{cam} {i}")


def test_objects_ride_where_the_render_put_them(exported):
    seq, report, _ = exported
    scene = json.loads((seq / "scene.json").read_text())
    names = {o["id"]: name for name, o in report["objects"].items() if o["id"] is not None}
    floating = [o for o in scene["objects"] if len(o["poses"]) > 1]
    assert floating, "harbor has floating objects"
    for obj in scene["objects"]:
        for i in range(N):
            pose = obj["poses"][min(i, len(obj["poses"]) - 1)]
            np.testing.assert_allclose(report["matrices"][str(i + 1)][names[obj["id"]]], pose, atol=1e-5)


def test_rendering_the_file_gives_the_bytes_of_aquasim_render(exported):
    seq, _, renders = exported
    scene = json.loads((seq / "scene.json").read_text())
    # aquasim applies the camera (exposure, white balance, sensor noise) after Blender renders: the saved file
    # renders the clean image, and the same camera model on it must give the written frame byte for byte.
    camera = ImageNoise(**{k: tuple(v) if isinstance(v, list) else v for k, v in scene["noise"].items()})
    assert camera.full_well_e > 0  # harbor's sensor adds noise: the comparison checks the camera model too
    for c, cam in enumerate(("cam0", "cam1")):
        recorded = recorded_image(read_png(renders / f"{cam}.png"), camera, scene["seed"], 1, c)
        assert np.array_equal(recorded, read_png(seq / cam / "rgb" / "000001.png")), cam


def test_bad_input_is_one_line_and_exit_2(exported, tmp_path):
    _, _, root = exported
    cases = {
        "exists; pass --overwrite": ["--out", str(root / "harbor.blend")],
        "must end in .blend": ["--out", str(tmp_path / "harbor.txt")],
        "does not exist": ["--out", str(tmp_path / "missing" / "harbor.blend")],
    }
    for message, out in cases.items():
        one_line_error(aquasim_here("export", "blend", *ARGS, *out), message)
    one_line_error(
        aquasim("export", "blend", "--scene", "atlantis", "--out", tmp_path / "a.blend", check=False), "atlantis"
    )
    assert not list(tmp_path.iterdir())  # nothing half-written left behind


def test_overwrite_replaces_the_file(exported, tmp_path):
    out = tmp_path / "again.blend"
    out.write_bytes(b"old")
    assert aquasim_here("export", "blend", *ARGS, "--n", "1", "--out", str(out), "--overwrite").returncode == 0
    assert out.read_bytes()[:7] == b"BLENDER" or out.read_bytes()[:4] == b"\x28\xb5\x2f\xfd"  # plain or zstd
    assert [p.name for p in tmp_path.iterdir()] == ["again.blend"]
