"""Export one AquaSim sequence in the EuRoC ASL layout read by OpenVINS, VINS-Fusion, ORB-SLAM3 and Kalibr.

    OUT/mav0/cam0/data.csv, cam0/data/<ns>.png, cam0/sensor.yaml   (and cam1 alike)
    OUT/mav0/imu0/data.csv, imu0/sensor.yaml
    OUT/mav0/state_groundtruth_estimate0/data.csv

The body frame B of EuRoC is the IMU, so each camera's T_BS is T_imu_cam, the inverse of
Kalibr's T_cam_imu, and the IMU's T_BS is the identity.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from aquasim.contract.files import write_bytes
from aquasim.errors import AquaSimError
from aquasim.sensors.rotations import invert_transform
from aquasim.sensors.streams import (
    SENSOR_FILES,
    GroundTruth,
    ImuSamples,
    frame_timestamps_ns,
    read_groundtruth_csv,
    read_imu_csv,
    read_imu_yaml,
    write_groundtruth_csv,
    write_imu_csv,
)

CAMERAS = ("cam0", "cam1")
DISTORTION_NAMES = {"radtan": "radial-tangential", "equidistant": "equidistant"}


def _read_yaml(path: Path) -> dict:
    if not path.is_file():
        raise AquaSimError(f"{path} is missing; allowed: a sequence directory written by aquasim")
    return yaml.safe_load(path.read_text())


def calibrated_camera(calib: dict, name: str, path: Path) -> dict:
    """One camera's Kalibr entry of calib.yaml, checked."""
    cam = calib.get(name)
    if not isinstance(cam, dict):
        raise AquaSimError(f"{path}: {name}={cam!r} is invalid; allowed: a Kalibr camchain entry")
    checks = {
        "camera_model": cam.get("camera_model") == "pinhole",
        "intrinsics": len(cam.get("intrinsics", [])) == 4,
        "resolution": len(cam.get("resolution", [])) == 2,
        "distortion_model": cam.get("distortion_model") in DISTORTION_NAMES,
        "T_cam_imu": np.shape(cam.get("T_cam_imu")) == (4, 4),
    }
    for key, ok in checks.items():
        if not ok:
            raise AquaSimError(
                f"{path}: {name}.{key}={cam.get(key)!r} is invalid; allowed: "
                "pinhole, [fx, fy, cx, cy], [W, H], radtan or equidistant, a 4x4 T_cam_imu"
            )
    return cam


def _frames(sequence_dir: Path, name: str) -> list[Path]:
    frames = sorted((sequence_dir / name / "rgb").glob("*.png"))
    indices = [int(p.stem) if p.stem.isdigit() else -1 for p in frames]
    if not frames or indices != list(range(len(frames))):
        raise AquaSimError(
            f"{sequence_dir / name / 'rgb'} frames {[p.name for p in frames[:3]]}... are invalid; "
            "allowed: 000000.png, 000001.png, ... without gaps"
        )
    return frames


@dataclass(frozen=True)
class RecordedSequence:
    """What the exporters read from a sequence directory aquasim wrote, checked: one reader for every format."""

    fps: float
    calib: dict
    calib_path: Path
    imu: ImuSamples
    truth: GroundTruth
    imu_noise: dict
    frames: dict[str, list[Path]]  # camera -> its rgb PNGs in frame order
    timestamps_ns: np.ndarray  # of the frames


def read_sequence(sequence_dir: Path) -> RecordedSequence:
    sequence_dir = Path(sequence_dir)
    if not sequence_dir.is_dir():
        raise AquaSimError(f"SEQUENCE {sequence_dir}: no such directory; allowed: e.g. DATASET/harbor/seq_0000")
    scene_path = sequence_dir / "scene.json"
    scene = json.loads(scene_path.read_text()) if scene_path.is_file() else None
    if not isinstance(scene, dict) or "fps" not in scene:
        raise AquaSimError(f"{scene_path} fps is missing; allowed: a sequence directory written by aquasim")
    calib_path = sequence_dir / "calib.yaml"
    frames = {name: _frames(sequence_dir, name) for name in CAMERAS}
    if len(frames["cam0"]) != len(frames["cam1"]):
        raise AquaSimError(
            f"{sequence_dir}: cam1 has {len(frames['cam1'])} frames; allowed: as many as cam0 ({len(frames['cam0'])})"
        )
    return RecordedSequence(
        fps=scene["fps"],
        calib=_read_yaml(calib_path),
        calib_path=calib_path,
        imu=read_imu_csv(sequence_dir / SENSOR_FILES["imu"]),
        truth=read_groundtruth_csv(sequence_dir / SENSOR_FILES["groundtruth"]),
        imu_noise=read_imu_yaml(sequence_dir / SENSOR_FILES["imu_calib"]),
        frames=frames,
        timestamps_ns=frame_timestamps_ns(len(frames["cam0"]), scene["fps"]),
    )


def _sensor_yaml(sensor_type: str, comment: str, T_BS: np.ndarray, fields: dict) -> bytes:
    head = {
        "sensor_type": sensor_type,
        "comment": comment,
        "T_BS": {"cols": 4, "rows": 4, "data": [float(v) + 0.0 for v in np.asarray(T_BS).reshape(-1)]},
    }
    return yaml.safe_dump(head | fields, sort_keys=False, default_flow_style=None).encode()


def _image_bytes(path: Path, grayscale: bool) -> bytes:
    if not grayscale:
        return path.read_bytes()
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise AquaSimError(f"{path} could not be read; allowed: an 8-bit PNG")
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    if not ok:
        raise AquaSimError(f"{path} could not be encoded as a grayscale PNG; allowed: an 8-bit PNG")
    return encoded.tobytes()


def export_euroc(sequence_dir: Path, out_dir: Path, grayscale: bool = True) -> Path:
    """Write sequence_dir as OUT/mav0 in EuRoC layout and return the mav0 path.

    grayscale=True writes 8-bit mono PNGs like EuRoC's cameras; False copies the sRGB PNGs.
    """
    mav0 = Path(out_dir) / "mav0"
    sequence = read_sequence(sequence_dir)
    fps, frames, timestamps, noise = sequence.fps, sequence.frames, sequence.timestamps_ns, sequence.imu_noise

    for name in CAMERAS:
        cam = calibrated_camera(sequence.calib, name, sequence.calib_path)
        (mav0 / name / "data").mkdir(parents=True, exist_ok=True)
        for t, src in zip(timestamps, frames[name]):
            write_bytes(mav0 / name / "data" / f"{t}.png", _image_bytes(src, grayscale))
        rows = "".join(f"{t},{t}.png\n" for t in timestamps)
        write_bytes(mav0 / name / "data.csv", ("#timestamp [ns],filename\n" + rows).encode())
        T_BS = invert_transform(np.asarray(cam["T_cam_imu"], dtype=float))
        fields = {
            "rate_hz": float(fps),
            "resolution": [int(v) for v in cam["resolution"]],
            "camera_model": "pinhole",
            "intrinsics": [float(v) for v in cam["intrinsics"]],
            "distortion_model": DISTORTION_NAMES[cam["distortion_model"]],
            "distortion_coefficients": [float(v) for v in cam.get("distortion_coeffs", [])],
        }
        write_bytes(
            mav0 / name / "sensor.yaml",
            _sensor_yaml("camera", f"AquaSim {name}, simulated pinhole camera", T_BS, fields),
        )

    (mav0 / "imu0").mkdir(parents=True, exist_ok=True)
    write_imu_csv(mav0 / "imu0" / "data.csv", sequence.imu)
    imu_fields = {"rate_hz": float(noise["update_rate"])} | {
        key: float(noise[key])
        for key in (
            "gyroscope_noise_density",
            "gyroscope_random_walk",
            "accelerometer_noise_density",
            "accelerometer_random_walk",
        )
    }
    imu_yaml = _sensor_yaml("imu", "AquaSim simulated IMU", np.eye(4), imu_fields)
    write_bytes(mav0 / "imu0" / "sensor.yaml", imu_yaml)

    (mav0 / "state_groundtruth_estimate0").mkdir(parents=True, exist_ok=True)
    write_groundtruth_csv(mav0 / "state_groundtruth_estimate0" / "data.csv", sequence.truth)
    return mav0
