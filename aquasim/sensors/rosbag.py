"""Export one AquaSim sequence as a ROS 2 bag (MCAP storage) for VIO and SLAM stacks, with no ROS install.

Topics and frame ids follow Kalibr's and the EuRoC bags' names, which OpenVINS,
VINS-Fusion and ORB-SLAM3's ROS 2 wrappers are configured with:

    /cam0/image_raw, /cam1/image_raw   sensor_msgs/Image (rgb8)       frame_id cam0, cam1
    /cam0/camera_info, /cam1/...       sensor_msgs/CameraInfo         frame_id cam0, cam1
    /imu0                              sensor_msgs/Imu (noisy)        frame_id imu0
    /groundtruth/pose                  geometry_msgs/PoseStamped      frame_id world (the pose of imu0)
    /cam0/mask (optional)              sensor_msgs/Image (mono8)      frame_id cam0

Every header stamp, and every message's bag time, is the dataset's nanosecond timestamp.

The sequence is read from the dataset's manifest (docs/dataset.md#levels), whatever tool wrote it: the frames and
their timestamps (the timing level), cam1 where the sequence is stereo, CameraInfo from calib.yaml or else the
manifest's calibration (none without one), the IMU and ground truth topics where the sequence has those files.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from aquasim.contract.files import read_png
from aquasim.contract.layout import manifest_schema_problems, read_manifest
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.sensors.euroc import CAMERAS, calibrated_camera
from aquasim.sensors.streams import NS_PER_S, GroundTruth, ImuSamples, read_groundtruth_csv, read_imu_csv, read_imu_yaml

WORLD_FRAME = "world"
IMU_FRAME = "imu0"
#: rosbag2 metadata version 8 (written by ROS 2 Jazzy's rosbag2); message definitions of ROS 2 Jazzy.
BAG_VERSION = 8


def camera_info_matrices(calib: dict, name: str, path: Path) -> dict[str, list[float]]:
    """K, D, R and P of one camera of the rectified rig, row-major, as sensor_msgs/CameraInfo holds them.

    The rig is rectified (cam1 is cam0 moved along its x axis), so R is the identity and cam1's
    P[0,3] = fx * t_x of T_cam1_cam0, i.e. -fx * baseline: ROS's stereo convention.
    """
    cam = calibrated_camera(calib, name, path)
    if cam["distortion_model"] != "radtan" or len(cam.get("distortion_coeffs", [])) > 4:
        raise AquaSimError(
            f"{path}: {name}.distortion_model {cam['distortion_model']!r}: allowed: radtan "
            "(k1, k2, p1, p2; ROS's plumb_bob)"
        )
    fx, fy, cx, cy = (float(v) for v in cam["intrinsics"])
    K = [[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
    T_cam1_cam0 = None if name == "cam0" else cam.get("T_cn_cnm1", np.eye(4))
    return _camera_info(K, cam.get("distortion_coeffs", []), T_cam1_cam0, f"{path}: {name}.T_cn_cnm1")


def manifest_camera_info(calibration: dict, name: str, where: str) -> dict[str, list[float]]:
    """camera_info_matrices of one camera from the manifest's calibration (K0, K1, T_cam1_cam0, D0, D1)."""
    number = CAMERAS.index(name)
    T_cam1_cam0 = None if name == "cam0" else calibration["T_cam1_cam0"]
    return _camera_info(
        calibration[f"K{number}"], calibration.get(f"D{number}", []), T_cam1_cam0, f"{where} T_cam1_cam0"
    )


def _camera_info(K, coefficients, T_cam1_cam0, where: str) -> dict[str, list[float]]:
    """K, D, R, P of a camera with intrinsics K and radtan coefficients; T_cam1_cam0 for the right camera."""
    K = np.asarray(K, dtype=float)
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    tx = 0.0
    if T_cam1_cam0 is not None:
        T_cam1_cam0 = np.asarray(T_cam1_cam0, dtype=float)
        if not (np.allclose(T_cam1_cam0[:3, :3], np.eye(3), atol=1e-9) and np.allclose(T_cam1_cam0[1:3, 3], 0.0)):
            raise AquaSimError(f"{where} is not a rectified stereo pair; allowed: a pure shift along cam0's x axis")
        tx = fx * float(T_cam1_cam0[0, 3])
    coefficients = [float(v) for v in coefficients]
    distortion = coefficients + [0.0] * (5 - len(coefficients))  # plumb_bob: k1, k2, p1, p2, k3
    return {
        "k": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "d": distortion,
        "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "p": [fx, 0.0, cx, tx, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not overwrite:
        raise AquaSimError(f"OUT {out}: exists; pass --overwrite to replace it")
    if out.exists() and not (out.is_dir() and (out / "metadata.yaml").is_file()):
        raise AquaSimError(f"OUT {out}: exists and is not a ROS 2 bag; choose another OUT")
    if not out.parent.is_dir():
        raise AquaSimError(f"OUT {out}: folder {out.parent} does not exist")
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise AquaSimError(f"OUT {out}: folder {out.parent} is not writable")


class _BagMessages:
    """The typestore's message classes, built into messages stamped in nanoseconds."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.types = self.typestore.types

    def header(self, stamp_ns: int, frame_id: str):
        stamp = self.types["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns // NS_PER_S), nanosec=int(stamp_ns % NS_PER_S)
        )
        return self.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def image(self, stamp_ns: int, frame_id: str, pixels: np.ndarray):
        encoding = {3: "rgb8", 2: "mono8"}[pixels.ndim] if pixels.dtype == np.uint8 else None
        if encoding is None:
            raise AquaSimError(f"{frame_id} image of {pixels.dtype}: allowed: 8-bit RGB or gray PNGs")
        height, width = pixels.shape[:2]
        return self.types["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=int(pixels.strides[0]),
            data=np.ascontiguousarray(pixels).reshape(-1),
        )

    def camera_info(self, stamp_ns: int, frame_id: str, width: int, height: int, matrices: dict):
        roi = self.types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.types["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, frame_id),
            height=height,
            width=width,
            distortion_model="plumb_bob",
            d=np.asarray(matrices["d"]),
            k=np.asarray(matrices["k"]),
            r=np.asarray(matrices["r"]),
            p=np.asarray(matrices["p"]),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    def vector(self, values):
        return self.types["geometry_msgs/msg/Vector3"](x=float(values[0]), y=float(values[1]), z=float(values[2]))

    def imu(self, stamp_ns: int, gyro, accel, gyro_variance: float, accel_variance: float):
        unknown = self.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        orientation_covariance = np.zeros(9)
        orientation_covariance[0] = -1.0  # REP 145: this IMU reports no orientation
        return self.types["sensor_msgs/msg/Imu"](
            header=self.header(stamp_ns, IMU_FRAME),
            orientation=unknown,
            orientation_covariance=orientation_covariance,
            angular_velocity=self.vector(gyro),
            angular_velocity_covariance=np.diag([gyro_variance] * 3).reshape(-1),
            linear_acceleration=self.vector(accel),
            linear_acceleration_covariance=np.diag([accel_variance] * 3).reshape(-1),
        )

    def pose(self, stamp_ns: int, position, quaternion_wxyz):
        w, x, y, z = (float(v) for v in quaternion_wxyz)
        pose = self.types["geometry_msgs/msg/Pose"](
            position=self.types["geometry_msgs/msg/Point"](
                x=float(position[0]), y=float(position[1]), z=float(position[2])
            ),
            orientation=self.types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )
        return self.types["geometry_msgs/msg/PoseStamped"](header=self.header(stamp_ns, WORLD_FRAME), pose=pose)


@dataclass(frozen=True)
class BagSequence:
    """What a bag holds of one sequence of a dataset, as its manifest names it."""

    images: dict[str, list[Path]]  # camera (cam0, and cam1 where stereo) -> its rgb files in frame order
    masks: list[Path]  # cam0's masks, or [] when not asked for
    timestamps_ns: list[int]
    camera_info: dict[str, dict] | None  # camera -> camera_info_matrices; None without a calibration
    imu: ImuSamples | None = None  # with truth and imu_noise, where the sequence has imu0.csv, ... files
    truth: GroundTruth | None = None
    imu_noise: dict | None = None


def _manifest_entry(sequence_dir: Path) -> tuple[Path, dict]:
    """The dataset root at or above sequence_dir and the manifest's entry of the sequence whose frames lie in it."""
    sequence_dir = sequence_dir.resolve()
    root = next((d for d in (sequence_dir, *sequence_dir.parents) if (d / "manifest.json").is_file()), None)
    if root is None:
        raise AquaSimError(
            f"SEQUENCE {sequence_dir}: no manifest.json in it or above it; allowed: a dataset's sequence"
        )
    manifest = read_manifest(root)
    problems = manifest_schema_problems(manifest)
    if problems:
        raise AquaSimError(f"{root / 'manifest.json'}: {problems[0][1]} (`aquasim validate {root}` lists all)")
    inside = [
        entry
        for entry in manifest["sequences"]
        if all((root / frame["cam0"]["rgb"]).is_relative_to(sequence_dir) for frame in entry["frames"])
    ]
    if len(inside) != 1:
        ids = ", ".join(entry["id"] for entry in inside[:3]) + (", ..." if len(inside) > 3 else "")
        raise AquaSimError(
            f"SEQUENCE {sequence_dir}: holds the cam0 frames of {len(inside)} sequences of {root / 'manifest.json'}"
            f"{f' ({ids})' if ids else ''}; allowed: the directory of one"
        )
    return root, inside[0]


def bag_sequence(sequence_dir: Path, mask: bool = False) -> BagSequence:
    """The sequence in sequence_dir, read through its dataset's manifest; a layer the bag needs and the sequence
    lacks is refused in one line."""
    root, entry = _manifest_entry(Path(sequence_dir))
    where = f"{root / 'manifest.json'}: sequence {entry['id']}"
    if "fps" not in entry:
        raise AquaSimError(f"{where} has no fps, which a bag's timestamps need (the timing level, docs/dataset.md)")
    frames, files = entry["frames"], {key: root / rel for key, rel in entry.get("files", {}).items() if rel}
    cameras = [cam for cam in CAMERAS if all(cam in frame for frame in frames)]
    lacking = [frame["index"] for frame in frames if not frame["cam0"].get("mask")]
    if mask and lacking:
        raise AquaSimError(f"{where}: frame {lacking[0]} has no cam0 mask, which --mask needs")
    if "calib" in files:
        calib = yaml.safe_load(files["calib"].read_text()) if files["calib"].is_file() else None
        if not isinstance(calib, dict):
            raise AquaSimError(f"{files['calib']}: missing or not a Kalibr camchain (named by {where} files.calib)")
        info = {cam: camera_info_matrices(calib, cam, files["calib"]) for cam in cameras}
    elif "calibration" in entry:
        info = {cam: manifest_camera_info(entry["calibration"], cam, where) for cam in cameras}
    else:
        info = None
    sensors = {}
    if {"imu", "groundtruth", "imu_calib"} <= files.keys():
        sensors = {
            "imu": read_imu_csv(files["imu"]),
            "truth": read_groundtruth_csv(files["groundtruth"]),
            "imu_noise": read_imu_yaml(files["imu_calib"]),
        }
    return BagSequence(
        images={cam: [root / frame[cam]["rgb"] for frame in frames] for cam in cameras},
        masks=[root / frame["cam0"]["mask"] for frame in frames] if mask else [],
        timestamps_ns=[int(frame["timestamp_ns"]) for frame in frames],
        camera_info=info,
        **sensors,
    )


def export_rosbag(sequence_dir: Path, out: Path, mask: bool = False, overwrite: bool = False) -> Path:
    """Write sequence_dir as the ROS 2 bag out (a directory: metadata.yaml + one .mcap) and return its path.

    The bag is written under a temporary name beside out and renamed when complete.
    """
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
    except ImportError:
        raise AquaSimError("aquasim export rosbag needs rosbags: pip install -e '.[tools]' (or make install)") from None

    sequence_dir, out = Path(sequence_dir), Path(out)
    if not sequence_dir.is_dir():
        raise AquaSimError(f"SEQUENCE {sequence_dir}: no such directory; allowed: e.g. DATASET/harbor/seq_0000")
    _check_out(out, overwrite)
    sequence = bag_sequence(sequence_dir, mask)
    for path in sequence.masks:
        if not path.is_file():
            raise AquaSimError(f"{path} is missing; --mask needs the sequence's cam0 masks")
    staging = out.with_name(f".{out.name}.tmp{os.getpid()}")  # the bag inside keeps out's name, as do its files
    shutil.rmtree(staging, ignore_errors=True)  # a killed run's leftovers
    staging.mkdir()
    tmp = staging / out.name
    try:
        with Writer(tmp, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:
            _write_bag(writer, sequence, _BagMessages())
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise AquaSimError(f"OUT {out}: could not write the bag ({exc.strerror})") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _replace_directory(tmp, out)
    staging.rmdir()
    return out


def _write_bag(writer, sequence: BagSequence, messages: _BagMessages) -> None:
    """Every message of the sequence, in time order (at one stamp: IMU, ground truth, then the images), as a
    player replays them."""

    def connection(topic, msgtype):
        return writer.add_connection(topic, msgtype, typestore=messages.typestore)

    def write(conn, stamp_ns, message):
        writer.write(conn, int(stamp_ns), messages.typestore.serialize_cdr(message, conn.msgtype))

    images = {name: connection(f"/{name}/image_raw", "sensor_msgs/msg/Image") for name in sequence.images}
    infos = {}
    if sequence.camera_info is not None:
        infos = {name: connection(f"/{name}/camera_info", "sensor_msgs/msg/CameraInfo") for name in sequence.images}
    mask_topic = connection("/cam0/mask", "sensor_msgs/msg/Image") if sequence.masks else None
    events = [(int(t), 2, i) for i, t in enumerate(sequence.timestamps_ns)]
    imu, truth, noise = sequence.imu, sequence.truth, sequence.imu_noise
    if imu is not None:
        imu_topic = connection("/imu0", "sensor_msgs/msg/Imu")
        pose_topic = connection("/groundtruth/pose", "geometry_msgs/msg/PoseStamped")
        rate = float(noise["update_rate"])
        gyro_variance = float(noise["gyroscope_noise_density"]) ** 2 * rate  # the discrete samples' white noise
        accel_variance = float(noise["accelerometer_noise_density"]) ** 2 * rate
        events += [(int(t), 0, k) for k, t in enumerate(imu.timestamps_ns)]
        events += [(int(t), 1, k) for k, t in enumerate(truth.timestamps_ns)]
    progress = Progress(total=len(sequence.timestamps_ns), label="frames")
    for t, kind, k in sorted(events):
        if kind == 0:
            write(imu_topic, t, messages.imu(t, imu.gyro[k], imu.accel[k], gyro_variance, accel_variance))
        elif kind == 1:
            write(pose_topic, t, messages.pose(t, truth.position[k], truth.quaternion[k]))
        else:
            for name, files in sequence.images.items():
                pixels = read_png(files[k])
                height, width = pixels.shape[:2]
                write(images[name], t, messages.image(t, name, pixels))
                if infos:
                    write(infos[name], t, messages.camera_info(t, name, width, height, sequence.camera_info[name]))
            if mask_topic is not None:
                write(mask_topic, t, messages.image(t, "cam0", read_png(sequence.masks[k])))
            progress.advance(note="rosbag ")


def _replace_directory(new: Path, out: Path) -> None:
    """Rename new to out; an old bag there is moved aside first and removed after, so out is never half a bag."""
    old = out.with_name(f".{out.name}.old{os.getpid()}")
    if out.exists():
        os.replace(out, old)
    os.replace(new, out)
    shutil.rmtree(old, ignore_errors=True)
