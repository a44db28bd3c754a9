"""`aquasim validate DATASET`: check a dataset against DATA_CONTRACT.md, file by file, and list every problem.

Built on dataset.read_manifest, which already refuses unknown formats and
versions and paths that leave the root; everything past that is checked here
and collected, not raised, so one run names every broken file.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from aquasim.contract.files import read_exr_stored, read_png
from aquasim.contract.layout import CAMERAS, LAYERS, SPLITS, read_manifest
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.scene.description import INTERFACE_ID

SEQUENCE_KEYS = ("id", "scene", "split", "seed", "fps", "resolution", "calibration", "files", "frames")
REQUIRED_FILES = ("scene", "calib")
CSV_COLUMNS = {"imu": 7, "imu_gt": 7, "groundtruth": 17}  # EuRoC imu0 and state_groundtruth_estimate0
IMU_YAML_KEYS = ("accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
                 "gyroscope_random_walk", "update_rate")
EXR_CHANNELS = {"depth": ("Z",), "flow": ("u", "v")}


@dataclass(frozen=True)
class Problem:
    path: Path
    message: str

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


@dataclass
class ValidationReport:
    root: Path
    problems: list[Problem] = field(default_factory=list)
    sequences: int = 0
    frames: int = 0
    files: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems


def validate_dataset(root: Path, stream=None) -> ValidationReport:
    """Every problem of the dataset at root; with stream, a progress line over its frames."""
    root = Path(root)
    if not root.is_dir():
        raise AquaSimError(f"{root}: not a directory (expected a dataset root holding manifest.json)")
    report = ValidationReport(root)
    manifest_path = root / "manifest.json"
    try:
        manifest = read_manifest(root)
    except AquaSimError as exc:
        report.problems.append(Problem(manifest_path, str(exc).removeprefix(f"{manifest_path}: ")))
        return report
    if manifest.get("classes") != {"0": "real", "1": "virtual"}:
        report.problems.append(Problem(manifest_path, f"classes is {manifest.get('classes')!r}, "
                                                      f"not {{'0': 'real', '1': 'virtual'}}"))
    sequences = manifest["sequences"]
    if not isinstance(sequences, list):
        report.problems.append(Problem(manifest_path, "sequences is not a list"))
        return report
    progress = Progress(total=sum(len(s.get("frames", [])) for s in sequences), label="frames",
                        stream=stream) if stream else None
    checker = _Checker(root, report)
    for position, seq in enumerate(sequences):
        try:
            checker.sequence(seq, progress)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            where = seq.get("id", f"sequences[{position}]") if isinstance(seq, dict) else f"sequences[{position}]"
            report.problems.append(Problem(manifest_path, f"{where}: malformed entry ({type(exc).__name__} {exc})"))
    return report


class _Checker:
    """Checks of one dataset; remembers which file each sequence and frame named, to catch one named twice."""

    def __init__(self, root: Path, report: ValidationReport):
        self.root, self.report = root, report
        self.resolved_root = root.resolve()
        self.manifest = root / "manifest.json"
        self.owner: dict[str, str] = {}
        self.ids: set[str] = set()

    def problem(self, path: Path, message: str) -> None:
        self.report.problems.append(Problem(path, message))

    def sequence(self, seq: dict, progress: Progress | None) -> None:
        missing = [k for k in SEQUENCE_KEYS if k not in seq]
        seq_id = seq.get("id", "?")
        if missing:
            self.problem(self.manifest, f"sequence {seq_id}: missing {', '.join(missing)}")
            return
        self.report.sequences += 1
        if seq_id in self.ids:
            self.problem(self.manifest, f"sequence {seq_id} is listed twice (a sequence belongs to one split)")
        self.ids.add(seq_id)
        if not str(seq_id).startswith(f"{seq['scene']}/"):
            self.problem(self.manifest, f"sequence {seq_id}: id does not start with its scene {seq['scene']!r}/")
        if seq["split"] not in SPLITS:
            self.problem(self.manifest, f"sequence {seq_id}: split {seq['split']!r} is not one of "
                                        f"{', '.join(SPLITS)}")
        resolution = seq["resolution"]
        if not (isinstance(resolution, list) and len(resolution) == 2
                and all(isinstance(v, int) and v > 0 for v in resolution)):
            self.problem(self.manifest, f"sequence {seq_id}: resolution {resolution!r} is not [width, height]")
            return
        shape = (resolution[1], resolution[0])
        scene = self.sequence_files(seq)
        object_ids = {o["id"] for o in scene.get("objects", [])} if scene else None
        self.frames_in_order(seq)
        for frame in seq["frames"]:
            self.report.frames += 1
            for cam in CAMERAS:
                self.view(seq_id, frame["index"], cam, frame[cam], shape, object_ids)
            if progress:
                progress.advance()

    def existing(self, rel: str, named_by: str) -> Path | None:
        """root/rel if it is a file inside the root that no one else named; else None, with the problem noted."""
        path = self.root / rel
        if rel in self.owner:
            self.problem(path, f"named by both {self.owner[rel]} and {named_by}")
            return None
        self.owner[rel] = named_by
        if not path.is_file():
            self.problem(path, f"missing (named by {named_by})")
            return None
        if self.resolved_root not in path.resolve().parents:
            self.problem(path, f"resolves to {path.resolve()}, outside the dataset root (a symlink?)")
            return None
        self.report.files += 1
        return path

    def sequence_files(self, seq: dict) -> dict | None:
        """Check the per-sequence files; returns scene.json's content when it is readable."""
        files, seq_id = seq["files"], seq["id"]
        for key in REQUIRED_FILES:
            if not files.get(key):
                self.problem(self.manifest, f"sequence {seq_id}: files.{key} is missing")
        scene = None
        for key, rel in files.items():
            if rel is None or (path := self.existing(rel, f"{seq_id} files.{key}")) is None:
                continue
            try:
                if key == "scene":
                    scene = self.scene_json(path, seq)
                elif path.suffix == ".yaml":
                    self.yaml_file(path, key, seq)
                elif key in CSV_COLUMNS:
                    self.csv_file(path, CSV_COLUMNS[key])
            except (ValueError, yaml.YAMLError, UnicodeDecodeError) as exc:
                self.problem(path, f"cannot be parsed ({str(exc).splitlines()[0]})")
        return scene

    def scene_json(self, path: Path, seq: dict) -> dict | None:
        scene = json.loads(path.read_text())
        if scene.get("seed") != seq["seed"]:
            self.problem(path, f"seed {scene.get('seed')!r} differs from the manifest's {seq['seed']!r}")
        if "n_frames" in scene and scene["n_frames"] != len(seq["frames"]):
            self.problem(path, f"n_frames {scene['n_frames']} but the manifest lists {len(seq['frames'])} frames")
        return scene

    def yaml_file(self, path: Path, key: str, seq: dict) -> None:
        content = yaml.safe_load(path.read_text())
        if key == "calib":
            for cam in CAMERAS:
                entry = (content or {}).get(cam)
                if not isinstance(entry, dict):
                    self.problem(path, f"no {cam} camera")
                elif entry.get("resolution") != seq["resolution"]:
                    self.problem(path, f"{cam} resolution {entry.get('resolution')} differs from the manifest's "
                                       f"{seq['resolution']}")
                elif not (isinstance(entry.get("intrinsics"), list) and len(entry["intrinsics"]) == 4):
                    self.problem(path, f"{cam} intrinsics are not [fx, fy, cx, cy]")
        elif key == "imu_calib":
            absent = [k for k in IMU_YAML_KEYS if k not in (content or {})]
            if absent:
                self.problem(path, f"missing {', '.join(absent)}")

    def csv_file(self, path: Path, columns: int) -> None:
        rows = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
        if rows.shape[1] != columns:
            self.problem(path, f"{rows.shape[1]} columns, expected {columns}")
        elif len(rows) and np.any(np.diff(rows[:, 0]) <= 0):
            self.problem(path, "timestamps do not increase strictly")

    def frames_in_order(self, seq: dict) -> None:
        indices = [f["index"] for f in seq["frames"]]
        if not indices:
            self.problem(self.manifest, f"sequence {seq['id']}: has no frames")
        elif indices != list(range(indices[0], indices[0] + len(indices))):
            self.problem(self.manifest, f"sequence {seq['id']}: frames are not consecutive (indices {indices[:8]}"
                                        f"{' ...' if len(indices) > 8 else ''})")
        stamps = [f["timestamp_ns"] for f in seq["frames"]]
        if not all(isinstance(t, int) for t in stamps) or any(b <= a for a, b in zip(stamps, stamps[1:])):
            self.problem(self.manifest, f"sequence {seq['id']}: timestamps are not increasing integer nanoseconds")

    def view(self, seq_id: str, index: int, cam: str, files: dict, shape: tuple[int, int],
             object_ids: set[int] | None) -> None:
        """The five layers of one camera at one frame: decode, size, dtype, values, and mask == (labels == 1)."""
        named_by = f"{seq_id} frame {index} {cam}"
        arrays = {}
        for layer in LAYERS:
            if not files.get(layer):
                self.problem(self.manifest, f"{named_by}: no {layer} file")
        for layer, rel in files.items():
            if rel is None or (path := self.existing(rel, f"{named_by} {layer}")) is None:
                continue
            check: Callable | None = _LAYER_CHECKS.get(layer)
            try:
                if check:
                    arrays[layer] = check(self, path, shape)
                elif path.suffix == ".png":
                    read_png(path)
                elif path.suffix == ".exr":
                    read_exr_stored(path)
            except AquaSimError as exc:
                self.problem(path, str(exc).removeprefix(f"{path}: "))
        mask, labels = arrays.get("mask"), arrays.get("labels")
        if mask is not None and labels is not None:
            wrong = np.count_nonzero((mask == 255) != (labels == INTERFACE_ID))
            if wrong:
                self.problem(self.root / files["mask"], f"differs from labels == {INTERFACE_ID} at {wrong} pixels "
                                                        f"(mask must be 255 exactly where labels == 1)")
        if labels is not None and object_ids is not None:
            unknown = sorted(set(np.unique(labels).tolist()) - {0, INTERFACE_ID} - object_ids)
            if unknown:
                self.problem(self.root / files["labels"], f"instance ids {unknown[:8]} are not objects of "
                                                          f"scene.json")
        sources = arrays.get("virtual_labels")
        if sources is not None and labels is not None:
            outside = np.count_nonzero(sources[labels != INTERFACE_ID])
            if outside:
                self.problem(self.root / files["virtual_labels"], f"non-zero at {outside} real pixels (only "
                                                                  f"virtual pixels name an object)")
        if sources is not None and object_ids is not None:
            unknown = sorted(set(np.unique(sources).tolist()) - {0} - object_ids)
            if unknown:
                self.problem(self.root / files["virtual_labels"], f"instance ids {unknown[:8]} are not objects "
                                                                  f"of scene.json")

    def png(self, path: Path, shape: tuple[int, int], dtype, channels: int) -> np.ndarray | None:
        image = read_png(path)
        expected = shape if channels == 1 else (*shape, channels)
        if image.shape != expected or image.dtype != dtype:
            self.problem(path, f"{image.dtype} {image.shape}, expected {np.dtype(dtype)} {expected}")
            return None
        return image

    def rgb(self, path: Path, shape) -> np.ndarray | None:
        return self.png(path, shape, np.uint8, 3)

    def mask(self, path: Path, shape) -> np.ndarray | None:
        mask = self.png(path, shape, np.uint8, 1)
        if mask is not None:
            values = sorted(set(np.unique(mask).tolist()) - {0, 255})
            if values:
                self.problem(path, f"holds {values[:8]}; a mask holds only 0 (real) and 255 (virtual)")
        return mask

    def labels(self, path: Path, shape) -> np.ndarray | None:
        return self.png(path, shape, np.uint16, 1)

    def exr(self, path: Path, shape, layer: str) -> None:
        channels = read_exr_stored(path)
        expected = EXR_CHANNELS[layer]
        if sorted(channels) != sorted(expected):
            self.problem(path, f"channels {sorted(channels)}, expected {list(expected)}")
            return
        for name in expected:
            pixels = channels[name]
            if pixels.shape != shape or pixels.dtype != np.float32:
                self.problem(path, f"channel {name} is {pixels.dtype} {pixels.shape}, expected float32 {shape}")
            elif np.isnan(pixels).any():
                self.problem(path, f"channel {name} holds NaN")
            elif layer == "flow" and not np.isfinite(pixels).all():
                self.problem(path, f"channel {name} holds inf (flow must be finite)")
            elif layer == "depth" and (pixels <= 0).any():
                self.problem(path, "depth <= 0 (planar depth is positive, inf where nothing is hit)")

    def virtual_labels(self, path: Path, shape) -> np.ndarray | None:
        return self.png(path, shape, np.uint16, 1)

    def depth(self, path: Path, shape) -> None:
        self.exr(path, shape, "depth")

    def flow(self, path: Path, shape) -> None:
        self.exr(path, shape, "flow")


_LAYER_CHECKS = {"rgb": _Checker.rgb, "mask": _Checker.mask, "labels": _Checker.labels, "depth": _Checker.depth,
                 "flow": _Checker.flow, "virtual_labels": _Checker.virtual_labels}
