"""A synthetic frame sequence for speed measurements: no dataset needed."""

import cv2
import numpy as np


def synthetic_sequence(frames: int, width: int, height: int, seed: int = 0) -> list[np.ndarray]:
    """A textured scene panning right by 2 px a frame whose lower half (the 'water') changes at random."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur((rng.random((height, width + 2 * frames)) * 255).astype(np.uint8), (0, 0), 2)
    sequence = []
    for index in range(frames):
        frame = texture[:, 2 * index : 2 * index + width].copy()
        water_rows = height - height // 2
        frame[height // 2 :] = cv2.GaussianBlur((rng.random((water_rows, width)) * 255).astype(np.uint8), (0, 0), 3)
        sequence.append(frame)
    return sequence
