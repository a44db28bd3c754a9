"""A plain numpy double-loop Local Motion Entropy: the independent truth for the torch layer.

Written straight from Eq. 1 in float64, one pixel and one window at a time; slow on purpose.
"""

import numpy as np


def reference_labels(flow: np.ndarray, bins: int, max_magnitude: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude and angle bins of an H x W x 2 flow, by the rule in docs/marvis.md."""
    u, v = flow[..., 0].astype(np.float64), flow[..., 1].astype(np.float64)
    magnitude = np.hypot(u, v)
    scale = magnitude.max() if max_magnitude is None else max_magnitude
    normalised_magnitude = np.clip(magnitude / scale, 0, 1) if scale > 0 else np.zeros_like(magnitude)
    normalised_angle = (np.arctan2(v, u) + np.pi) / (2 * np.pi)
    to_bin = lambda x: np.minimum((x * bins).astype(int), bins - 1)  # noqa: E731
    return to_bin(normalised_magnitude), to_bin(normalised_angle)


def reference_window_entropy(labels: np.ndarray, bins: int, window: int) -> np.ndarray:
    height, width = labels.shape
    half = window // 2
    entropy = np.zeros((height, width))
    for y in range(height):
        for x in range(width):
            patch = labels[max(0, y - half) : y + half + 1, max(0, x - half) : x + half + 1]
            p = np.bincount(patch.ravel(), minlength=bins) / patch.size
            p = p[p > 0]
            entropy[y, x] = -np.sum(p * np.log2(p))
    return entropy


def reference_lme(
    flow: np.ndarray, window: int, bins: int, alpha: float = 0.5, beta: float = 0.5, max_magnitude: float | None = None
) -> np.ndarray:
    magnitude_labels, angle_labels = reference_labels(flow, bins, max_magnitude)
    return alpha * reference_window_entropy(magnitude_labels, bins, window) + beta * reference_window_entropy(
        angle_labels, bins, window
    )
