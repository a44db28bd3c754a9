"""`aquasim validate DATASET`: check a dataset against docs/dataset.md, file by file, and list every problem.

Built on contract.load_manifest, which refuses unknown formats and versions, and on
manifest.schema.json, which fixes the manifest's core structure and keeps every path inside the root; a
sequence that breaks the schema is named and its files are skipped. Everything past that (each file the manifest
names: decodable, the right size and type, finite, consistent with the manifest and with each other)
is checked here and collected, not raised, so one run names every broken file. The report names the levels
(docs/dataset.md#levels) the dataset meets; `complete` makes the complete level's absences problems too.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from aquasim.contract.files import read_exr_stored, read_png
from aquasim.contract.layout import CAMERAS, load_manifest, manifest_schema_problems
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.scene.description import INTERFACE_ID

LEVELS = ("stereo", "timing", "labelled", "complete")  # beyond the core, as manifest.schema.json's $defs/levels
CSV_COLUMNS = {"imu": 7, "imu_gt": 7, "groundtruth": 17}  # EuRoC imu0 and state_groundtruth_estimate0
IMU_YAML_KEYS = (
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "update_rate",
)
EXR_CHANNELS = {"depth": ("Z",), "flow": ("u", "v")}
CALIBRATION_TOLERANCE = 1e-9  # calib.yaml and the manifest are written from the same floats
QUATERNION_NORM_TOLERANCE = 1e-6  # groundtruth.csv keeps 12 significant digits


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
    levels: tuple[str, ...] = ()  # of LEVELS, those the manifest meets besides the core
    short_of: dict[str, list[str]] = field(default_factory=dict)  # level not met -> what it lacks

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def level(self) -> str:
        """The levels met in one phrase: "complete", or "core" with "+stereo", "+timing" and ", labelled"."""
        if "complete" in self.levels:
            return "complete"
        extra = "".join(f"+{level}" for level in ("stereo", "timing") if level in self.levels)
        return f"core{extra}" + (", labelled" if "labelled" in self.levels else "")


def validate_dataset(root: Path, stream=None, complete: bool = False) -> ValidationReport:
    """Every problem of the dataset at root, at the core level (with `complete`, at the complete level); with
    stream, a progress line over its frames."""
    root = Path(root)
    if not root.is_dir():
        raise AquaSimError(f"{root}: not a directory (expected a dataset root holding manifest.json)")
    report = ValidationReport(root)
    manifest_path = root / "manifest.json"
    try:
        manifest = load_manifest(root)
    except AquaSimError as exc:
        report.problems.append(Problem(manifest_path, str(exc).removeprefix(f"{manifest_path}: ")))
        return report
    broken = set()
    for position, message in manifest_schema_problems(manifest):
        report.problems.append(Problem(manifest_path, message))
        broken.add(position)
    if None in broken:  # the manifest as a whole is malformed: no sequence can be trusted
        return report
    _levels(report, manifest, complete)
    sequences = [seq for position, seq in enumerate(manifest["sequences"]) if position not in broken]
    progress = (
        Progress(total=sum(len(s["frames"]) for s in sequences), label="frames", stream=stream) if stream else None
    )
    checker = _Checker(root, report)
    for seq in sequences:
        checker.sequence(seq, progress)
    return report


def _levels(report: ValidationReport, manifest: dict, complete: bool) -> None:
    """The levels the manifest meets; with `complete`, what the complete level lacks as problems."""
    met = []
    for level in LEVELS:
        lacking = manifest_schema_problems(manifest, level)
        if not lacking:
            met.append(level)
            continue
        report.short_of[level] = [message for _, message in lacking]
        if complete and level == "complete":
            report.problems += [Problem(report.root / "manifest.json", message) for _, message in lacking]
    report.levels = tuple(met)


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
        """One sequence whose manifest entry follows the schema."""
        seq_id = seq["id"]
        self.report.sequences += 1
        if seq_id in self.ids:
            self.problem(self.manifest, f"sequence {seq_id} is listed twice (a sequence belongs to one split)")
        self.ids.add(seq_id)
        if "scene" in seq and not seq_id.startswith(f"{seq['scene']}/"):
            self.problem(self.manifest, f"sequence {seq_id}: id does not start with its scene {seq['scene']!r}/")
        shape = (seq["resolution"][1], seq["resolution"][0])
        scene = self.sequence_files(seq)
        object_ids = {o["id"] for o in scene.get("objects", [])} if scene else None
        self.frames_in_order(seq)
        for frame in seq["frames"]:
            self.report.frames += 1
            for cam in (cam for cam in CAMERAS if cam in frame):  # cam1 only in stereo sequences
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
        files, seq_id = seq.get("files", {}), seq["id"]
        paths = {
            key: path
            for key, rel in files.items()
            if rel is not None and (path := self.existing(rel, f"{seq_id} files.{key}")) is not None
        }
        scene, imu_rate, stamps = None, None, {}
        for key, path in paths.items():
            try:
                if key == "scene":
                    scene = self.scene_json(path, seq)
                elif key == "calib":
                    self.calib_yaml(path, seq)
                elif key == "imu_calib":
                    imu_rate = self.imu_yaml(path)
                elif key in CSV_COLUMNS and (times := self.csv_file(path, key)) is not None:
                    stamps[key] = times
            except (ValueError, yaml.YAMLError, UnicodeDecodeError) as exc:
                self.problem(path, f"cannot be parsed ({str(exc).splitlines()[0]})")
        self.sensor_timestamps(paths, stamps, imu_rate)
        return scene

    def scene_json(self, path: Path, seq: dict) -> dict | None:
        scene = json.loads(path.read_text())
        if not isinstance(scene, dict):
            self.problem(path, f"holds a JSON {type(scene).__name__}, not an object")
            return None
        for key, expected in (("seed", seq.get("seed")), ("fps", seq.get("fps")), ("n_frames", len(seq["frames"]))):
            if key in scene and expected is not None and scene[key] != expected:
                self.problem(path, f"{key} {scene[key]!r} differs from the manifest's {expected!r}")
        objects = scene.get("objects", [])
        if not (
            isinstance(objects, list)
            and all(isinstance(o, dict) and isinstance(o.get("id"), int) and o["id"] > INTERFACE_ID for o in objects)
        ):
            self.problem(path, f"objects is not a list of objects with integer ids > {INTERFACE_ID}")
            return None
        return scene

    def calib_yaml(self, path: Path, seq: dict) -> None:
        """Kalibr camchain: the manifest's intrinsics, distortion, resolution and stereo extrinsics, finite."""
        content = yaml.safe_load(path.read_text())
        calibration = seq.get("calibration")
        if calibration is None:
            self.problem(path, "a camchain, but the manifest's sequence has no calibration to match (docs/dataset.md)")
            return
        for number, cam in enumerate(CAMERAS):
            entry = content.get(cam) if isinstance(content, dict) else None
            if not isinstance(entry, dict):
                self.problem(path, f"no {cam} camera")
                continue
            K = np.asarray(calibration[f"K{number}"], dtype=float)
            expected = {
                "intrinsics": [K[0, 0], K[1, 1], K[0, 2], K[1, 2]],
                "distortion_coeffs": calibration.get(f"D{number}", [0.0, 0.0, 0.0, 0.0]),
                "resolution": seq["resolution"],
            }
            if entry.get("camera_model") != "pinhole" or entry.get("distortion_model") != "radtan":
                self.problem(
                    path,
                    f"{cam} is {entry.get('camera_model')!r}/{entry.get('distortion_model')!r}, "
                    f"expected 'pinhole'/'radtan'",
                )
            for key, value in expected.items():
                if not _close(entry.get(key), value):
                    self.problem(
                        path,
                        f"{cam} {key} {entry.get(key)!r} differs from the manifest's {np.asarray(value).tolist()!r}",
                    )
            if not _is_rigid(entry.get("T_cam_imu")):
                self.problem(path, f"{cam} T_cam_imu is not a finite 4x4 rigid transform")
        cam0, cam1 = (content.get(cam) if isinstance(content, dict) else None for cam in CAMERAS)
        if isinstance(cam1, dict):
            if not _close(cam1.get("T_cn_cnm1"), calibration["T_cam1_cam0"]):
                self.problem(path, "cam1 T_cn_cnm1 differs from the manifest's T_cam1_cam0")
            elif (
                isinstance(cam0, dict)
                and _is_rigid(cam0.get("T_cam_imu"))
                and _is_rigid(cam1.get("T_cam_imu"))
                and not _close(cam1["T_cam_imu"], np.asarray(cam1["T_cn_cnm1"]) @ np.asarray(cam0["T_cam_imu"]))
            ):
                self.problem(path, "cam1 T_cam_imu is not T_cn_cnm1 times cam0 T_cam_imu")

    def imu_yaml(self, path: Path) -> float | None:
        """Kalibr IMU noise file: every key, finite non-negative densities and walks; returns update_rate."""
        content = yaml.safe_load(path.read_text())
        content = content if isinstance(content, dict) else {}
        absent = [k for k in IMU_YAML_KEYS if k not in content]
        if absent:
            self.problem(path, f"missing {', '.join(absent)}")
            return None
        wrong = [
            k
            for k in IMU_YAML_KEYS
            if not (isinstance(content[k], int | float) and np.isfinite(content[k]) and content[k] >= 0)
        ]
        if wrong or content["update_rate"] <= 0:
            self.problem(
                path, f"{', '.join(wrong or ['update_rate'])} must be finite and non-negative (update_rate positive)"
            )
            return None
        return float(content["update_rate"])

    def csv_file(self, path: Path, key: str) -> np.ndarray | None:
        """A EuRoC CSV: its column count, finite values, strictly increasing timestamps; returns the timestamps."""
        rows = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
        if rows.shape[1] != CSV_COLUMNS[key]:
            self.problem(path, f"{rows.shape[1]} columns, expected {CSV_COLUMNS[key]}")
            return None
        if not np.isfinite(rows).all():
            bad = np.argwhere(~np.isfinite(rows))[0]
            self.problem(path, f"non-finite value at data row {bad[0] + 1}, column {bad[1] + 1}")
            return None
        if len(rows) == 0 or np.any(np.diff(rows[:, 0]) <= 0):
            self.problem(path, "timestamps do not increase strictly" if len(rows) else "has no rows")
            return None
        if key == "groundtruth":
            norm = np.linalg.norm(rows[:, 4:8], axis=1)
            off = np.flatnonzero(np.abs(norm - 1) > QUATERNION_NORM_TOLERANCE)
            if len(off):
                self.problem(path, f"quaternion q_RS of data row {off[0] + 1} has norm {norm[off[0]]:.9g}, not 1")
        return rows[:, 0]

    def sensor_timestamps(self, paths: dict[str, Path], stamps: dict[str, np.ndarray], rate: float | None) -> None:
        """imu0, imu0_gt and groundtruth sample the same instants, at imu.yaml's update_rate."""
        if "imu" in stamps:
            for key in ("imu_gt", "groundtruth"):
                if key in stamps and not np.array_equal(stamps[key], stamps["imu"]):
                    self.problem(paths[key], f"timestamps differ from {paths['imu'].name}'s")
            if rate is not None and len(stamps["imu"]) > 1:
                step = float(np.median(np.diff(stamps["imu"])))
                if abs(step - 1e9 / rate) > 1 + 1e-6 * step:  # timestamps are rounded to whole nanoseconds
                    self.problem(
                        paths["imu"],
                        f"samples every {step:.0f} ns, but imu.yaml's update_rate {rate:g} Hz "
                        f"means {1e9 / rate:.0f} ns",
                    )

    def frames_in_order(self, seq: dict) -> None:
        indices = [f["index"] for f in seq["frames"]]
        if indices != list(range(indices[0], indices[0] + len(indices))):
            self.problem(
                self.manifest,
                f"sequence {seq['id']}: frames are not consecutive (indices {indices[:8]}"
                f"{' ...' if len(indices) > 8 else ''})",
            )
        stamps = [f.get("timestamp_ns") for f in seq["frames"]]
        if None not in stamps and any(b <= a for a, b in itertools.pairwise(stamps)):
            self.problem(self.manifest, f"sequence {seq['id']}: timestamps are not increasing")

    def view(
        self, seq_id: str, index: int, cam: str, files: dict, shape: tuple[int, int], object_ids: set[int] | None
    ) -> None:
        """The five layers of one camera at one frame: decode, size, dtype, values, and mask == (labels == 1)."""
        named_by = f"{seq_id} frame {index} {cam}"
        arrays = {}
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
                self.problem(
                    self.root / files["mask"],
                    f"differs from labels == {INTERFACE_ID} at {wrong} pixels "
                    f"(mask must be 255 exactly where labels == 1)",
                )
        if labels is not None and object_ids is not None:
            unknown = sorted(set(np.unique(labels).tolist()) - {0, INTERFACE_ID} - object_ids)
            if unknown:
                self.problem(self.root / files["labels"], f"instance ids {unknown[:8]} are not objects of scene.json")
        sources = arrays.get("virtual_labels")
        if sources is not None and labels is not None:
            outside = np.count_nonzero(sources[labels != INTERFACE_ID])
            if outside:
                self.problem(
                    self.root / files["virtual_labels"],
                    f"non-zero at {outside} real pixels (only virtual pixels name an object)",
                )
        if sources is not None and object_ids is not None:
            unknown = sorted(set(np.unique(sources).tolist()) - {0} - object_ids)
            if unknown:
                self.problem(
                    self.root / files["virtual_labels"], f"instance ids {unknown[:8]} are not objects of scene.json"
                )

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


_LAYER_CHECKS = {
    "rgb": _Checker.rgb,
    "mask": _Checker.mask,
    "labels": _Checker.labels,
    "depth": _Checker.depth,
    "flow": _Checker.flow,
    "virtual_labels": _Checker.virtual_labels,
}


def _close(value, expected) -> bool:
    """value (from YAML: anything) is numbers of expected's shape, equal to CALIBRATION_TOLERANCE."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    expected = np.asarray(expected, dtype=float)
    return array.shape == expected.shape and bool(
        np.allclose(array, expected, rtol=CALIBRATION_TOLERANCE, atol=CALIBRATION_TOLERANCE)
    )


def _is_rigid(value) -> bool:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return (
        T.shape == (4, 4)
        and bool(np.isfinite(T).all())
        and np.allclose(T[3], [0, 0, 0, 1])
        and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)
    )
