"""A core-level dataset written the way another tool would write one: numpy and OpenCV only, no aquasim, no marvis.

The layout is the writer's own (SEQUENCE/left, right, masks), not aquasim's, so a reader that finds files by
anything but the manifest fails on it. Each frame's upper part is a textured shore that pans 1 px a frame (real),
its lower part water redrawn every frame (virtual, mask 255); the right view sees the shore DISPARITY_PX further
left. No labels, depth, flow, scene.json, calib.yaml or IMU: the core level, with stereo and timing when asked.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

DISPARITY_PX = 3
FPS = 15
GENERATOR = {"labeltool": "2.3", "command": "labeltool export --format aquasim"}


def _views(rng: np.random.Generator, index: int, width: int, height: int, shore: np.ndarray) -> tuple:
    """(left BGR, right BGR, mask 0/255) of frame `index`."""
    water_row = height // 2
    water = (rng.random((height - water_row, width, 3)) * 255).astype(np.uint8)
    left = shore[:, index + DISPARITY_PX : index + DISPARITY_PX + width].copy()
    right = shore[:, index + 2 * DISPARITY_PX : index + 2 * DISPARITY_PX + width].copy()
    left[water_row:], right[water_row:] = water, np.roll(water, 2, axis=1)
    mask = np.zeros((height, width), np.uint8)
    mask[water_row:] = 255
    return left, right, mask


def _write(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def write_sequence(root: Path, sequence_id: str, split: str, frames: int, size: tuple, seed: int, stereo: bool,
                   timed: bool) -> dict:  # fmt: skip
    """One sequence's files and its manifest entry."""
    width, height = size
    rng = np.random.default_rng(seed)
    shore = cv2.GaussianBlur((rng.random((height, width + frames + 3 * DISPARITY_PX, 3)) * 255).astype(np.uint8),
                             (0, 0), 1.2)  # fmt: skip
    entries = []
    for index in range(frames):
        left, right, mask = _views(rng, index, width, height, shore)
        names = {name: f"{sequence_id}/{name}/{index:06d}.png" for name in ("left", "right", "masks")}
        _write(root / names["left"], left)
        _write(root / names["masks"], mask)
        entry = {"index": index, "cam0": {"rgb": names["left"], "mask": names["masks"]}}
        if stereo:
            _write(root / names["right"], right)
            entry["cam1"] = {"rgb": names["right"]}
        if timed:
            entry["timestamp_ns"] = round(index * 1e9 / FPS)
        entries.append(entry)
    sequence = {"id": sequence_id, "split": split, "resolution": [width, height], "frames": entries}
    if stereo:
        fx = 0.9 * width
        K = [[fx, 0.0, (width - 1) / 2], [0.0, fx, (height - 1) / 2], [0.0, 0.0, 1.0]]
        baseline = 0.1
        T = [[1.0, 0.0, 0.0, -baseline], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
        sequence["calibration"] = {"K0": K, "K1": K, "T_cam1_cam0": T, "baseline_m": baseline}
    if timed:
        sequence["fps"] = FPS
    return sequence


def write_core_dataset(root: Path, splits=("train", "val", "test"), frames: int = 4, size=(64, 36),
                       stereo: bool = True, timed: bool = True) -> Path:  # fmt: skip
    """A dataset root holding one sequence per split (clip_k, seed k) and manifest.json, written last."""
    root = Path(root)
    sequences = [
        write_sequence(root, f"clip_{k}", split, frames, size, k, stereo, timed) for k, split in enumerate(splits)
    ]
    manifest = {
        "format": "aquasim.dataset",
        "version": 1,
        "generator": GENERATOR,
        "classes": {"0": "real", "1": "virtual"},
        "sequences": sequences,
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return root
