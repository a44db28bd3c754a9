"""Render jobs: scene file + seed -> sequences of stereo frames on disk -> manifest.json.

Resumable by construction: each file is written under a temporary name and
renamed, a frame counts as done when all its files exist, a rerun skips done
frames, and the manifest is written last.
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from aquasim import __version__
from aquasim.contract.files import write_exr, write_json, write_png, write_text
from aquasim.contract.layout import (
    CAMERAS,
    assign_splits,
    frame_files,
    sequence_id,
    timestamp_ns,
    write_manifest,
)
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.render import passes
from aquasim.render.distortion import distorted_view, lens_render_setup
from aquasim.render.image_noise import recorded_image
from aquasim.render.settings import RenderSettings, with_added_fields
from aquasim.scene.camera import StereoRig
from aquasim.scene.description import SceneDescription
from aquasim.scene.spec import load_scene, sample_scene, with_rig_overrides
from aquasim.sensors.streams import SENSOR_FILES, write_sensor_streams

JOB_FILE = "job.json"


@dataclass(frozen=True)
class RenderJob:
    """Everything that determines a job's output bytes (not where it goes)."""

    scene: str
    n_frames: int
    sequences: int
    seed: int
    preset: str
    settings: RenderSettings
    camera: str | None = None
    virtual_labels: bool = False
    rig: dict = field(default_factory=dict)  # [rig] values fixed on the command line: baseline_m, fov_deg, fps

    def __post_init__(self) -> None:
        if self.n_frames <= 0:
            raise AquaSimError(f"--n {self.n_frames}: the number of frames must be at least 1")
        if self.sequences <= 0:
            raise AquaSimError(f"--sequences {self.sequences}: must be at least 1")

    def record(self) -> dict:
        return json.loads(json.dumps(asdict(self)))


def sequence_seeds(seed: int, count: int) -> list[int]:
    """Independent, reproducible seeds for the sequences of one job."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(count)]


def _with_added_settings(record: dict) -> dict:
    """A job record (render or dataset build), with render-setting fields added since it was written at their
    defaults."""
    if isinstance(record.get("settings"), dict):
        record = {**record, "settings": with_added_fields(record["settings"])}
    config = record.get("config")
    if isinstance(config, dict) and isinstance(config.get("render_settings"), dict):
        record = {**record, "config": {**config, "render_settings": with_added_fields(config["render_settings"])}}
    return record


def prepare_output(root: Path, record: dict, overwrite: bool) -> None:
    """Make root ready: new, a resumable run of the same job, or (with overwrite) emptied of an old job."""
    job_path = root / JOB_FILE
    if root.exists() and not root.is_dir():
        raise AquaSimError(f"--out {root}: exists and is not a directory")
    if root.is_dir() and any(root.iterdir()):
        if not job_path.is_file():
            raise AquaSimError(f"--out {root}: not empty and not an aquasim output; choose a new or empty directory")
        previous = _with_added_settings(json.loads(job_path.read_text()))
        if previous != record:
            if not overwrite:
                changed = sorted(k for k in set(previous) | set(record) if previous.get(k) != record.get(k))
                raise AquaSimError(
                    f"--out {root}: holds a render made with other parameters (differs in: "
                    f"{', '.join(changed)}); pass --overwrite to replace it, or choose another --out"
                )
            for child in root.iterdir():
                shutil.rmtree(child) if child.is_dir() else child.unlink()
    try:
        root.mkdir(parents=True, exist_ok=True)
        write_json(job_path, record)
    except OSError as exc:
        raise AquaSimError(f"--out {root}: cannot write there ({exc.strerror})") from None


def render_job(job: RenderJob, root: Path, overwrite: bool = False, command: str = "") -> Path:
    """Render every sequence of the job into root and return the manifest's path."""
    spec = with_rig_overrides(load_scene(job.scene), job.rig)
    device = _select_device(job.settings.device)  # before anything is written: --device gpu may fail
    prepare_output(root, job.record(), overwrite)
    if job.settings.device != "cpu":
        fallback = " (no GPU visible to Blender)" if device == "CPU" else ""
        print(f"aquasim: Cycles renders on {device}{fallback}", file=sys.stderr)
    progress = Progress(total=job.sequences * job.n_frames, label="frames")
    splits = assign_splits(job.sequences, job.seed)
    entries = []
    for index, seed in enumerate(sequence_seeds(job.seed, job.sequences)):
        desc = sample_scene(spec, seed, job.n_frames, job.settings.width, job.settings.height, job.camera)
        entries.append(
            render_sequence(
                desc,
                job.settings,
                root,
                sequence_id(job.scene, index),
                splits[index],
                progress,
                virtual_labels=job.virtual_labels,
            )
        )
    return write_manifest(root, entries, command=command, blender=_blender_version(), aquasim=__version__)


def _select_device(kind: str) -> str:
    from aquasim.render.blender import select_device

    return select_device(kind)


def _blender_version() -> str:
    from aquasim.render.blender import blender_version

    return blender_version()


def calibration_yaml(rig: StereoRig, T_cam0_imu: np.ndarray) -> str:
    """Kalibr camchain text for the rig (floats as floats, each camera's radtan coefficients)."""
    K = rig.intrinsics.K
    T_cam1_imu = rig.T_cam1_cam0 @ T_cam0_imu

    def camera(T_cam_imu, topic, distortion):
        return {
            "camera_model": "pinhole",
            "intrinsics": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])],
            "distortion_model": "radtan",
            "distortion_coeffs": [float(v) for v in distortion],
            "resolution": [rig.intrinsics.width, rig.intrinsics.height],
            "T_cam_imu": [[float(v) for v in row] for row in T_cam_imu],
            "rostopic": topic,
        }

    chain = {
        "cam0": camera(T_cam0_imu, "/cam0/image_raw", rig.distortion[0]),
        "cam1": camera(T_cam1_imu, "/cam1/image_raw", rig.distortion[1]),
    }
    chain["cam1"]["T_cn_cnm1"] = [[float(v) for v in row] for row in rig.T_cam1_cam0]
    return yaml.safe_dump(chain, default_flow_style=None, sort_keys=False)


def frame_done(root: Path, files: dict) -> bool:
    return all((root / rel).is_file() for cam in CAMERAS for rel in files[cam].values() if rel is not None)


def _stereo_rig(desc: SceneDescription) -> StereoRig:
    return StereoRig(
        desc.intrinsics,
        baseline_m=float(np.linalg.norm(desc.cam_poses[1, 0, :3, 3] - desc.cam_poses[0, 0, :3, 3])),
        distortion=desc.distortion,
    )


def render_sequence(
    desc: SceneDescription,
    settings: RenderSettings,
    root: Path,
    seq_id: str,
    split: str,
    progress: Progress | None = None,
    frames: range | None = None,
    virtual_labels: bool = False,
) -> dict:
    """Render (or finish rendering) one sequence and return its manifest entry.

    frames limits the work to a slice of the sequence, so a worker process can
    render a share and exit (aquasim.dataset.workers recycles processes that way).
    virtual_labels adds the optional layer naming the object each virtual pixel
    shows (one more one-sample render per view).
    """
    optional = optional_layers(virtual_labels)
    seq_dir = root / seq_id
    rig = _stereo_rig(desc)
    T_cam0_imu = np.asarray(desc.parameters.get("T_cam0_imu", np.eye(4)))
    wanted = range(desc.n_frames) if frames is None else frames
    todo = [i for i in wanted if not frame_done(root, frame_files(seq_id, i, optional))]
    if todo:
        from aquasim.render.blender import auto_expose, blender_version, build_scene, render_stereo

        for stale in seq_dir.rglob(".*.tmp*"):  # a killed run's half-written files, never under final names
            stale.unlink()
        pinhole_desc, pinhole_settings, lenses = lens_render_setup(desc, settings)  # lenses: None for pinholes
        built = build_scene(pinhole_desc, pinhole_settings)
        as_built = replace(
            desc,
            objects=tuple(replace(o, poses=built.object_poses[o.instance_id]) for o in desc.objects),
            cam_poses=built.cam_poses,  # a hull rig's, riding the waves as built
            trajectory=built.trajectory,
        )
        summary = as_built.summary() | {
            "aquasim": __version__,
            "blender": blender_version(),
            "render_settings": asdict(settings),
        }
        if desc.noise.auto_exposure_limit_ev > 0:  # metered on frame 0 by every worker alike: Cycles is seeded
            luminance = auto_expose(built, desc.noise.auto_exposure_limit_ev, desc.seed, seq_dir / "blender.log")
            summary["auto_exposure"] = {"metered_luminance": luminance, "exposure_ev": built.exposure_ev}
        write_json(seq_dir / "scene.json", summary)
        write_text(seq_dir / "calib.yaml", calibration_yaml(rig, T_cam0_imu))
        _write_sensor_streams(as_built, seq_dir)
        for i in wanted:
            if i not in todo:
                if progress:
                    progress.advance(skipped=True, note=f"{seq_id} ")
                continue
            files = frame_files(seq_id, i, optional)
            views = render_stereo(
                built, i, seed=desc.seed, log_path=seq_dir / "blender.log", virtual_source=virtual_labels
            )
            for c, (cam, out) in enumerate(zip(CAMERAS, views)):
                out["flow"] = passes.camera_flow(
                    out.pop("vector"), out["depth"], pinhole_desc.intrinsics.K, *as_built.cam_poses[c, i : i + 2]
                )
                if lenses is not None:
                    out = distorted_view(out, lenses[c])
                out["rgb"] = recorded_image(out["rgb"], desc.noise, desc.seed, i, c)
                write_frame(root, files[cam], out)
            if progress:
                progress.advance(note=f"{seq_id} ")
    elif progress:
        progress.advance(len(wanted), skipped=True, note=f"{seq_id} ")
    return sequence_entry(desc, seq_id, split, optional)


def optional_layers(virtual_labels: bool) -> tuple[str, ...]:
    return ("virtual_labels",) if virtual_labels else ()


def sequence_entry(desc: SceneDescription, seq_id: str, split: str, optional: tuple[str, ...] = ()) -> dict:
    """The manifest entry of a sequence: a pure function of its description, so a planner can write it."""
    rig = _stereo_rig(desc)
    files = {"scene": f"{seq_id}/scene.json", "calib": f"{seq_id}/calib.yaml"}
    if desc.trajectory is not None and desc.imu is not None:
        files |= {key: f"{seq_id}/{name}" for key, name in SENSOR_FILES.items()}
    return {
        "id": seq_id,
        "scene": desc.name,
        "split": split,
        "seed": desc.seed,
        "fps": desc.fps,
        "resolution": [desc.intrinsics.width, desc.intrinsics.height],
        "calibration": rig.calibration(),
        "files": files,
        "frames": [
            {"index": i, "timestamp_ns": timestamp_ns(i, desc.fps), **frame_files(seq_id, i, optional)}
            for i in range(desc.n_frames)
        ],
    }


def _write_sensor_streams(desc: SceneDescription, seq_dir: Path) -> None:
    """IMU and ground-truth streams along the same trajectory the cameras follow, when the scene has one."""
    if desc.trajectory is None or desc.imu is None:
        return
    rng = np.random.default_rng(np.random.SeedSequence([desc.seed, 1]))  # its own stream: images don't shift it
    write_sensor_streams(seq_dir, desc.trajectory, desc.imu, desc.n_frames, desc.fps, rng)


def write_frame(root: Path, files: dict[str, str], rendered: dict[str, np.ndarray]) -> None:
    """One camera's files of one frame; rgb last, so a frame with an rgb is a frame with everything.

    rendered is render_view's arrays with 'flow' (passes.camera_flow) in place of 'vector', or distorted_view's.
    """
    labels = passes.labels_from_object_index(rendered["object_index"])
    write_png(root / files["labels"], labels)
    write_png(root / files["mask"], passes.virtual_mask(labels))
    write_exr(root / files["depth"], {"Z": passes.planar_depth(rendered["depth"])})
    flow = rendered["flow"]
    write_exr(root / files["flow"], {"u": flow[..., 0], "v": flow[..., 1]})
    if files.get("virtual_labels") is not None:
        write_png(root / files["virtual_labels"], passes.virtual_labels(rendered["virtual_source"], labels))
    write_png(root / files["rgb"], rendered["rgb"])
