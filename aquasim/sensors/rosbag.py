"""Export one AquaSim sequence as a ROS 2 bag (MCAP storage) for VIO and SLAM stacks, with no ROS install.

Topics and frame ids follow Kalibr's and the EuRoC bags' names, which OpenVINS,
VINS-Fusion and ORB-SLAM3's ROS 2 wrappers are configured with:

    /cam0/image_raw, /cam1/image_raw   sensor_msgs/Image (rgb8)       frame_id cam0, cam1
    /cam0/camera_info, /cam1/...       sensor_msgs/CameraInfo         frame_id cam0, cam1
    /imu0                              sensor_msgs/Imu (noisy)        frame_id imu0
    /groundtruth/pose                  geometry_msgs/PoseStamped      frame_id world (the pose of imu0)
    /cam0/mask (optional)              sensor_msgs/Image (mono8)      frame_id cam0

Every header stamp, and every message's bag time, is the dataset's nanosecond timestamp.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from aquasim.contract.files import read_png
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.sensors.euroc import CAMERAS, calibrated_camera, read_sequence
from aquasim.sensors.streams import (
    NS_PER_S,
)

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
    fx, fy, cx, cy = (float(v) for v in cam["intrinsics"])
    tx = 0.0
    if name != "cam0":
        T_cam1_cam0 = np.asarray(cam.get("T_cn_cnm1", np.eye(4)), dtype=float)
        if not (np.allclose(T_cam1_cam0[:3, :3], np.eye(3), atol=1e-9) and np.allclose(T_cam1_cam0[1:3, 3], 0.0)):
            raise AquaSimError(
                f"{path}: {name}.T_cn_cnm1 is not a rectified stereo pair; allowed: a pure shift along cam0's x axis"
            )
        tx = fx * float(T_cam1_cam0[0, 3])
    coefficients = [float(v) for v in cam.get("distortion_coeffs", [])]
    if cam["distortion_model"] != "radtan" or len(coefficients) > 4:
        raise AquaSimError(
            f"{path}: {name}.distortion_model {cam['distortion_model']!r}: allowed: radtan "
            "(k1, k2, p1, p2; ROS's plumb_bob)"
        )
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
    sequence = read_sequence(sequence_dir)
    imu, truth, noise, frames = sequence.imu, sequence.truth, sequence.imu_noise, sequence.frames
    masks = [sequence_dir / "cam0" / "mask" / p.name for p in frames["cam0"]] if mask else []
    for path in masks:
        if not path.is_file():
            raise AquaSimError(f"{path} is missing; --mask needs the sequence's cam0/mask PNGs")
    matrices = {name: camera_info_matrices(sequence.calib, name, sequence.calib_path) for name in CAMERAS}
    timestamps = sequence.timestamps_ns
    rate = float(noise["update_rate"])
    gyro_variance = float(noise["gyroscope_noise_density"]) ** 2 * rate  # the discrete samples' white noise
    accel_variance = float(noise["accelerometer_noise_density"]) ** 2 * rate

    staging = out.with_name(f".{out.name}.tmp{os.getpid()}")  # the bag inside keeps out's name, as do its files
    shutil.rmtree(staging, ignore_errors=True)  # a killed run's leftovers
    staging.mkdir()
    tmp = staging / out.name
    messages = _BagMessages()
    progress = Progress(total=len(timestamps), label="frames")
    try:
        with Writer(tmp, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:

            def connection(topic, msgtype):
                return writer.add_connection(topic, msgtype, typestore=messages.typestore)

            def write(conn, stamp_ns, message):
                writer.write(conn, int(stamp_ns), messages.typestore.serialize_cdr(message, conn.msgtype))

            images = {name: connection(f"/{name}/image_raw", "sensor_msgs/msg/Image") for name in CAMERAS}
            infos = {name: connection(f"/{name}/camera_info", "sensor_msgs/msg/CameraInfo") for name in CAMERAS}
            mask_topic = connection("/cam0/mask", "sensor_msgs/msg/Image") if mask else None
            imu_topic = connection("/imu0", "sensor_msgs/msg/Imu")
            pose_topic = connection("/groundtruth/pose", "geometry_msgs/msg/PoseStamped")
            # In time order (at one stamp: IMU, ground truth, then the images), as a player replays them.
            events = sorted(
                [(int(t), 0, k) for k, t in enumerate(imu.timestamps_ns)]
                + [(int(t), 1, k) for k, t in enumerate(truth.timestamps_ns)]
                + [(int(t), 2, i) for i, t in enumerate(timestamps)]
            )
            for t, kind, k in events:
                if kind == 0:
                    write(imu_topic, t, messages.imu(t, imu.gyro[k], imu.accel[k], gyro_variance, accel_variance))
                elif kind == 1:
                    write(pose_topic, t, messages.pose(t, truth.position[k], truth.quaternion[k]))
                else:
                    for name in CAMERAS:
                        pixels = read_png(frames[name][k])
                        height, width = pixels.shape[:2]
                        write(images[name], t, messages.image(t, name, pixels))
                        write(infos[name], t, messages.camera_info(t, name, width, height, matrices[name]))
                    if mask_topic is not None:
                        write(mask_topic, t, messages.image(t, "cam0", read_png(masks[k])))
                    progress.advance(note="rosbag ")
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise AquaSimError(f"OUT {out}: could not write the bag ({exc.strerror})") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _replace_directory(tmp, out)
    staging.rmdir()
    return out


def _replace_directory(new: Path, out: Path) -> None:
    """Rename new to out; an old bag there is moved aside first and removed after, so out is never half a bag."""
    old = out.with_name(f".{out.name}.old{os.getpid()}")
    if out.exists():
        os.replace(out, old)
    os.replace(new, out)
    shutil.rmtree(old, ignore_errors=True)
