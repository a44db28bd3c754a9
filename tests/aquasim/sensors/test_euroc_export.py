"""EuRoC export read back with plain csv/yaml readers: every column, unit, file name and transform."""

import csv
import json

import cv2
import numpy as np
import pytest
import yaml

from aquasim.errors import AquaSimError
from aquasim.sensors.euroc import export_euroc
from aquasim.sensors.imu import imu_grade
from aquasim.sensors.streams import write_sensor_streams
from aquasim.sensors.trajectory import default_T_cam0_imu, make_trajectory

FPS, FRAMES, RATE, W, H = 20, 4, 200, 16, 12
K = [200.0, 201.0, 7.5, 5.5]


def fake_sequence(root):
    """What the renderer leaves behind, made here with numpy images and our own sensor files."""
    seq = root / "harbor" / "seq_0000"
    rng = np.random.default_rng(0)
    for cam in ("cam0", "cam1"):
        (seq / cam / "rgb").mkdir(parents=True)
        for i in range(FRAMES):
            cv2.imwrite(str(seq / cam / "rgb" / f"{i:06d}.png"), rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
    T_cam0_imu = default_T_cam0_imu(0.12)
    T_cam1_cam0 = np.eye(4)
    T_cam1_cam0[0, 3] = -0.12
    T_cam1_imu = T_cam1_cam0 @ T_cam0_imu
    camera = {
        "camera_model": "pinhole",
        "intrinsics": K,
        "distortion_model": "radtan",
        "distortion_coeffs": [0.0, 0.0, 0.0, 0.0],
        "resolution": [W, H],
    }
    calib = {
        "cam0": dict(camera, T_cam_imu=T_cam0_imu.tolist()),
        "cam1": dict(camera, T_cam_imu=T_cam1_imu.tolist(), T_cn_cnm1=T_cam1_cam0.tolist()),
    }
    (seq / "calib.yaml").write_text(yaml.safe_dump(calib))
    (seq / "scene.json").write_text(json.dumps({"fps": FPS, "seed": 1}))
    traj = make_trajectory("bobbing", None, np.random.default_rng(1))
    write_sensor_streams(seq, traj, imu_grade("mid"), FRAMES, FPS, np.random.default_rng(2))
    return seq, {"cam0": T_cam0_imu, "cam1": T_cam1_imu}


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return [c.strip() for c in rows[0]], rows[1:]


def test_export_writes_the_euroc_layout(tmp_path):
    seq, T_cam_imu = fake_sequence(tmp_path / "data")
    mav0 = export_euroc(seq, tmp_path / "out")
    assert mav0 == tmp_path / "out" / "mav0"
    frame_ns = [0, 50_000_000, 100_000_000, 150_000_000]

    for cam in ("cam0", "cam1"):
        header, rows = read_csv(mav0 / cam / "data.csv")
        assert header == ["#timestamp [ns]", "filename"]
        assert rows == [[str(t), f"{t}.png"] for t in frame_ns]
        for i, t in enumerate(frame_ns):
            exported = cv2.imread(str(mav0 / cam / "data" / f"{t}.png"), cv2.IMREAD_UNCHANGED)
            source = cv2.imread(str(seq / cam / "rgb" / f"{i:06d}.png"))
            assert exported.dtype == np.uint8 and exported.shape == (H, W)  # mono 8-bit like EuRoC
            np.testing.assert_array_equal(exported, cv2.cvtColor(source, cv2.COLOR_BGR2GRAY))
        sensor = yaml.safe_load((mav0 / cam / "sensor.yaml").read_text())
        assert sensor["sensor_type"] == "camera" and sensor["rate_hz"] == FPS
        assert sensor["resolution"] == [W, H] and sensor["intrinsics"] == K and sensor["camera_model"] == "pinhole"
        assert sensor["distortion_model"] == "radial-tangential" and sensor["distortion_coefficients"] == [0, 0, 0, 0]
        assert sensor["T_BS"]["rows"] == 4 and sensor["T_BS"]["cols"] == 4
        T_BS = np.array(sensor["T_BS"]["data"]).reshape(4, 4)
        np.testing.assert_allclose(T_BS, np.linalg.inv(T_cam_imu[cam]), atol=1e-12)
        np.testing.assert_allclose(T_BS[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-12)  # optical axis = body forward
    lever = np.array(yaml.safe_load((mav0 / "cam1" / "sensor.yaml").read_text())["T_BS"]["data"]).reshape(4, 4)[:3, 3]
    np.testing.assert_allclose(lever, [0.05, -0.06, 0.0], atol=1e-12)  # right camera on body -y

    header, rows = read_csv(mav0 / "imu0" / "data.csv")
    assert header == [
        "#timestamp [ns]",
        "w_RS_S_x [rad s^-1]",
        "w_RS_S_y [rad s^-1]",
        "w_RS_S_z [rad s^-1]",
        "a_RS_S_x [m s^-2]",
        "a_RS_S_y [m s^-2]",
        "a_RS_S_z [m s^-2]",
    ]
    _, source_rows = read_csv(seq / "imu0.csv")
    assert len(rows) == FRAMES * RATE // FPS + 1 and [r[0] for r in rows] == [r[0] for r in source_rows]
    np.testing.assert_allclose(np.array(rows, dtype=float), np.array(source_rows, dtype=float), rtol=1e-11)
    assert int(rows[10][0]) == 50_000_000 and abs(float(rows[0][6]) - 9.81) < 0.5  # ns, and m/s^2 with gravity up

    imu_sensor = yaml.safe_load((mav0 / "imu0" / "sensor.yaml").read_text())
    kalibr = yaml.safe_load((seq / "imu.yaml").read_text())
    assert imu_sensor["sensor_type"] == "imu" and imu_sensor["rate_hz"] == RATE
    np.testing.assert_array_equal(np.array(imu_sensor["T_BS"]["data"]).reshape(4, 4), np.eye(4))
    for key in (
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "accelerometer_noise_density",
        "accelerometer_random_walk",
    ):
        assert imu_sensor[key] == pytest.approx(kalibr[key], rel=1e-12)

    header, rows = read_csv(mav0 / "state_groundtruth_estimate0" / "data.csv")
    assert header[0] == "#timestamp" and len(header) == 17
    assert header[1:8] == [f"p_RS_R_{a} [m]" for a in "xyz"] + [f"q_RS_{a} []" for a in "wxyz"]
    assert header[8:] == [f"v_RS_R_{a} [m s^-1]" for a in "xyz"] + [f"b_w_RS_S_{a} [rad s^-1]" for a in "xyz"] + [
        f"b_a_RS_S_{a} [m s^-2]" for a in "xyz"
    ]
    values = np.array(rows, dtype=float)
    _, source_rows = read_csv(seq / "groundtruth.csv")
    np.testing.assert_allclose(values, np.array(source_rows, dtype=float), rtol=1e-11)
    np.testing.assert_allclose(np.linalg.norm(values[:, 4:8], axis=1), 1.0, atol=1e-10)
    assert 0.3 < values[:, 3].min() and values[:, 3].max() < 1.0  # bobbing rig z in metres above the water


def test_colour_export_copies_the_pngs(tmp_path):
    seq, _ = fake_sequence(tmp_path / "data")
    mav0 = export_euroc(seq, tmp_path / "out", grayscale=False)
    assert (mav0 / "cam1" / "data" / "150000000.png").read_bytes() == (seq / "cam1" / "rgb" / "000003.png").read_bytes()


def test_bad_sequences_are_refused_in_one_line(tmp_path):
    seq, _ = fake_sequence(tmp_path / "data")
    (seq / "cam1" / "rgb" / "000001.png").unlink()
    with pytest.raises(AquaSimError, match="cam1/rgb") as info:
        export_euroc(seq, tmp_path / "out")
    assert "\n" not in str(info.value)
    (seq / "scene.json").write_text(json.dumps({"seed": 1}))
    with pytest.raises(AquaSimError, match="fps"):
        export_euroc(seq, tmp_path / "out")
