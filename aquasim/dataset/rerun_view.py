"""`aquasim view`: one sequence of a dataset on disk, logged to Rerun (the viewer, or a .rrd recording).

Entities (Rerun's world is the dataset's: z up, metres):

    world/trajectory                      the IMU's path (static line strip)
    world/cam0, world/cam1                T_world_cam per frame (groundtruth.csv composed with calib.yaml's
                                          T_cam_imu) and a static pinhole from calib.yaml: the moving frusta
    world/camN/rgb | mask | labels        the colour image; mask and labels as segmentation images
    world/camN/depth | flow_magnitude     planar depth (metres) and |flow| in pixels
    imu/{gyroscope,accelerometer}/{noisy,true}   imu0.csv and imu0_gt.csv, three channels each

Timelines: `frame` (frame index) and `imu_sample` (IMU sample index), each sensor's own
counter, and `time`, the dataset's nanosecond clock that both share.

Only what the manifest names is logged (docs/dataset.md#levels): a core-level dataset gives its images, masks and,
where it has a calibration, the pinholes; poses and IMU come with groundtruth.csv, calib.yaml and imu0.csv.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import yaml

from aquasim.contract.files import read_exr, read_png
from aquasim.contract.layout import CAMERAS, read_manifest
from aquasim.contract.output_file import check_output_file, temporary_sibling
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.sensors.rotations import invert_transform
from aquasim.sensors.streams import read_groundtruth_csv, read_imu_csv

APPLICATION_ID = "aquasim"
#: The mask's two values (docs/dataset.md): 0 real, 255 virtual (the camera ray first meets the water).
MASK_CLASSES = ((0, "real", (40, 40, 40)), (255, "virtual", (0, 200, 255)))


def _sequence(manifest: dict, root: Path, sequence: str | None) -> dict:
    entries = manifest["sequences"]
    if not entries:
        raise AquaSimError(f"{root / 'manifest.json'}: holds no sequence")
    if sequence is None:
        return entries[0]
    for entry in entries:
        if entry["id"] == sequence:
            return entry
    known = ", ".join(e["id"] for e in entries[:5]) + (", ..." if len(entries) > 5 else "")
    raise AquaSimError(f"--sequence {sequence!r}: not in {root}; allowed: {known}")


def _label_names(root: Path, entry: dict, manifest: dict) -> dict[int, str]:
    """Instance id -> name for the label images: the scene.json labels, else the manifest's classes."""
    scene_file = entry.get("files", {}).get("scene")
    scene_path = root / scene_file if scene_file else None
    labels = json.loads(scene_path.read_text()).get("labels") if scene_path and scene_path.is_file() else None
    names = labels if isinstance(labels, dict) else manifest.get("classes", {})
    return {int(k): str(v) for k, v in names.items()}


def _quaternion_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = q_wxyz / np.linalg.norm(q_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def camera_poses(truth, calib: dict, frame_ns: list[int]) -> dict[str, np.ndarray]:
    """(frames, 4, 4) T_world_cam (OpenCV axes) per camera, from the ground truth rows at the frame times."""
    rows = {int(t): k for k, t in enumerate(truth.timestamps_ns)}
    missing = [t for t in frame_ns if t not in rows]
    if missing:
        raise AquaSimError(f"groundtruth.csv has no row at frame time {missing[0]} ns; allowed: a row per frame")
    T_world_imu = np.stack([np.eye(4)] * len(frame_ns))
    for i, t in enumerate(frame_ns):
        T_world_imu[i, :3, :3] = _quaternion_matrix(truth.quaternion[rows[t]])
        T_world_imu[i, :3, 3] = truth.position[rows[t]]
    return {cam: T_world_imu @ invert_transform(np.asarray(calib[cam]["T_cam_imu"], dtype=float)) for cam in CAMERAS}


def _annotation_context(rr, classes: list[tuple[int, str, tuple[int, int, int] | None]]):
    """An AnnotationContext (id -> label, colour) built as its Arrow array.

    rerun-sdk 0.23.1's AnnotationInfo conversion calls numpy.asarray(..., copy=), which numpy 1.x
    (bpy 5.0.1 needs it) lacks, so it drops the context with a warning; the array goes around that.
    """
    import pyarrow as pa

    batch = rr.components.AnnotationContextBatch
    items = [
        {
            "class_id": i,
            "class_description": {
                "info": {
                    "id": i,
                    "label": label,
                    "color": None if colour is None else (int.from_bytes(bytes(colour), "big") << 8) | 0xFF,
                },
                "keypoint_annotations": [],
                "keypoint_connections": [],
            },
        }
        for i, label, colour in classes
    ]
    return rr.AnnotationContext.from_fields(context=pa.array([items], type=batch._ARROW_DATATYPE))


def _log_static(rec, rr, entry: dict, names: dict[int, str], truth) -> None:
    """The world's axes and classes, the trajectory, and a pinhole per camera from the manifest's calibration."""
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world", _annotation_context(rr, [(i, name, None) for i, name in names.items()]), static=True)
    if truth is not None:
        rec.log("world/trajectory", rr.LineStrips3D([truth.position]), static=True)
    calibration = entry.get("calibration")
    for number, cam in enumerate(_cameras(entry)):
        if calibration is not None:
            rec.log(
                f"world/{cam}",
                rr.Pinhole(
                    image_from_camera=calibration[f"K{number}"],
                    resolution=entry["resolution"],
                    camera_xyz=rr.ViewCoordinates.RDF,
                ),
                static=True,
            )
        rec.log(f"world/{cam}/mask", _annotation_context(rr, list(MASK_CLASSES)), static=True)


def _cameras(entry: dict) -> tuple[str, ...]:
    """cam0, and cam1 where the sequence is stereo (every frame has it)."""
    return tuple(cam for cam in CAMERAS if all(cam in frame for frame in entry["frames"]))


def _log_imu(rec, rr, root: Path, entry: dict) -> None:
    for key, kind in (("imu", "noisy"), ("imu_gt", "true")):
        samples = read_imu_csv(root / entry["files"][key])
        indexes = [
            rr.TimeColumn("time", duration=samples.timestamps_ns.astype("timedelta64[ns]")),
            rr.TimeColumn("imu_sample", sequence=np.arange(len(samples.timestamps_ns))),
        ]
        for channel, values, unit in (("gyroscope", samples.gyro, "rad/s"), ("accelerometer", samples.accel, "m/s²")):
            path = f"imu/{channel}/{kind}"
            rec.log(path, rr.SeriesLines(names=[f"{axis} [{unit}]" for axis in "xyz"]), static=True)
            rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=values))


def _log_frames(rec, rr, root: Path, entry: dict, poses: dict | None) -> None:
    progress = Progress(total=len(entry["frames"]), label="frames")
    for frame in entry["frames"]:
        i = frame["index"]
        rec.set_time("frame", sequence=i)
        if "timestamp_ns" in frame:  # the timing level
            rec.set_time("time", duration=np.timedelta64(int(frame["timestamp_ns"]), "ns"))
        for cam in _cameras(entry):
            files = {layer: root / rel for layer, rel in frame[cam].items() if rel is not None}
            if poses is not None:
                pose = poses[cam][i]
                rec.log(f"world/{cam}", rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
            rec.log(f"world/{cam}/rgb", rr.Image(read_png(files["rgb"])))
            for layer in ("mask", "labels"):
                if layer in files:
                    rec.log(f"world/{cam}/{layer}", rr.SegmentationImage(read_png(files[layer])))
            if "depth" in files:
                depth = read_exr(files["depth"])["Z"]
                rec.log(f"world/{cam}/depth", rr.DepthImage(np.where(np.isfinite(depth), depth, 0.0), meter=1.0))
            if "flow" in files:
                flow = read_exr(files["flow"])
                rec.log(f"world/{cam}/flow_magnitude", rr.Image(np.hypot(flow["u"], flow["v"]).astype(np.float32)))
        progress.advance(note=f"{entry['id']} ")


def _trajectory(root: Path, entry: dict) -> tuple:
    """(ground truth, T_world_cam per camera) where the sequence has groundtruth.csv, calib.yaml and timestamps;
    else (None, None): the cameras are then drawn without poses."""
    files = entry.get("files", {})
    if not (files.get("groundtruth") and files.get("calib") and all("timestamp_ns" in f for f in entry["frames"])):
        return None, None
    calib_path = root / files["calib"]
    if not calib_path.is_file():
        raise AquaSimError(f"{calib_path} is missing (named by the manifest's files.calib of {entry['id']})")
    truth = read_groundtruth_csv(root / files["groundtruth"])
    return truth, camera_poses(
        truth, yaml.safe_load(calib_path.read_text()), [f["timestamp_ns"] for f in entry["frames"]]
    )


def view_sequence(
    dataset: Path, sequence: str | None = None, out: Path | None = None, overwrite: bool = False
) -> Path | None:
    """Log one sequence to a new Rerun viewer, or (with out) to the recording file out; return out."""
    try:
        import rerun as rr
    except ImportError:
        raise AquaSimError("aquasim view needs rerun-sdk: pip install -e '.[tools]' (or make install)") from None

    dataset = Path(dataset)
    if out is not None:
        out = check_output_file(out, ".rrd", overwrite)
    manifest = read_manifest(dataset)
    entry = _sequence(manifest, dataset, sequence)
    truth, poses = _trajectory(dataset, entry)
    files = entry.get("files", {})

    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{dataset.resolve()}:{entry['id']}")
    tmp = None
    if out is None:
        try:
            rec.spawn()
        except RuntimeError as exc:  # no viewer binary, or it could not start
            reason = str(exc).strip().splitlines()[0].rstrip(".") if str(exc).strip() else type(exc).__name__
            raise AquaSimError(
                f"the Rerun viewer cannot start here ({reason}; it comes with rerun-sdk as `rerun`, "
                "which must be on PATH); or pass --out FILE.rrd and open that with `rerun FILE.rrd`"
            ) from None
    else:
        tmp = temporary_sibling(out)
        rec.save(tmp)
    try:
        _log_static(rec, rr, entry, _label_names(dataset, entry, manifest), truth)
        if files.get("imu") and files.get("imu_gt"):
            _log_imu(rec, rr, dataset, entry)
        _log_frames(rec, rr, dataset, entry, poses)
        rec.flush(blocking=True)
        rec.disconnect()
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise
    if tmp is None:
        return None
    os.replace(tmp, out)
    return out
