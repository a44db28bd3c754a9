"""`marvis predict`: a mask per frame of a video or a frame directory, and an overlay, streamed.

Frames are read one at a time and only the previous one is kept, so a long video never fills
memory. Frame t's mask comes from frame t (gray or RGB, as the checkpoint was trained) and the LME
of the gray flow t-1 -> t, as in training; frame
0 has no predecessor and uses the flow 1 -> 0 instead (the LME does not depend on the flow's sign:
magnitudes are kept and reversing every vector maps the angle sectors onto each other).
Frames are resized to the checkpoint's training resolution for the network and the probabilities
resized back, so any frame size works. On CUDA the network runs there under mixed
precision (marvis/device.py); flow (OpenCV) and LME stay on the CPU, as in the feature cache.
"""

import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from marvis.checkpoint import load_model
from marvis.data import FeatureExtractor, network_input
from marvis.device import autocast, prepare_network, resolve_device, to_device
from marvis.errors import MarvisError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
OVERLAY_COLOUR_BGR = np.array([0, 0, 255], dtype=np.float32)  # virtual pixels tinted red


def read_frames(source: Path) -> Iterator[np.ndarray]:
    """BGR frames of a video file or of the images in a directory (sorted by name), one at a time."""
    if source.is_dir():
        paths = sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not paths:
            raise MarvisError(f"{source} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        for path in paths:
            frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if frame is None:
                raise MarvisError(f"cannot read image {path}")
            yield frame
        return
    capture = cv2.VideoCapture(str(source))
    if not source.is_file() or not capture.isOpened():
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


def video_fps(source: Path) -> float:
    capture = cv2.VideoCapture(str(source))
    fps = capture.get(cv2.CAP_PROP_FPS)
    capture.release()
    return fps if fps and fps > 0 else 30.0


class MaskPredictor:
    """Checkpoint -> virtual probability of frame t from BGR frames t-1 and t (any size)."""

    def __init__(self, checkpoint: str | Path, device: str = "cpu"):
        self.device = resolve_device(device)
        model, self.settings, _ = load_model(checkpoint)
        self.model = prepare_network(model, self.device)
        if self.settings.flow == "ground_truth":
            warnings.warn(
                f"{checkpoint} was trained on the renderer's ground-truth flow, which a video does not have; "
                f"predicting with DIS ({self.settings.dis_preset}) flow instead",
                stacklevel=2,
            )
        self.extractor = FeatureExtractor(self.settings)

    @torch.no_grad()
    def probability(self, bgr_prev: np.ndarray, bgr_curr: np.ndarray) -> np.ndarray:
        """H x W float32 in [0, 1] at the frames' own size."""
        height, width = bgr_curr.shape[:2]
        prev, curr = self.extractor.resize(bgr_prev), self.extractor.resize(bgr_curr)
        gray_prev, gray_curr = (cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) for frame in (prev, curr))
        lme = self.extractor.lme_of(gray_prev, gray_curr)
        x = network_input(self.extractor.network_image(curr), lme)[None]
        with autocast(self.device):
            logits = self.model(to_device(x, self.device)).float()
        if logits.shape[-2:] != (height, width):
            logits = F.interpolate(logits, size=(height, width), mode="bilinear", align_corners=False)
        return torch.sigmoid(logits)[0, 0].cpu().numpy()


def overlay(frame: np.ndarray, mask: np.ndarray) -> np.ndarray:
    tinted = frame.astype(np.float32)
    tinted[mask] = 0.5 * tinted[mask] + 0.5 * OVERLAY_COLOUR_BGR
    return tinted.astype(np.uint8)


class PredictionWriter:
    """Writes each frame's mask and overlay as it comes: PNGs, and for a video input an overlay video."""

    def __init__(self, out: Path, overlay_fps: float | None):
        self.out, self.overlay_fps, self.video = out, overlay_fps, None
        (out / "masks").mkdir(parents=True, exist_ok=True)
        if overlay_fps is None:
            (out / "overlay").mkdir(exist_ok=True)

    def write(self, index: int, frame: np.ndarray, probability: np.ndarray) -> None:
        mask = probability > 0.5
        cv2.imwrite(str(self.out / "masks" / f"{index:06d}.png"), mask.astype(np.uint8) * 255)
        tinted = overlay(frame, mask)
        if self.overlay_fps is None:
            cv2.imwrite(str(self.out / "overlay" / f"{index:06d}.png"), tinted)
            return
        if self.video is None:
            height, width = frame.shape[:2]
            fourcc = cv2.VideoWriter_fourcc(*"mp4v")
            self.video = cv2.VideoWriter(str(self.out / "overlay.mp4"), fourcc, self.overlay_fps, (width, height))
        self.video.write(tinted)

    def close(self) -> None:
        if self.video is not None:
            self.video.release()


def predict(checkpoint: str | Path, source: str | Path, out: str | Path, device: str = "cpu") -> int:
    """Write out/masks/NNNNNN.png (255 = virtual) and the overlay (overlay.mp4 for a video, else overlay/).

    Returns the number of frames.
    """
    source, out = Path(source), Path(out)
    predictor = MaskPredictor(checkpoint, device)
    frames = read_frames(source)
    first_frame = previous_frame = next(frames)
    writer = PredictionWriter(out, None if source.is_dir() else video_fps(source))
    count = 1
    try:
        for frame in frames:
            if frame.shape != previous_frame.shape:
                raise MarvisError(
                    f"{source}: frame {count} is {frame.shape[1]}x{frame.shape[0]}, unlike the frames before it"
                )
            if count == 1:
                writer.write(0, first_frame, predictor.probability(frame, first_frame))
            writer.write(count, frame, predictor.probability(previous_frame, frame))
            previous_frame, count = frame, count + 1
    finally:
        writer.close()
    if count == 1:
        raise MarvisError(f"{source} has a single frame; MARVIS needs two consecutive frames for the flow")
    return count
