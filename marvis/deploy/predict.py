"""`marvis predict`: a mask per frame of a video, a frame folder or a dataset, and an optional overlay video.

Frames are read one at a time and only the previous one is kept, so a long video never fills
memory. Frame t's mask comes from frame t (gray or RGB, as the checkpoint was trained) and the LME
of the gray flow t-1 -> t, as in training; frame 0 has no predecessor and uses the flow 1 -> 0
instead (the LME does not depend on the flow's sign: magnitudes are kept and reversing every
vector maps the angle sectors onto each other). Frames are resized to the checkpoint's training
resolution for the network (network_settings and FeatureExtractor.pair_features, as `marvis eval` does)
and the logits resized back, so any frame size works; masks and a dataset's IoU are at the frames' own
size. The network runs in the chosen runtime (marvis/deploy/runtimes.py; "auto", the command line's default,
takes the fastest this CPU runs natively: marvis/deploy/auto.py); flow (OpenCV) and LME stay on the CPU, as in
the feature cache. INT8 calibrates on the train split of --calibration-data, else of the checkpoint's own training
data where it is on disk, else on the frame pairs kept beside the checkpoint (`marvis calibrate`; the shipped
model has them), else reuses a model calibrated so before (int8_calibration). A dataset's cam0 frames are
predicted sequence by sequence and scored against its masks.
Without a checkpoint the shipped model (marvis/weights/marvis.pt) is used.
"""

import itertools
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from marvis.data.features import FeatureExtractor, FeatureSettings, features_input
from marvis.data.manifest import read_manifest
from marvis.deploy.auto import RuntimeChoice, choose_runtime, cpu_features, installed_packages
from marvis.deploy.background_io import MaskWriter, read_ahead, write_png
from marvis.deploy.export import onnx_bytes
from marvis.deploy.quantize import (
    FramePairInputs,
    cached_int8_model,
    calibration_frames_path,
    dataset_calibration,
    read_calibration_frames,
)
from marvis.deploy.runtimes import make_runtime
from marvis.device import resolve_device
from marvis.errors import MarvisError
from marvis.files import atomic_path
from marvis.nn.metrics import PixelCounts
from marvis.training.checkpoint import checkpoint_or_shipped, load_model
from marvis.training.evaluate import network_settings

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
OVERLAY_SUFFIXES = (".mp4", ".avi")
OVERLAY_COLOUR_BGR = np.array([0, 0, 255], dtype=np.float32)  # virtual pixels tinted red
FOLDER_FPS = 10.0  # overlay frame rate when the frames carry none
WARM_UP_FRAMES = 10  # the frames left out of the steady frame rate: the runtime's first calls build its kernels


@dataclass
class FrameSource:
    """One stream of frames: where its masks go, its frames in order, and (datasets) its true masks."""

    name: str  # "" for a video or folder; the sequence id for a dataset
    frame_count: int | None
    fps: float
    frames: Iterator[np.ndarray]
    truth: list[Path] = field(default_factory=list)


def _image_frames(paths: list[Path]) -> Iterator[np.ndarray]:
    for path in paths:
        frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if frame is None:
            raise MarvisError(f"cannot read image {path}")
        yield frame


def _video_frames(source: Path) -> Iterator[np.ndarray]:
    capture = cv2.VideoCapture(str(source))
    if not capture.isOpened():
        capture.release()
        raise MarvisError(f"cannot read video {source}: not a file OpenCV can open (or a directory of frames)")
    try:
        read_any = False
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            read_any = True
            yield frame
        if not read_any:
            raise MarvisError(f"cannot read video {source}: no frame could be decoded")
    finally:
        capture.release()


def _video_properties(source: Path) -> tuple[int | None, float]:
    capture = cv2.VideoCapture(str(source))
    count, fps = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), capture.get(cv2.CAP_PROP_FPS)
    capture.release()
    return (count if count > 0 else None), (fps if fps and fps > 0 else 30.0)


def frame_sources(source: Path, split: str = "all") -> list[FrameSource]:
    """The streams of a video file, a folder of images (sorted by name) or a dataset (folder with manifest.json)."""
    if not source.exists():
        raise MarvisError(f"--input {source} does not exist (a video file, a folder of frames or a dataset)")
    if source.is_dir() and (source / "manifest.json").is_file():
        dataset = read_manifest(source)
        sequences = [s for s in dataset.sequences if split == "all" or s.split == split]
        if not sequences:
            raise MarvisError(f"dataset {source} has no {split} sequences")
        return [
            FrameSource(
                name=sequence.id,
                frame_count=len(sequence.frames),
                fps=FOLDER_FPS,
                frames=_image_frames([dataset.path(frame["cam0"]["rgb"]) for frame in sequence.frames]),
                # scored where every frame has a mask: predict needs only cam0's rgb (docs/dataset.md#levels)
                truth=[dataset.path(frame["cam0"]["mask"]) for frame in sequence.frames]
                if all(frame["cam0"].get("mask") for frame in sequence.frames)
                else [],
            )
            for sequence in sequences
        ]
    if source.is_dir():
        paths = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise MarvisError(f"{source} holds no images ({', '.join(IMAGE_SUFFIXES)}) and no manifest.json")
        return [FrameSource("", len(paths), FOLDER_FPS, _image_frames(paths))]
    count, fps = _video_properties(source)
    return [FrameSource("", count, fps, _video_frames(source))]


@dataclass(frozen=True)
class Int8Calibration:
    """What calibrates INT8 for a checkpoint: the train split of `data` (and `scenes`), else the frame pairs kept
    beside it (`frames`), else a model calibrated before and kept in the INT8 cache; `origin` says which in words,
    None where none is there."""

    origin: str | None
    data: tuple = ()
    scenes: tuple[str, ...] = ()
    frames: str = ""  # the frame pairs kept beside the checkpoint (quantize.write_calibration_frames)
    missing: str = ""  # why there is none, and how to get one

    def inputs(self, settings: FeatureSettings, feature_cache: str | Path) -> Sequence[torch.Tensor] | None:
        """The calibration inputs (None: the cached model needs none)."""
        if self.data:
            return dataset_calibration(self.data, settings, feature_cache, "train", self.scenes)
        return FramePairInputs(self.frames, settings) if self.frames else None


def int8_calibration(
    checkpoint: str | Path, model: torch.nn.Module, in_channels: int, payload: dict,
    calibration_data: Sequence[str | Path], int8_cache: str | Path,
) -> Int8Calibration:  # fmt: skip
    """The train split of --calibration-data, else of the checkpoint's own training data where it is on disk, else
    the frame pairs kept beside the checkpoint, else the newest model in `int8_cache` calibrated on real frames for
    this network. Synthetic frames are never used: their INT8 masks are too far from float32's
    (quantize.synthetic_calibration)."""
    trained = payload.get("train_config") or {}
    data = tuple(calibration_data) or tuple(trained.get("data") or ())
    on_disk = bool(data) and all((Path(root) / "manifest.json").is_file() for root in data)
    if calibration_data and not on_disk:
        raise MarvisError(
            f"--calibration-data {', '.join(map(str, calibration_data))}: no manifest.json there; "
            f"give --calibration-data DATASET (a dataset root whose train split calibrates int8)"
        )
    if on_disk:
        scenes = () if calibration_data else tuple(trained.get("scenes") or ())
        return Int8Calibration(f"the train split of {', '.join(map(str, data))}", data, scenes)
    if not {"openvino", "nncf"} <= installed_packages():
        return Int8Calibration(None, missing="it needs the openvino and nncf packages")
    frames = calibration_frames_path(checkpoint)
    if frames.is_file():
        return Int8Calibration(f"{read_calibration_frames(frames)[1]}, kept in {frames}", frames=str(frames))
    cached = cached_int8_model(onnx_bytes(model, in_channels), int8_cache)
    if cached is None:
        recorded = f"its training data {', '.join(map(str, data))} is not on disk" if data else "no training data"
        return Int8Calibration(
            None, missing=f"{recorded} and {int8_cache} holds no INT8 model of it; --calibration-data DATASET once"
        )
    return Int8Calibration(f"{cached[1]} earlier (cached as {cached[0].parent.name})")


class MaskPredictor:
    """Checkpoint (None: the shipped model) -> virtual logits of frame t from BGR frames t-1 and t (any size)."""

    def __init__(
        self,
        checkpoint: str | Path | None,
        device: str = "cpu",
        runtime: str = "torch",
        threads: int = 1,
        precision: str = "default",
        calibration_data: Sequence[str | Path] = (),
        feature_cache: str | Path = "runs/feature_cache",
        int8_cache: str | Path = "runs/int8_cache",
        resolution: tuple[int, int] | None = None,
        log: Callable[[str], None] | None = None,
    ):
        """runtime "auto" chooses one (marvis/deploy/auto.py) and passes its one-line reason to `log` at once."""
        checkpoint = checkpoint_or_shipped(checkpoint)
        model, settings, payload = load_model(checkpoint)
        # A model trained on frames as rendered runs at that size too, not at the camera's: a 7x7 window and the
        # network's receptive field would cover a fifth of the scene on 960x540 frames from a 192x108-trained model.
        self.settings = network_settings(checkpoint, settings, payload, resolution)
        wants_int8 = runtime == "auto" or precision == "int8"
        calibration = (
            int8_calibration(checkpoint, model, self.settings.in_channels, payload, calibration_data, int8_cache)
            if wants_int8
            else Int8Calibration(None)
        )
        self.choice = None
        if runtime == "auto" and precision != "default":
            self.choice = RuntimeChoice("openvino", precision, f"--precision {precision} is OpenVINO's")
        elif runtime == "auto":
            self.choice = choose_runtime(
                cpu_features(), installed_packages(), calibration.origin, resolve_device(device).type,
                calibration.missing,
            )  # fmt: skip
        if self.choice is not None:
            runtime, precision = self.choice.runtime, self.choice.precision
            if log is not None:  # before INT8 calibrates or OpenVINO compiles
                log(self.choice.line())
        int8 = precision == "int8" and runtime == "openvino"  # make_runtime refuses int8 with the other runtimes
        if int8 and calibration.origin is None:
            raise MarvisError(f"--precision int8 calibrates on a dataset's train split: {calibration.missing}")
        self.network = make_runtime(
            runtime,
            model,
            self.settings.in_channels,
            resolve_device(device),
            threads,
            precision,
            calibration.inputs(self.settings, feature_cache) if int8 else None,
            int8_cache if int8 else None,
        )
        if self.settings.flow == "ground_truth":
            warnings.warn(
                f"{checkpoint} was trained on the renderer's ground-truth flow, which a video does not have; "
                f"predicting with DIS ({self.settings.dis_preset}) flow instead",
                stacklevel=2,
            )
        self.extractor = FeatureExtractor(self.settings)
        if self.settings.resolution is not None:  # OpenVINO compiles its static model now, not in frame 0's time
            width, height = self.settings.resolution
            self.network(torch.zeros(1, self.settings.in_channels, height, width))

    def network_logits(self, bgr_prev: np.ndarray, bgr_curr: np.ndarray) -> torch.Tensor:
        """1 x 1 x h x w float32 logits at the network's resolution: what `marvis eval` scores."""
        features = self.extractor.pair_features(bgr_prev, bgr_curr)
        return self.network(features_input(features)[None])

    def logits(self, bgr_prev: np.ndarray, bgr_curr: np.ndarray) -> torch.Tensor:
        """H x W float32 logits (virtual where > 0) at the frames' own size."""
        return _at_size(self.network_logits(bgr_prev, bgr_curr), bgr_curr.shape[:2])

    def probability(self, bgr_prev: np.ndarray, bgr_curr: np.ndarray) -> np.ndarray:
        """H x W float32 in [0, 1] at the frames' own size."""
        return torch.sigmoid(self.logits(bgr_prev, bgr_curr)).numpy()

    def mask(self, bgr_prev: np.ndarray, bgr_curr: np.ndarray) -> np.ndarray:
        """H x W bool, True = virtual (probability > 0.5, i.e. logit > 0)."""
        return (self.logits(bgr_prev, bgr_curr) > 0).numpy()

    def prepare(self, frame: np.ndarray) -> "PreparedFrame":
        """`frame` with it at the network's resolution: done once per frame of a stream (about 1 ms at 960x540), on
        the reader thread of `marvis predict`, so that frame t serves as frame t-1 of the next pair unresized."""
        return PreparedFrame(frame, self.extractor.resize(frame))


@dataclass(frozen=True)
class PreparedFrame:
    """A decoded frame (never changed in place) and it at the network's resolution (MaskPredictor.prepare)."""

    frame: np.ndarray
    small: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        return self.frame.shape


def _at_size(logits: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """H x W logits of the 1 x 1 x h x w network logits, bilinearly resized to `size` (H, W) where they differ."""
    if logits.shape[-2:] != size:
        logits = F.interpolate(logits, size=size, mode="bilinear", align_corners=False)
    return logits[0, 0]


def overlay(frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
    tinted = frame.astype(np.float32)
    tinted[mask] = 0.5 * tinted[mask] + 0.5 * OVERLAY_COLOUR_BGR
    return tinted.astype(np.uint8)


class Progress:
    """One self-overwriting stderr line, frames done (of how many) and frames per second; only on a terminal."""

    def __init__(self, total: int | None, enabled: bool):
        self.total, self.enabled, self.done = total, enabled, 0
        self.start, self.cpu_start = time.perf_counter(), time.process_time()
        self.warm = None  # when frame WARM_UP_FRAMES was done

    def advance(self) -> None:
        self.done += 1
        if self.done == WARM_UP_FRAMES:
            self.warm = time.perf_counter()
        if not self.enabled:
            return
        if self.total:
            filled = round(20 * self.done / self.total)
            line = f"[{'#' * filled}{'.' * (20 - filled)}] {self.done}/{self.total} frames"
        else:
            line = f"{self.done} frames"
        print(f"\rmarvis predict {line}, {self.fps:.1f} FPS", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled:
            print(file=sys.stderr)

    @property
    def fps(self) -> float:
        return self.done / max(time.perf_counter() - self.start, 1e-9)

    @property
    def cpu_fps(self) -> float:
        return self.done / max(time.process_time() - self.cpu_start, 1e-9)

    @property
    def steady_fps(self) -> float | None:
        """Wall-clock FPS after the first WARM_UP_FRAMES (which warm the runtime's kernels and caches up), as
        `marvis bench` leaves its warm-up out; None for a stream shorter than twice that."""
        if self.warm is None or self.done < 2 * WARM_UP_FRAMES:
            return None
        return (self.done - WARM_UP_FRAMES) / max(time.perf_counter() - self.warm, 1e-9)


@dataclass
class PredictionSummary:
    frames: int
    fps: float  # wall clock, the first frame (which compiles OpenVINO's model) included
    iou: float | None  # datasets only: over every predicted frame, against the dataset's masks
    runtime: str = ""  # what ran the network, e.g. "openvino int8"
    cpu_fps: float = 0.0  # in CPU time of the process (every thread), as `marvis bench` times its rows
    steady_fps: float | None = None  # wall clock after the first WARM_UP_FRAMES (Progress.steady_fps)


class OverlayVideo:
    """The tinted frames of every source, one after the other, in one video written to a temporary name."""

    def __init__(self, path: Path, temporary: Path):
        self.path, self.temporary, self.writer, self.size = path, temporary, None, None

    def write(self, frame: np.ndarray, mask: np.ndarray, fps: float) -> None:
        size = frame.shape[1::-1]
        if self.writer is None:
            fourcc = cv2.VideoWriter_fourcc(*("mp4v" if self.path.suffix.lower() == ".mp4" else "MJPG"))
            self.writer, self.size = cv2.VideoWriter(str(self.temporary), fourcc, fps, size), size
            if not self.writer.isOpened():
                raise MarvisError(f"--overlay {self.path}: OpenCV cannot write this video")
        if size != self.size:
            raise MarvisError(
                f"--overlay {self.path}: a frame is {size[0]}x{size[1]}, the video {self.size[0]}x{self.size[1]}"
            )
        self.writer.write(overlay(frame, mask))

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()


def _label(source: Path, stream: FrameSource) -> str:
    return f"{source}: sequence {stream.name}" if stream.name else str(source)


def _first_pair_read(stream: FrameSource, label: str) -> FrameSource:
    """The stream with its first two frames read already, so that an unreadable input, or one of a single frame,
    fails in one line before the runtime is set up (OpenVINO compiling, INT8 calibrating: seconds)."""
    first = list(itertools.islice(stream.frames, 2))
    if len(first) < 2:
        raise _too_short(label)
    return replace(stream, frames=itertools.chain(first, stream.frames))


def _too_short(label: str) -> MarvisError:
    return MarvisError(f"{label} has fewer than two frames; MARVIS needs two consecutive frames for the flow")


def _pairs(source: FrameSource, label: str) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """(index, previous frame, frame) for every frame; frame 0 pairs with frame 1 (the flow 1 -> 0)."""
    first, second = next(source.frames, None), next(source.frames, None)
    if second is None:
        raise _too_short(label)
    yield 0, second, first
    previous = first
    for index, current in enumerate(itertools.chain([second], source.frames), start=1):
        if current.shape != previous.shape:
            raise MarvisError(
                f"{label}: frame {index} is {current.shape[1]}x{current.shape[0]}, unlike the frames before it"
            )
        yield index, previous, current
        previous = current


def predict(
    checkpoint: str | Path | None,
    source: str | Path,
    out: str | Path,
    device: str = "cpu",
    runtime: str = "torch",
    threads: int = 1,
    overlay_path: str | Path | None = None,
    split: str = "all",
    progress: bool = True,
    precision: str = "default",
    calibration_data: Sequence[str | Path] = (),
    resolution: tuple[int, int] | None = None,
    log: Callable[[str], None] | None = None,
    int8_cache: str | Path = "runs/int8_cache",
) -> PredictionSummary:
    """Write OUT/masks/NNNNNN.png (a dataset: OUT/SEQUENCE_ID/masks/NNNNNN.png; 255 = virtual), and the overlay.

    runtime "auto" chooses one (marvis/deploy/auto.py) and passes its one-line reason to `log` before any frame."""
    source, out = Path(source), Path(out)
    overlay_path = None if overlay_path is None else Path(overlay_path)
    if overlay_path is not None and overlay_path.suffix.lower() not in OVERLAY_SUFFIXES:
        raise MarvisError(f"--overlay {overlay_path}: the video must end in {' or '.join(OVERLAY_SUFFIXES)}")
    sources = frame_sources(source, split)
    sources[0] = _first_pair_read(sources[0], _label(source, sources[0]))
    predictor = MaskPredictor(
        checkpoint, device, runtime, threads, precision, calibration_data, int8_cache=int8_cache, resolution=resolution,
        log=log,
    )  # fmt: skip
    total = None if any(s.frame_count is None for s in sources) else sum(s.frame_count for s in sources)
    bar = Progress(total, progress and sys.stderr.isatty())
    counts = PixelCounts()
    try:
        if overlay_path is None:
            _predict_sources(sources, source, out, predictor, None, bar, counts)
        else:
            with atomic_path(overlay_path) as temporary:
                video = OverlayVideo(overlay_path, temporary)
                try:
                    _predict_sources(sources, source, out, predictor, video, bar, counts)
                finally:
                    video.close()
    finally:
        bar.close()
    scored = any(s.truth for s in sources)
    return PredictionSummary(
        bar.done, bar.fps, counts.iou() if scored else None, predictor.network.label, bar.cpu_fps, bar.steady_fps
    )


def _predict_sources(sources, source, out, predictor, video, bar, counts) -> None:
    """Every stream's masks, its frames decoded and resized ahead and its masks made and written behind on threads
    of their own."""
    with MaskWriter() as writer:
        for stream in sources:
            _predict_stream(stream, source, out, predictor, video, bar, counts, writer)


def _predict_stream(stream, source, out, predictor, video, bar, counts, writer) -> None:
    """The network runs here on frames the reader thread prepared; the writer thread finishes each frame."""
    label = _label(source, stream)
    masks_dir = out / stream.name / "masks" if stream.name else out / "masks"
    frames = read_ahead(stream.frames, prepare=predictor.prepare)
    try:
        for index, previous, current in _pairs(replace(stream, frames=frames), label):
            logits = predictor.network_logits(previous.small, current.small)
            truth = stream.truth[index] if stream.truth else None
            finish = FrameFinish(masks_dir / f"{index:06d}.png", current.frame, video, stream.fps, truth, counts)
            writer.submit(finish, logits)
            bar.advance()
    finally:
        frames.close()  # stops the reader thread where a stream ends early, on an error


@dataclass(frozen=True)
class FrameFinish:
    """What follows the network for one frame, on the writer thread, in frame order: the mask at the frame's size,
    its PNG, the overlay video's frame and the pixel counts against the true mask (datasets)."""

    mask_path: Path
    frame: np.ndarray
    video: OverlayVideo | None
    fps: float
    truth: Path | None
    counts: PixelCounts

    def __call__(self, logits: torch.Tensor) -> None:
        mask = (_at_size(logits, self.frame.shape[:2]) > 0).numpy()
        write_png(self.mask_path, mask)
        if self.video is not None:
            self.video.write(self.frame, mask, self.fps)
        if self.truth is not None:
            truth = cv2.imread(str(self.truth), cv2.IMREAD_GRAYSCALE)
            if truth is None:
                raise MarvisError(f"cannot read mask {self.truth}")
            self.counts.update(torch.from_numpy(mask), torch.from_numpy(truth > 127))
