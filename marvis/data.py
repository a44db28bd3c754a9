"""AquaSim datasets as MARVIS training samples: the manifest reader, cached per-sample features, augmentation.

marvis reads the dataset contract (DATA_CONTRACT.md) itself and never imports aquasim. A sample is
the pair (t-1, t) of cam0 in one sequence: the network sees gray t and the LME of the forward
flow t-1 -> t; the target is mask t; training adds the EGC map of the stereo pair (cam0 t, cam1 t).
Flow, LME and EGC cost far more than a training step, so each sample's features are computed
once, written to a cache directory keyed by the settings that produced them and the dataset's
build (manifest and scene.json files), and read back by DataLoader workers. The baselines and ablations read the same samples with
RGB instead of gray, or with no LME maps at all (then no flow is computed).
"""

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import torch

from marvis.egc import LOWE_RATIO, SATURATION_PX, epipolar_error_map
from marvis.errors import MarvisError
from marvis.files import atomic_path, write_text
from marvis.flow import DISFlow, RAFTSmallFlow, make_flow_front_end, read_flow_exr
from marvis.lme import LocalMotionEntropy, parse_magnitude_scale

MANIFEST_FORMAT = "aquasim.dataset"
KNOWN_MANIFEST_VERSIONS = (1,)
SPLITS = ("train", "val", "test")
IMAGE_KINDS = ("gray", "rgb")
FEATURE_CODE_VERSION = 3  # bump when compute_features changes what it writes, so old caches are not reused
FLOW_FRONT_ENDS = ("dis", "farneback", "deepflow", "dualtvl1", "rlof", "pcaflow", "raft_small", "ground_truth")
#: The manifest's structure. marvis keeps its own copy of aquasim/contract/manifest.schema.json (a test holds the
#: two equal) rather than finding aquasim's: marvis never imports aquasim and needs only the dataset on disk.
MANIFEST_SCHEMA = Path(__file__).with_name("manifest.schema.json")


@dataclass(frozen=True)
class SequenceEntry:
    id: str
    scene: str
    split: str
    camera: str  # "above", "below" or "unknown": where the rig is relative to the water
    resolution: tuple[int, int]  # width, height as rendered
    calibration: dict
    frames: tuple[dict, ...]
    wave_height_m: float | None = None  # significant wave height drawn for the sequence, when scene.json says
    environment: str = "unknown"  # what surrounds the scene: "sky" or a photographed map's name
    pitch_deg: float | None = None  # the rig's mean pitch: above, 0 at the horizon, + down; below, - up, + down


@dataclass(frozen=True)
class DatasetIndex:
    root: Path
    manifest_sha256: str
    sequences: tuple[SequenceEntry, ...]
    command: str = ""  # the command that wrote the dataset, as its manifest records it
    # sha256 of the manifest and every sequence's scene.json: the manifest lists files, not what they hold, so two
    # builds of one config with other render or camera settings share a manifest; scene.json records those
    build_sha256: str = ""

    def path(self, relative: str) -> Path:
        return self.root / relative

    def split_size(self, split: str, scenes: tuple[str, ...]) -> tuple[int, int]:
        """(t-1, t) frame pairs and sequences of a split ("all" for every one) of these scenes, as MarvisSamples
        counts them."""
        chosen = [s for s in self.sequences if split in ("all", s.split) and s.scene in scenes]
        return sum(len(s.frames) - 1 for s in chosen), len(chosen)


def schema_problems(manifest: object) -> list[str]:
    """Every way the manifest breaks MANIFEST_SCHEMA, one line each, located like sequences[0].frames[1].cam0.rgb."""
    validator = jsonschema.Draft202012Validator(json.loads(MANIFEST_SCHEMA.read_text()))
    problems = []
    for error in validator.iter_errors(manifest):
        location = "".join(f"[{step}]" if isinstance(step, int) else f".{step}" for step in error.absolute_path)
        if error.context:  # a path or null: say what was wrong with it as a path
            error = min(error.context, key=lambda e: (e.validator == "type", len(e.schema_path)))
        if error.validator == "pattern" and "description" in error.schema:
            message = f"{error.instance!r} is not {error.schema['description']}"
        else:
            message = error.message if len(error.message) <= 160 else error.message[:157] + "..."
        problems.append(f"{location.removeprefix('.') or 'manifest'}: {message}")
    return problems


def _conditions(root: Path, scene_file: str) -> dict:
    """Camera placement and pitch, wave height and environment of a sequence, from scene.json's drawn parameters
    (the writer's record of them, as used), for breakdowns; "unknown" or None where the file does not say."""
    path = root / scene_file
    drawn = json.loads(path.read_text()).get("parameters", {}).get("drawn", {}) if path.is_file() else {}
    camera = drawn.get("rig", {}).get("camera")
    pitch = drawn.get("rig", {}).get(f"{camera}_pitch_deg")
    height = drawn.get("waves", {}).get("height_m")
    source = drawn.get("environment", {}).get("source")
    return {
        "camera": camera if camera in ("above", "below") else "unknown",
        "wave_height_m": _number(height),
        "pitch_deg": _number(pitch),
        # a user's map file is named by its stem, so a breakdown groups it with itself across machines
        "environment": Path(source).stem if isinstance(source, str) and source else "unknown",
    }


def _number(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def read_manifest(root: str | Path) -> DatasetIndex:
    """The dataset's manifest, checked: known format and version, then manifest.schema.json (splits, every
    field a reader uses, paths inside the root), so a malformed manifest is one line, never a KeyError."""
    root = Path(root)
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        raise MarvisError(f"{root} is not a dataset: {manifest_path} does not exist (render one with `aquasim render`)")
    raw = manifest_path.read_bytes()
    try:
        manifest = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise MarvisError(f"{manifest_path} is not valid JSON: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise MarvisError(f"{manifest_path} has format {found!r}; marvis reads {MANIFEST_FORMAT!r} manifests")
    if manifest.get("version") not in KNOWN_MANIFEST_VERSIONS:
        raise MarvisError(
            f"{manifest_path} has dataset version {manifest.get('version')!r}; "
            f"this marvis reads version {', '.join(map(str, KNOWN_MANIFEST_VERSIONS))}"
        )
    problems = schema_problems(manifest)
    if problems:
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise MarvisError(f"{manifest_path}: {problems[0]}{more}; see DATA_CONTRACT.md")
    sequences = []
    manifest_sha256 = hashlib.sha256(raw).hexdigest()
    build = hashlib.sha256(raw)
    for entry in manifest["sequences"]:
        scene_file = root / entry["files"]["scene"]
        build.update(scene_file.read_bytes() if scene_file.is_file() else f"no {entry['files']['scene']}".encode())
        sequences.append(
            SequenceEntry(
                id=entry["id"],
                scene=entry["scene"],
                split=entry["split"],
                resolution=tuple(entry["resolution"]),
                calibration=entry["calibration"],
                frames=tuple(entry["frames"]),
                **_conditions(root, entry["files"]["scene"]),
            )
        )
    return DatasetIndex(root=root, manifest_sha256=manifest_sha256, sequences=tuple(sequences),
                        command=manifest.get("generator", {}).get("command", ""), build_sha256=build.hexdigest())


def parse_resolution(text: str, what: str = "resolution") -> tuple[int, int]:
    """'WIDTHxHEIGHT' -> (width, height); `what` names the value in errors (resolution, crop, ...)."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise MarvisError(f"{what} must be WIDTHxHEIGHT, e.g. 480x270, got {text!r}") from None
    if width < 1 or height < 1:
        raise MarvisError(f"{what} must be positive, got {text!r}")
    return width, height


@dataclass(frozen=True)
class FeatureSettings:
    """Everything that decides a sample's cached features; its hash names the cache directory."""

    flow: str = "dis"  # a FLOW_FRONT_ENDS name: raft_small with flow_weights; ground_truth is the oracle
    dis_preset: str = "fast"
    flow_weights: str | None = None  # raft_small's state_dict file; the cache key holds its sha256, not its path
    image: str = "gray"  # the frame channel(s) the network sees: gray (MARVIS) or rgb (the paper's baselines)
    lme_windows: tuple[int, ...] = (7,)  # () for no motion input
    lme_bins: int = 8
    lme_scale: str = "max"  # the LME's magnitude normalisation (marvis/lme.py): max, pNN, px:V, width:F, log:F
    # The image width lme_windows are sized for: at another width they scale with it (windows_at). None: the
    # windows are fixed in pixels at every width.
    lme_window_width: int | None = None
    egc: bool = True  # compute the stereo epipolar error map (training's EGC term)
    egc_ratio: float = LOWE_RATIO
    egc_saturation_px: float = SATURATION_PX
    resolution: tuple[int, int] | None = None  # (width, height) the frames are resized to; None: as rendered

    def __post_init__(self):
        object.__setattr__(self, "lme_windows", tuple(self.lme_windows))
        if self.resolution is not None:
            object.__setattr__(self, "resolution", tuple(self.resolution))
        if self.flow not in FLOW_FRONT_ENDS:
            raise MarvisError(f"flow must be one of {FLOW_FRONT_ENDS}, got {self.flow!r}")
        if self.image not in IMAGE_KINDS:
            raise MarvisError(f"image must be one of {IMAGE_KINDS}, got {self.image!r}")
        if any(not isinstance(w, int) or w < 1 or w % 2 == 0 for w in self.lme_windows):
            raise MarvisError(f"lme_windows must be odd sizes >= 1 (or empty for no LME), got {self.lme_windows}")
        if not isinstance(self.lme_bins, int) or self.lme_bins < 2:
            raise MarvisError(f"lme_bins must be a whole number >= 2, got {self.lme_bins!r}")
        if self.lme_window_width is not None and (
            not isinstance(self.lme_window_width, int) or self.lme_window_width < 1
        ):
            raise MarvisError(f"lme_window_width must be a width in pixels >= 1 or None, got {self.lme_window_width!r}")
        try:
            parse_magnitude_scale(self.lme_scale)
        except ValueError as exc:
            raise MarvisError(f"lme_scale: {exc}") from None
        if (self.flow == "raft_small") != (self.flow_weights is not None):
            raise MarvisError(
                "flow_weights (a RAFT-small state_dict from marvis train-flow) goes with flow raft_small and only "
                f"with it; got flow {self.flow!r} and flow_weights {self.flow_weights!r}"
            )
        if self.flow_weights is not None and not Path(self.flow_weights).is_file():
            raise MarvisError(f"flow_weights: {self.flow_weights} does not exist (a state_dict from marvis train-flow)")

    @property
    def image_channels(self) -> int:
        return 3 if self.image == "rgb" else 1

    @property
    def in_channels(self) -> int:
        return self.image_channels + len(self.lme_windows)

    def windows_at(self, width: int) -> tuple[int, ...]:
        """The LME windows for an image `width` pixels wide: lme_windows, or with lme_window_width each scaled by
        width / lme_window_width to the nearest odd size (ties up, at least 1), so a window covers the same part
        of the scene at any resolution."""
        if self.lme_window_width is None or width == self.lme_window_width:
            return self.lme_windows
        factor = width / self.lme_window_width
        return tuple(max(1, 2 * math.floor((window * factor - 1) / 2 + 0.5) + 1) for window in self.lme_windows)

    def key(self) -> str:
        features = asdict(self)
        if self.lme_window_width is None:  # settings from before the field existed keep their caches
            del features["lme_window_width"]
        if self.flow_weights is not None:  # the same weights anywhere on disk give the same features
            features["flow_weights"] = hashlib.sha256(Path(self.flow_weights).read_bytes()).hexdigest()
        text = json.dumps({"features": features, "code": FEATURE_CODE_VERSION}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def make_lme(self, width: int | None = None) -> LocalMotionEntropy | None:
        """The LME layer these settings describe for images `width` wide (windows_at; None: lme_windows as given);
        None for a model without motion input."""
        if not self.lme_windows:
            return None
        windows = self.lme_windows if width is None else self.windows_at(width)
        return LocalMotionEntropy(windows=windows, bins=self.lme_bins, magnitude_scale=self.lme_scale)

    def make_flow_front_end(self):
        """The flow estimator of these settings; ground truth, which a video lacks, falls back to DIS."""
        if self.flow == "raft_small":
            return RAFTSmallFlow(weights=self.flow_weights)
        if self.flow in ("dis", "ground_truth"):
            return DISFlow(self.dis_preset)
        return make_flow_front_end(self.flow)


class FeatureExtractor:
    """Frames -> network input: flow t-1 -> t, its LME maps, and frame t; one per process (OpenCV state)."""

    def __init__(self, settings: FeatureSettings):
        self.settings = settings
        self.lme = settings.make_lme()
        self._lme_by_width = {}  # with lme_window_width: one layer per image width seen
        self.flow_front_end = settings.make_flow_front_end() if settings.lme_windows else None

    def resize(self, image: np.ndarray, interpolation: int = cv2.INTER_AREA) -> np.ndarray:
        """`image` at the settings' resolution. Area averaging shrinks; enlarging with it would copy pixels into
        blocks (OpenCV's INTER_AREA upscales like nearest), so colour is enlarged bilinearly."""
        if self.settings.resolution is None or image.shape[1::-1] == self.settings.resolution:
            return image
        if interpolation == cv2.INTER_AREA and self.settings.resolution[0] > image.shape[1]:
            interpolation = cv2.INTER_LINEAR
        return cv2.resize(image, self.settings.resolution, interpolation=interpolation)

    def motion_entropy(self, flow: np.ndarray) -> np.ndarray:
        """LME maps (windows x H x W float32) of an H x W x 2 flow."""
        if self.lme is None:
            return np.zeros((0, *flow.shape[:2]), dtype=np.float32)
        lme = self.lme
        if self.settings.lme_window_width is not None:
            width = flow.shape[1]
            lme = self._lme_by_width.setdefault(width, self.settings.make_lme(width))
        with torch.inference_mode():
            return lme(torch.from_numpy(flow).permute(2, 0, 1)[None])[0].numpy()

    def estimate_flow(self, gray_prev: np.ndarray, gray_curr: np.ndarray) -> np.ndarray:
        return self.flow_front_end(gray_prev, gray_curr)

    def lme_of(self, gray_prev: np.ndarray, gray_curr: np.ndarray) -> np.ndarray:
        """LME maps of the flow gray_prev -> gray_curr; no flow is estimated when there are no LME windows."""
        if self.lme is None:
            return np.zeros((0, *gray_curr.shape), dtype=np.float32)
        return self.motion_entropy(self.estimate_flow(gray_prev, gray_curr))

    def read_frame(self, path: Path) -> tuple[np.ndarray, np.ndarray]:
        """A frame file resized to the settings' resolution, as BGR and as gray (both ways the same pixels)."""
        bgr = self.resize(read_bgr(path))
        return bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)

    def network_image(self, bgr: np.ndarray) -> np.ndarray:
        """The network's image channels (C x H x W uint8, C = 1 gray or 3 RGB) of a BGR frame."""
        if self.settings.image == "rgb":
            return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).transpose(2, 0, 1))
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)[None]


def loader_workers(workers: int) -> dict:
    """DataLoader arguments for `workers` worker processes, started by a fork server.

    A plain fork copies the parent's threads' locks mid-use: after ONNX Runtime, OpenVINO or inductor have run
    in the process (marvis bench, predict, tests), a forked worker can crash the run. The fork server starts
    clean and forks workers from there.
    """
    return {"num_workers": workers, "multiprocessing_context": "forkserver" if workers > 0 else None}


def network_input(image: np.ndarray | torch.Tensor, lme_maps: np.ndarray | torch.Tensor) -> torch.Tensor:
    """(channels + windows) x H x W: the image (C x H x W, or H x W gray) in [0, 1], then the LME maps.

    uint8 images are divided by 255; float ones are taken as already in [0, 1].
    """
    image = torch.as_tensor(image)
    image = image.float().div(255) if image.dtype == torch.uint8 else image.float()
    return torch.cat([image[None] if image.ndim == 2 else image, torch.as_tensor(lme_maps).float()])


def read_bgr(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise MarvisError(f"cannot read image {path}")
    return image


def _scaled_intrinsics(K: list, scale_x: float, scale_y: float) -> np.ndarray:
    """K for an image resized by (scale_x, scale_y), with OpenCV's pixel-centre convention."""
    K = np.array(K, dtype=np.float64)
    K[0, 0] *= scale_x
    K[1, 1] *= scale_y
    K[0, 2] = (K[0, 2] + 0.5) * scale_x - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * scale_y - 0.5
    return K


def compute_features(dataset: DatasetIndex, sequence: SequenceEntry, t: int, extractor: FeatureExtractor) -> dict:
    """The cached arrays of sample (t-1, t): image t (C x H x W uint8), LME (float16), mask t (0/1 uint8),
    EGC (float16)."""
    settings = extractor.settings
    previous, current = sequence.frames[t - 1]["cam0"], sequence.frames[t]["cam0"]
    bgr_curr, gray_curr = extractor.read_frame(dataset.path(current["rgb"]))
    height, width = gray_curr.shape
    if not settings.lme_windows:
        flow = None
    elif settings.flow == "ground_truth":
        # The dataset's flow of frame t-1 is the forward flow t-1 -> t on t-1's grid.
        flow = read_flow_exr(dataset.path(previous["flow"]))
        scale_x, scale_y = width / flow.shape[1], height / flow.shape[0]
        flow = extractor.resize(flow, cv2.INTER_LINEAR) * np.float32([scale_x, scale_y])
    else:
        flow = extractor.estimate_flow(extractor.read_frame(dataset.path(previous["rgb"]))[1], gray_curr)
    mask = cv2.imread(str(dataset.path(current["mask"])), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise MarvisError(f"cannot read mask {dataset.path(current['mask'])}")
    mask = (extractor.resize(mask, cv2.INTER_NEAREST) > 127).astype(np.uint8)
    egc = np.zeros((height, width), dtype=np.float16)
    right = sequence.frames[t].get("cam1") or {}
    if settings.egc and right.get("rgb"):
        gray_right = extractor.read_frame(dataset.path(right["rgb"]))[1]
        rendered_width, rendered_height = sequence.resolution
        scale_x, scale_y = width / rendered_width, height / rendered_height
        calibration = sequence.calibration
        egc = epipolar_error_map(
            gray_curr,
            gray_right,
            _scaled_intrinsics(calibration["K0"], scale_x, scale_y),
            _scaled_intrinsics(calibration["K1"], scale_x, scale_y),
            np.array(calibration["T_cam1_cam0"]),
            ratio=settings.egc_ratio,
            saturation_px=settings.egc_saturation_px,
            D0=calibration.get("D0"),  # lens distortion: absent for pinholes, and unchanged by resizing
            D1=calibration.get("D1"),
        ).astype(np.float16)
    if flow is None:
        lme = np.zeros((0, height, width), dtype=np.float16)
    else:
        lme = extractor.motion_entropy(np.ascontiguousarray(flow, dtype=np.float32)).astype(np.float16)
    return {"image": extractor.network_image(bgr_curr), "lme": lme, "mask": mask, "egc": egc}


@dataclass(frozen=True)
class Augmentation:
    """Photometric jitter, noise and blur of the image channels, and a horizontal flip of every map together.

    Flow, LME and EGC are computed once from the clean frames (they are cached), so the jitter
    touches only the network's image input (gain, bias and gamma alike on every colour channel). A flip is applied to gray, LME, mask and EGC alike: the
    LME of a mirrored flow is the mirrored LME (magnitudes are kept and the 8 angle sectors map onto
    each other), and an EGC value stays with its keypoint. Nothing is flipped vertically or swapped
    between cameras, which would break the water-sky layout and the stereo geometry.
    """

    gain: tuple[float, float] = (0.8, 1.2)
    bias: tuple[float, float] = (-0.1, 0.1)
    gamma: tuple[float, float] = (0.8, 1.25)
    noise_std: tuple[float, float] = (0.0, 0.03)
    blur_probability: float = 0.3
    blur_sigma: tuple[float, float] = (0.3, 1.2)
    flip_probability: float = 0.5

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        image = sample["image"].astype(np.float32) / 255  # C x H x W
        if rng.random() < self.blur_probability:
            sigma = rng.uniform(*self.blur_sigma)
            image = np.stack([cv2.GaussianBlur(channel, (0, 0), sigma) for channel in image])
        image = np.clip(image * rng.uniform(*self.gain) + rng.uniform(*self.bias), 0, 1) ** rng.uniform(*self.gamma)
        image = np.clip(image + rng.normal(0, rng.uniform(*self.noise_std), image.shape), 0, 1).astype(np.float32)
        out = dict(sample, image=image)
        if rng.random() < self.flip_probability:
            # copy(), not ascontiguousarray(): an empty array (no LME maps) counts as contiguous, so
            # ascontiguousarray would hand back the flipped view with its negative stride.
            out = {name: np.flip(value, axis=-1).copy() for name, value in out.items()}
        return out


def _write_npz_atomically(path: Path, arrays: dict) -> None:
    # atomic_path's names are unique: DataLoader workers and DDP ranks may build the same sample at once.
    with atomic_path(path) as temporary, open(temporary, "wb") as file:
        np.savez(file, **arrays)


def check_share(share: float) -> None:
    """Refuse a train_share outside (0, 1] in one line."""
    if not 0.0 < share <= 1.0:
        raise MarvisError(f"train_share must be in (0, 1] (1 = every training sequence), got {share!r}")


def share_of_sequences(sequences: list[SequenceEntry], share: float) -> list[int]:
    """Positions in `sequences` of `share` of them, taken per scene and camera placement (share * n rounded half
    up, at least one), so a smaller training set keeps the mix of looks and views. Each group is ordered by the
    SHA-256 of the ids, not by a training seed: every seed of one share trains on the same sequences, and a
    smaller share's are a subset of a larger one's (a learning curve over nested sets)."""
    check_share(share)
    groups: dict[tuple[str, str], list[int]] = {}
    for position, sequence in enumerate(sequences):
        groups.setdefault((sequence.scene, sequence.camera), []).append(position)
    kept = []
    for positions in groups.values():
        ordered = sorted(positions, key=lambda k: hashlib.sha256(sequences[k].id.encode()).hexdigest())
        kept += ordered[: max(1, math.floor(share * len(ordered) + 0.5))]
    return sorted(kept)


@dataclass
class MarvisSamples(torch.utils.data.Dataset):
    """The (t-1, t) cam0 samples of one split over several datasets, with features cached on disk.

    split "all" takes every sequence; a non-empty `scenes` keeps only those scenes' sequences
    (the unseen-domain test trains on some scene families and tests on others).
    Items are dicts: input ((channels + windows) x H x W), mask (1 x H x W, 1 = virtual), egc (1 x H x W)
    and index. With an augmentation, sample i of epoch e is augmented by a generator seeded with
    (seed, e, i), so a run is reproducible whatever the number of workers, and a resumed run
    matches an uninterrupted one. Set `epoch` before iterating each epoch.
    """

    datasets: list[DatasetIndex]
    split: str
    settings: FeatureSettings
    cache_root: Path
    augmentation: Augmentation | None = None
    seed: int = 0
    scenes: tuple[str, ...] = ()
    share: float = 1.0  # of each scene's and camera placement's sequences (share_of_sequences)
    epoch: int = 0
    items: list[tuple[int, int, int]] = field(init=False)
    settings_key: str = field(init=False)  # settings.key() once: it hashes RAFT weights, a file read per call

    def __post_init__(self):
        self.cache_root = Path(self.cache_root)
        self.settings_key = self.settings.key()
        self.scenes = tuple(self.scenes)
        if self.split not in (*SPLITS, "all"):
            raise MarvisError(f"split must be one of {', '.join(SPLITS)} or all, got {self.split!r}")
        known_scenes = {sequence.scene for dataset in self.datasets for sequence in dataset.sequences}
        unknown = sorted(set(self.scenes) - known_scenes)
        if unknown:
            raise MarvisError(f"scenes {unknown} are not in the datasets; they hold {sorted(known_scenes)}")
        chosen = [
            (dataset_index, sequence_index)
            for dataset_index, dataset in enumerate(self.datasets)
            for sequence_index, sequence in enumerate(dataset.sequences)
            if self.split in ("all", sequence.split) and (not self.scenes or sequence.scene in self.scenes)
        ]
        kept = share_of_sequences([self.datasets[d].sequences[k] for d, k in chosen], self.share)
        self.items = [
            (dataset_index, sequence_index, t)
            for dataset_index, sequence_index in (chosen[position] for position in kept)
            for t in range(1, len(self.datasets[dataset_index].sequences[sequence_index].frames))
        ]
        if not self.items:
            roots = ", ".join(str(d.root) for d in self.datasets)
            among = f" among scenes {', '.join(self.scenes)}" if self.scenes else ""
            raise MarvisError(
                f"no {self.split} samples in {roots}{among}: no {self.split} sequence with at least 2 frames "
                f"(splits are per sequence; render 3 or more sequences to get train, val and test)"
            )
        self._extractor = None

    def __len__(self) -> int:
        return len(self.items)

    def __getstate__(self) -> dict:
        # The extractor holds OpenCV state that cannot be pickled; each worker builds its own.
        return dict(self.__dict__, _extractor=None)

    def sequence_of(self, index: int) -> SequenceEntry:
        dataset_index, sequence_index, _ = self.items[index]
        return self.datasets[dataset_index].sequences[sequence_index]

    def cache_path(self, index: int) -> Path:
        dataset_index, sequence_index, t = self.items[index]
        dataset = self.datasets[dataset_index]
        name = dataset.sequences[sequence_index].id.replace("/", "__")
        return self.cache_root / self.settings_key / dataset.build_sha256[:16] / f"{name}_{t:06d}.npz"

    def features(self, index: int) -> dict:
        """The sample's cached arrays, computed and written on first use."""
        path = self.cache_path(index)
        if path.is_file():
            with np.load(path) as arrays:
                return {name: arrays[name] for name in arrays.files}
        if self._extractor is None:
            self._extractor = FeatureExtractor(self.settings)
        dataset_index, sequence_index, t = self.items[index]
        dataset = self.datasets[dataset_index]
        arrays = compute_features(dataset, dataset.sequences[sequence_index], t, self._extractor)
        path.parent.mkdir(parents=True, exist_ok=True)
        settings_file = path.parent.parent / "settings.json"
        if not settings_file.is_file():
            write_text(settings_file, json.dumps(asdict(self.settings), indent=2))
        _write_npz_atomically(path, arrays)
        return arrays

    def __getitem__(self, index: int) -> dict:
        arrays = self.features(index)
        if self.augmentation is not None:
            arrays = self.augmentation(arrays, np.random.default_rng([self.seed, self.epoch, index]))
        return {
            "input": network_input(torch.from_numpy(arrays["image"]), torch.from_numpy(arrays["lme"])),
            "mask": torch.from_numpy(arrays["mask"]).float()[None],
            "egc": torch.from_numpy(arrays["egc"]).float()[None],
            "index": index,
        }
