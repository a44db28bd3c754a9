"""A plain numpy double-loop Local Motion Entropy: the independent truth for the torch layer.

Written straight from Eq. 1 in float64, one pixel and one window at a time; slow on purpose.
"""

import numpy as np


def reference_scale(magnitude: np.ndarray, magnitude_scale: str) -> float:
    """The magnitude that maps to 1, straight from the rule in marvis/nn/lme.py's docstring."""
    width = magnitude.shape[1]
    if magnitude_scale == "max":
        return magnitude.max()
    if magnitude_scale.startswith("px:"):
        return float(magnitude_scale[3:])
    if magnitude_scale.startswith(("width:", "log:")):
        return float(magnitude_scale.split(":")[1]) * width
    return np.percentile(magnitude, float(magnitude_scale[1:]), method="inverted_cdf")


def reference_labels(flow: np.ndarray, bins: int, magnitude_scale: str = "max") -> tuple[np.ndarray, np.ndarray]:
    """Magnitude and angle bins of an H x W x 2 flow, by the rule in docs/marvis.md."""
    u, v = flow[..., 0].astype(np.float64), flow[..., 1].astype(np.float64)
    magnitude = np.hypot(u, v)
    scale = reference_scale(magnitude, magnitude_scale)
    if magnitude_scale.startswith("log:"):
        normalised_magnitude = np.clip(np.log2(1 + 100 * magnitude / scale) / np.log2(101), 0, 1)
    else:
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
    flow: np.ndarray, window: int, bins: int, alpha: float = 0.5, beta: float = 0.5, magnitude_scale: str = "max"
) -> np.ndarray:
    magnitude_labels, angle_labels = reference_labels(flow, bins, magnitude_scale)
    return alpha * reference_window_entropy(magnitude_labels, bins, window) + beta * reference_window_entropy(
        angle_labels, bins, window
    )
