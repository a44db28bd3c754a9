"""`aquasim export rosbag` read back with rosbags' own reader: counts, stamps, pixels, IMU values, CameraInfo."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tests.aquasim.dataset_helpers import aquasim, aquasim_here, one_line_error

pytestmark = pytest.mark.render

TOPICS = {
    "/cam0/image_raw": "sensor_msgs/msg/Image",
    "/cam1/image_raw": "sensor_msgs/msg/Image",
    "/cam0/camera_info": "sensor_msgs/msg/CameraInfo",
    "/cam1/camera_info": "sensor_msgs/msg/CameraInfo",
    "/cam0/mask": "sensor_msgs/msg/Image",
    "/imu0": "sensor_msgs/msg/Imu",
    "/groundtruth/pose": "geometry_msgs/msg/PoseStamped",
}


@pytest.fixture(scope="module")
def bag_path(harbor_render, tmp_path_factory):
    """The bag, with the mask, of the shared tiny render."""
    root, seq = harbor_render
    path = tmp_path_factory.mktemp("rosbag") / "bag"
    aquasim("export", "rosbag", str(root / seq["id"]), str(path), "--mask")
    return path


@pytest.fixture(scope="module")
def bag(harbor_render, bag_path):
    """(dataset root, its manifest's sequence, {topic: [(bag time, message)]}) of a bag of a tiny render."""
    root, seq = harbor_render
    typestore = get_typestore(Stores.ROS2_JAZZY)
    messages = {}
    with Reader(bag_path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TOPICS
        for connection, stamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                (stamp, typestore.deserialize_cdr(raw, connection.msgtype))
            )
    return root, seq, messages


def _stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def _csv(path):
    return np.loadtxt(path, delimiter=",", comments="#", dtype=np.int64, usecols=0), np.loadtxt(
        path, delimiter=",", comments="#"
    )[:, 1:]


def test_counts_and_stamps_equal_the_dataset(bag):
    root, seq, messages = bag
    frame_ns = [f["timestamp_ns"] for f in seq["frames"]]
    imu_ns, _ = _csv(root / seq["files"]["imu"])
    truth_ns, _ = _csv(root / seq["files"]["groundtruth"])
    expected = {topic: frame_ns for topic in TOPICS if topic.startswith("/cam")}
    expected |= {"/imu0": imu_ns.tolist(), "/groundtruth/pose": truth_ns.tolist()}
    for topic, stamps in expected.items():
        assert [_stamp_ns(m) for _, m in messages[topic]] == stamps, topic
        assert [t for t, _ in messages[topic]] == stamps, topic  # the bag's own time is the header stamp
    frame_ids = {topic: {m.header.frame_id for _, m in messages[topic]} for topic in TOPICS}
    assert frame_ids == {
        "/cam0/image_raw": {"cam0"},
        "/cam1/image_raw": {"cam1"},
        "/cam0/camera_info": {"cam0"},
        "/cam1/camera_info": {"cam1"},
        "/cam0/mask": {"cam0"},
        "/imu0": {"imu0"},
        "/groundtruth/pose": {"world"},
    }


def test_image_bytes_equal_the_pngs(bag):
    root, seq, messages = bag
    for topic, cam, layer, encoding in (
        ("/cam0/image_raw", "cam0", "rgb", "rgb8"),
        ("/cam1/image_raw", "cam1", "rgb", "rgb8"),
        ("/cam0/mask", "cam0", "mask", "mono8"),
    ):
        for frame, (_, message) in zip(seq["frames"], messages[topic]):
            png = cv2.imread(str(root / frame[cam][layer]), cv2.IMREAD_UNCHANGED)
            png = png[..., ::-1] if png.ndim == 3 else png  # OpenCV reads BGR; rgb8 is R, G, B
            assert message.encoding == encoding and (message.height, message.width) == png.shape[:2]
            assert message.step == png.shape[1] * (3 if png.ndim == 3 else 1)
            assert bytes(message.data) == np.ascontiguousarray(png).tobytes(), (topic, frame["index"])


def test_imu_values_equal_imu0_csv_with_covariances_from_imu_yaml(bag):
    root, seq, messages = bag
    _, values = _csv(root / seq["files"]["imu"])
    noise = yaml.safe_load((root / seq["files"]["imu_calib"]).read_text())
    rate = noise["update_rate"]
    for row, (_, m) in zip(values, messages["/imu0"]):
        v = m.angular_velocity, m.linear_acceleration
        np.testing.assert_array_equal([v[0].x, v[0].y, v[0].z, v[1].x, v[1].y, v[1].z], row)
        assert m.orientation_covariance[0] == -1.0  # no orientation estimate
        np.testing.assert_allclose(
            m.angular_velocity_covariance.reshape(3, 3),
            np.eye(3) * noise["gyroscope_noise_density"] ** 2 * rate,
            rtol=1e-12,
        )
        np.testing.assert_allclose(
            m.linear_acceleration_covariance.reshape(3, 3),
            np.eye(3) * noise["accelerometer_noise_density"] ** 2 * rate,
            rtol=1e-12,
        )
    _, truth = _csv(root / seq["files"]["groundtruth"])
    for row, (_, m) in zip(truth, messages["/groundtruth/pose"]):
        p, q = m.pose.position, m.pose.orientation
        np.testing.assert_array_equal([p.x, p.y, p.z, q.w, q.x, q.y, q.z], row[:7])


def test_camera_info_P_reproduces_the_manifests_K_and_baseline(bag):
    _, seq, messages = bag
    K, baseline = np.asarray(seq["calibration"]["K0"]), seq["calibration"]["baseline_m"]
    for cam in ("cam0", "cam1"):
        for _, info in messages[f"/{cam}/camera_info"]:
            P = info.p.reshape(3, 4)
            np.testing.assert_allclose(P[:, :3], K, rtol=1e-12)
            np.testing.assert_allclose(info.k.reshape(3, 3), K, rtol=1e-12)
            np.testing.assert_array_equal(info.r.reshape(3, 3), np.eye(3))
            assert list(info.d) == [0.0] * 5 and info.distortion_model == "plumb_bob"
            assert [info.width, info.height] == seq["resolution"]
            # ROS stereo: P[0,3] = -fx * baseline for the right camera, 0 for the left
            assert P[0, 3] == pytest.approx(0.0 if cam == "cam0" else -K[0, 0] * baseline, rel=1e-12, abs=1e-12)


def test_bad_input_is_one_line_and_exit_2(bag, bag_path, tmp_path):
    root, seq, _ = bag
    sequence = str(root / seq["id"])
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "notes.txt").write_text("mine")
    cases = {
        "no such directory": [str(root / "harbor" / "seq_0099"), str(tmp_path / "b1")],
        "exists; pass --overwrite": [sequence, str(bag_path)],
        "is not a ROS 2 bag": [sequence, str(tmp_path / "taken"), "--overwrite"],
        "does not exist": [sequence, str(tmp_path / "missing" / "bag")],
    }
    for i, (message, args) in enumerate(cases.items()):  # the first in a process of its own
        one_line_error(
            aquasim("export", "rosbag", *args, check=False) if i == 0 else aquasim_here("export", "rosbag", *args),
            message,
        )
    assert (tmp_path / "taken" / "notes.txt").read_text() == "mine"


def test_overwrite_replaces_a_bag_and_leaves_no_temporary_files(bag, tmp_path):
    root, seq, _ = bag
    sequence = str(root / seq["id"])
    aquasim("export", "rosbag", sequence, str(tmp_path / "bag"))
    assert aquasim_here("export", "rosbag", sequence, str(tmp_path / "bag"), "--overwrite", "--mask").returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    with Reader(tmp_path / "bag") as reader:
        assert "/cam0/mask" in {c.topic for c in reader.connections}
