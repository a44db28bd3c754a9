"""`aquasim view --out` read back with Rerun's own dataframe reader: entities, frame counts, clocks and values."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest
import rerun.dataframe as rrd
import yaml

from aquasim.contract.files import read_png
from aquasim.contract.layout import read_manifest
from tests.aquasim.dataset_helpers import aquasim, aquasim_here, one_line_error

pytestmark = pytest.mark.render

SEQUENCE = "harbor/seq_0001"
IMAGE_LAYERS = ("rgb", "mask", "labels", "depth", "flow_magnitude")
IMU_ENTITIES = [f"/imu/{channel}/{kind}" for channel in ("gyroscope", "accelerometer") for kind in ("noisy", "true")]


@pytest.fixture(scope="module")
def recording(tiny_dataset, tmp_path_factory):
    """(dataset root, manifest entry of SEQUENCE, the recording read back)."""
    _, root, _ = tiny_dataset
    out = tmp_path_factory.mktemp("rerun") / "tiny.rrd"
    aquasim("view", root, "--sequence", SEQUENCE, "--out", out)
    (entry,) = [s for s in read_manifest(root)["sequences"] if s["id"] == SEQUENCE]
    return root, entry, rrd.load_recording(str(out))


def _table(recording, index: str, contents: str) -> pa.Table:
    return recording.view(index=index, contents=contents).select().read_all()


def _csv(path):
    return (
        np.loadtxt(path, delimiter=",", comments="#", dtype=np.int64, usecols=0),
        np.loadtxt(path, delimiter=",", comments="#")[:, 1:],
    )


def _quaternion_matrix(w, x, y, z) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_entity_paths_and_frames_per_entity(recording):
    _, entry, rec = recording
    frames = _table(rec, "frame", "/world/**")
    entities = {
        frames.schema.field(name).metadata[b"rerun.entity_path"].decode()
        for name in frames.column_names
        if frames.schema.field(name).metadata.get(b"rerun.kind") == b"data"
    }
    cameras = {f"/world/{cam}" for cam in ("cam0", "cam1")}
    expected = {"/world", "/world/trajectory"} | cameras | {f"{c}/{layer}" for c in cameras for layer in IMAGE_LAYERS}
    assert entities == expected
    n = len(entry["frames"])
    assert frames.num_rows == n
    for cam in cameras:
        for layer in IMAGE_LAYERS:
            assert frames.column(f"{cam}/{layer}:ImageBuffer").null_count == 0, (cam, layer)
        assert frames.column(f"{cam}:Translation3D").null_count == 0
    imu = _table(rec, "imu_sample", "/imu/**")
    assert {c.split(":")[0] for c in imu.column_names if c.startswith("/imu")} == set(IMU_ENTITIES)


def test_timelines_carry_the_datasets_timestamps(recording):
    root, entry, rec = recording
    frames = _table(rec, "frame", "/world/**")
    assert frames.column("frame").to_pylist() == [f["index"] for f in entry["frames"]]
    assert frames.column("time").cast(pa.int64()).to_pylist() == [f["timestamp_ns"] for f in entry["frames"]]
    imu_ns, _ = _csv(root / entry["files"]["imu"])
    imu = _table(rec, "imu_sample", "/imu/**")
    assert imu.column("time").cast(pa.int64()).to_pylist() == imu_ns.tolist()
    assert imu.column("imu_sample").to_pylist() == list(range(len(imu_ns)))


def test_mask_labels_and_imu_values_are_the_files(recording):
    root, entry, rec = recording
    frames = _table(rec, "frame", "/world/**")
    for i, frame in enumerate(entry["frames"]):
        for layer in ("mask", "labels"):
            png = read_png(root / frame["cam1"][layer])
            (fmt,) = frames.column(f"/world/cam1/{layer}:ImageFormat")[i].as_py()
            (buffer,) = frames.column(f"/world/cam1/{layer}:ImageBuffer")[i].as_py()
            assert (fmt["width"], fmt["height"]) == (png.shape[1], png.shape[0])
            pixels = np.frombuffer(bytes(buffer), dtype=png.dtype).reshape(png.shape)
            np.testing.assert_array_equal(pixels, png)
        assert set(np.unique(read_png(root / frame["cam1"]["mask"]))) == {0, 255}  # both classes are in view
    imu = _table(rec, "imu_sample", "/imu/**")
    for key, kind in (("imu", "noisy"), ("imu_gt", "true")):
        _, values = _csv(root / entry["files"][key])
        for k in (0, len(values) // 2, len(values) - 1):
            np.testing.assert_array_equal(imu.column(f"/imu/gyroscope/{kind}:Scalar")[k].as_py(), values[k, :3])
            np.testing.assert_array_equal(imu.column(f"/imu/accelerometer/{kind}:Scalar")[k].as_py(), values[k, 3:])


def test_annotation_contexts_name_every_class(recording):
    root, entry, rec = recording
    static = rec.view(index="frame", contents="/world/**").select_static().read_all()

    def labels(column):
        (items,) = static.column(column)[0].as_py()
        return {item["class_id"]: item["class_description"]["info"]["label"] for item in items}

    scene = json.loads((root / entry["files"]["scene"]).read_text())
    assert labels("/world:AnnotationContext") == {int(k): v for k, v in scene["labels"].items()}
    assert {o["category"] for o in scene["objects"]} <= set(labels("/world:AnnotationContext").values())
    for cam in ("cam0", "cam1"):
        assert labels(f"/world/{cam}/mask:AnnotationContext") == {0: "real", 255: "virtual"}


def test_camera_frusta_follow_groundtruth(recording):
    root, entry, rec = recording
    frames = _table(rec, "frame", "/world/**")
    static = rec.view(index="frame", contents="/world/**").select_static().read_all()
    calib = yaml.safe_load((root / entry["files"]["calib"]).read_text())
    truth_ns, truth = _csv(root / entry["files"]["groundtruth"])
    for cam in ("cam0", "cam1"):
        fx, fy, cx, cy = calib[cam]["intrinsics"]
        (projection,) = static.column(f"/world/{cam}:PinholeProjection")[0].as_py()
        np.testing.assert_allclose(np.reshape(projection, (3, 3)).T, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], rtol=1e-6)
        for i, frame in enumerate(entry["frames"]):
            row = truth[int(np.flatnonzero(truth_ns == frame["timestamp_ns"])[0])]
            T_world_imu = np.eye(4)
            T_world_imu[:3, :3], T_world_imu[:3, 3] = _quaternion_matrix(*row[3:7]), row[:3]
            expected = T_world_imu @ np.linalg.inv(np.asarray(calib[cam]["T_cam_imu"]))
            (translation,) = frames.column(f"/world/{cam}:Translation3D")[i].as_py()
            (rotation,) = frames.column(f"/world/{cam}:TransformMat3x3")[i].as_py()
            np.testing.assert_allclose(translation, expected[:3, 3], atol=1e-5)
            np.testing.assert_allclose(np.reshape(rotation, (3, 3)).T, expected[:3, :3], atol=1e-6)


def test_bad_input_is_one_line_and_exit_2(recording, tmp_path):
    root, _, _ = recording
    one_line_error(
        aquasim("view", root, "--sequence", "harbor/seq_0099", "--out", tmp_path / "a.rrd", check=False),
        "--sequence",
        "harbor/seq_0099",
        "harbor/seq_0000",
    )
    one_line_error(aquasim_here("view", tmp_path / "nothing", "--out", tmp_path / "a.rrd"), "manifest.json")
    one_line_error(aquasim_here("view", root, "--out", tmp_path / "a.txt"), ".rrd")
    (tmp_path / "taken.rrd").write_bytes(b"mine")
    one_line_error(aquasim_here("view", root, "--out", tmp_path / "taken.rrd"), "--overwrite")
    assert (tmp_path / "taken.rrd").read_bytes() == b"mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken.rrd"]  # no temporary file left behind
