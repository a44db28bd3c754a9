"""INT8 OpenVINO networks by post-training quantisation (NNCF), calibrated on real network inputs, cached on disk.

The CPU plugin runs INT8 convolutions and matrix products on AMX or VNNI units where the CPU has them;
the ops NNCF leaves unquantised run in the plugin's default precision. On one Sapphire Rapids core
the 960x540 MARVIS network ran 0.9 to 1.0 times as fast as in bfloat16 all the same: most of its
time is memory-bound resizing, pooling and element-wise work that INT8 does not shorten, and the
quantise steps it adds cost about what the INT8 convolutions save. Calibration sets each
quantiser's range from the activations of real inputs, so it takes samples of a train or val split,
built by the feature code training uses (MarvisSamples), never the test split the IoU is measured on.
Calibrating takes far longer than loading, so the quantised model is written as OpenVINO IR into a
folder of the cache directory named by a hash of the float network's ONNX bytes, the calibration
inputs' bytes, the quantisation settings and the NNCF and OpenVINO versions: a second run with the
same network and data reads it back, and any change calibrates anew.
"""

import functools
import hashlib
import importlib.util
import io
import json
import os
import shutil
import uuid
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

from marvis.data.features import FeatureExtractor, FeatureSettings, features_input
from marvis.data.manifest import read_manifest
from marvis.data.samples import MarvisSamples
from marvis.data.synthetic import synthetic_sequence
from marvis.errors import MarvisError
from marvis.files import write_bytes

CALIBRATION_SPLITS = ("train", "val")
CALIBRATION_SAMPLES = 50  # on data/dataset 10 were within 0.02 IoU points of all 99 train samples, 30 within 0.01
SYNTHETIC_SIZE = (960, 540)
MODEL_FILE = "model.xml"  # OpenVINO writes the weights beside it as model.bin
#: What decides the quantised model besides the network and the data; part of the cache key.
QUANTISATION = {"preset": "performance", "fast_bias_correction": True, "cache_format": 2}
ORIGIN_FILE = "calibration.json"  # beside a model calibrated on real inputs: its network and what calibrated it
FRAMES_SUFFIX = ".calibration.npz"  # beside a checkpoint: real frame pairs that calibrate its INT8 network
CALIBRATION_PAIRS = 16  # 21 rendered pairs flipped 0.7 % of float32's mask pixels (synthetic_calibration)


class SampleInputs(Sequence):
    """The network inputs (1 x C x H x W float32) of `count` samples spread evenly over a train or val split.

    Samples come without augmentation: the ranges must be those of the inputs the network sees at inference.
    """

    def __init__(self, samples: MarvisSamples, count: int = CALIBRATION_SAMPLES):
        if samples.split not in CALIBRATION_SPLITS:
            allowed = ", ".join(CALIBRATION_SPLITS)
            raise MarvisError(f"calibration split {samples.split!r}: allowed are {allowed}, never the test split")
        if samples.augmentation is not None:
            raise MarvisError("calibration samples must not be augmented: they stand for the inputs at inference")
        if count < 1:
            raise MarvisError(f"calibration samples must be >= 1, got {count}")
        self.samples = samples
        self.indices = np.unique(np.linspace(0, len(samples) - 1, min(count, len(samples))).round().astype(int))
        roots = ", ".join(str(dataset.root) for dataset in samples.datasets)
        self.origin = f"{len(self.indices)} pairs of the {samples.split} split of {roots}"

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, index: int) -> torch.Tensor:
        return self.samples[int(self.indices[index])]["input"][None]


def dataset_calibration(
    data: Sequence[str | Path], settings: FeatureSettings, feature_cache: str | Path, split: str = "train",
    scenes: Sequence[str] = (), count: int = CALIBRATION_SAMPLES,
) -> SampleInputs:  # fmt: skip
    """Calibration inputs from dataset roots, with the checkpoint's feature settings and the feature cache."""
    samples = MarvisSamples([read_manifest(root) for root in data], split, settings, Path(feature_cache), scenes=scenes)
    return SampleInputs(samples, count)


@functools.cache
def openvino_core():
    """The process's one openvino.Core, its CPU plugin loaded at once and kept until the process ends.

    Each CPU plugin instance (one per Core) swaps in an alternate signal stack of its own on the thread that loads
    it; released, it unmaps that stack and puts back the one it found, but only while its own is still current. Two
    instances released in the order they were made leave the second to put back the first's, already unmapped: the
    next signal with a Python handler (Ctrl-C, the SIGCHLD handler of torch's DataLoader) kills the process with
    SIGSEGV, faulthandler silent. One instance loaded before any other and never released keeps the others
    (NNCF's engine while it calibrates) nested inside it, the order the plugin undoes correctly.
    """
    import openvino

    core = openvino.Core()
    core.get_property("CPU", "FULL_DEVICE_NAME")  # loads the CPU plugin now, before NNCF loads one of its own
    return core


def calibration_frames_path(checkpoint: str | Path) -> Path:
    """Where a checkpoint's calibration frames sit: beside it, CHECKPOINT.calibration.npz."""
    return Path(checkpoint).with_suffix(FRAMES_SUFFIX)


def write_calibration_frames(
    data: Sequence[str | Path], scenes: Sequence[str], settings: FeatureSettings, path: str | Path,
    pairs: int = CALIBRATION_PAIRS,
) -> str:  # fmt: skip
    """`pairs` (t-1, t) pairs of cam0 frames spread evenly over the train split of `data` (of `scenes`, all where
    empty), at the network's resolution, into one .npz with their origin, so that INT8 can be calibrated on real
    frames where no dataset is on disk (a fresh install of the shipped model); returns the origin."""
    if settings.resolution is None:
        raise MarvisError("the checkpoint records no training resolution; retrain it with this marvis first")
    datasets = [read_manifest(root) for root in data]
    items = [
        (dataset, sequence, t)
        for dataset in datasets
        for sequence in dataset.sequences
        if sequence.split == "train" and (not scenes or sequence.scene in scenes)
        for t in range(1, len(sequence.frames))
    ]
    if not items:
        among = f" of scenes {', '.join(scenes)}" if scenes else ""
        raise MarvisError(f"--data {', '.join(map(str, data))}: no train frame pair{among} to calibrate on")
    extractor, frames = FeatureExtractor(settings), []
    for k in np.unique(np.linspace(0, len(items) - 1, min(pairs, len(items))).round().astype(int)):
        dataset, sequence, t = items[k]
        pair = []
        for index in (t - 1, t):
            file = dataset.path(sequence.frames[index]["cam0"]["rgb"])
            image = cv2.imread(str(file), cv2.IMREAD_COLOR)
            if image is None:
                raise MarvisError(f"cannot read image {file}")
            pair.append(extractor.resize(image))
        frames.append(pair)
    among = f" (scenes {', '.join(scenes)})" if scenes else ""
    origin = f"{len(frames)} pairs of the train split of {', '.join(map(str, data))}{among}"
    buffer = io.BytesIO()
    np.savez_compressed(buffer, frames=np.array(frames, dtype=np.uint8), origin=np.array(origin))
    write_bytes(Path(path), buffer.getvalue())
    return origin


def read_calibration_frames(path: str | Path) -> tuple[np.ndarray, str]:
    """The frame pairs (pairs x 2 x H x W x 3 uint8 BGR) that write_calibration_frames kept, and their origin."""
    try:
        with np.load(path, allow_pickle=False) as arrays:
            frames, origin = arrays["frames"], str(arrays["origin"])
    except (OSError, ValueError, KeyError) as exc:
        raise MarvisError(f"{path}: not calibration frames ({exc}); write them again with `marvis calibrate`") from None
    if frames.ndim != 5 or frames.shape[1] != 2 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise MarvisError(f"{path}: frames of shape {frames.shape}, not pairs x 2 x H x W x 3 uint8")
    return frames, origin


class FramePairInputs(Sequence):
    """The network inputs of the frame pairs that write_calibration_frames kept, built as predict builds them."""

    def __init__(self, path: str | Path, settings: FeatureSettings):
        self.frames, self.origin = read_calibration_frames(path)
        self.extractor = FeatureExtractor(settings)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> torch.Tensor:
        previous, current = self.frames[index]
        return features_input(self.extractor.pair_features(previous, current))[None]


def synthetic_calibration(settings: FeatureSettings, count: int) -> list[torch.Tensor]:
    """The network inputs of `count` pairs of marvis/data/synthetic.py's scene, at the settings' resolution (the
    camera's 960x540 where they name none): for timing INT8 only. Its masks are not those of real calibration: on 42
    rendered pairs of the shipped model's dataset config (another seed) INT8 calibrated on 50 synthetic pairs flipped
    4.8 % of the pixels of float32's masks and lost 1.5 IoU points, calibrated on 21 rendered pairs 0.7 % and none
    (2-core Intel Xeon, 2026-12-22)."""
    width, height = settings.resolution or SYNTHETIC_SIZE
    extractor = FeatureExtractor(settings)
    frames = [cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR) for gray in synthetic_sequence(count + 1, width, height, seed=1)]
    inputs = []
    for previous, current in zip(frames, frames[1:], strict=False):
        features = extractor.pair_features(previous, current)
        inputs.append(features_input(features)[None])
    return inputs


def _require_nncf() -> None:
    for name in ("nncf", "openvino"):
        if importlib.util.find_spec(name) is None:
            raise MarvisError(f"OpenVINO precision int8 needs the {name} package: pip install nncf openvino")


def _array(x: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(torch.as_tensor(x).detach().cpu().numpy(), dtype=np.float32)


def _versions() -> dict:
    import nncf
    import openvino

    return {"nncf": nncf.__version__, "openvino": openvino.__version__, "settings": QUANTISATION}


def cache_key(model: bytes, inputs: Sequence[torch.Tensor]) -> str:
    """sha256 of what decides the quantised model: network, calibration inputs, settings, library versions."""
    digest = hashlib.sha256()
    digest.update(json.dumps(_versions(), sort_keys=True).encode())
    digest.update(hashlib.sha256(model).digest())
    for x in inputs:
        array = _array(x)
        digest.update(str(array.shape).encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def quantize(model: bytes, inputs: Sequence[torch.Tensor]):
    """The ONNX network `model` as an INT8 openvino.Model, its quantiser ranges set from every input in `inputs`."""
    _require_nncf()
    import nncf

    if len(inputs) == 0:
        raise MarvisError("INT8 calibration needs at least one input, got none")
    network = openvino_core().read_model(model)
    dataset = nncf.Dataset(inputs, _array)
    return nncf.quantize(
        network,
        dataset,
        preset=nncf.QuantizationPreset(QUANTISATION["preset"]),
        subset_size=len(inputs),
        fast_bias_correction=QUANTISATION["fast_bias_correction"],
    )


def cached_int8_model(model: bytes, cache_dir: str | Path) -> tuple[Path, str] | None:
    """The newest INT8 model in `cache_dir` calibrated on real inputs for this very network, settings and library
    versions, and what calibrated it; None where there is none."""
    network, versions, found = hashlib.sha256(model).hexdigest(), _versions(), []
    for record in Path(cache_dir).glob(f"marvis-int8-*/{ORIGIN_FILE}"):
        origin = json.loads(record.read_text())
        if origin["network"] == network and origin["versions"] == versions and (record.parent / MODEL_FILE).is_file():
            found.append((record.stat().st_mtime_ns, record.parent / MODEL_FILE, origin["origin"]))
    return max(found)[1:] if found else None


def int8_model(model: bytes, inputs: Sequence[torch.Tensor], cache_dir: str | Path) -> Path:
    """The IR file of the INT8 network: read from `cache_dir` when this network and data were calibrated
    before, otherwise calibrated and written there (into a temporary folder, then renamed). Inputs with an `origin`
    (SampleInputs: real frames) are recorded beside it, so that cached_int8_model finds the model without them."""
    _require_nncf()
    import openvino

    cache_dir, inputs_given = Path(cache_dir), inputs
    inputs = [_array(x) for x in inputs]  # built once: the key and the calibration both read every input
    target = cache_dir / f"marvis-int8-{cache_key(model, inputs)[:20]}"
    if (target / MODEL_FILE).is_file():
        return target / MODEL_FILE
    quantized = quantize(model, inputs)
    cache_dir.mkdir(parents=True, exist_ok=True)
    temporary = cache_dir / f".{target.name}.{uuid.uuid4().hex[:12]}.tmp"
    temporary.mkdir()  # unlike mkdtemp's 0o700, the umask decides who may read the cache, as for any other file
    try:
        openvino.save_model(quantized, temporary / MODEL_FILE, compress_to_fp16=False)
        if getattr(inputs_given, "origin", None):
            origin = {
                "network": hashlib.sha256(model).hexdigest(),
                "versions": _versions(),
                "origin": inputs_given.origin,
            }
            (temporary / ORIGIN_FILE).write_text(json.dumps(origin, indent=1) + "\n")
        for written in temporary.iterdir():
            with open(written, "rb") as file:
                os.fsync(file.fileno())
        try:
            os.rename(temporary, target)
        except OSError:
            if not (target / MODEL_FILE).is_file():  # not another run having written the same model first
                raise
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    return target / MODEL_FILE
