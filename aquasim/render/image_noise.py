"""Sensor noise on the rendered 8-bit colour image (the paper's white and Gaussian noise)."""

from __future__ import annotations

import numpy as np

from aquasim.scene.description import ImageNoise


def add_image_noise(rgb: np.ndarray, noise: ImageNoise, rng: np.random.Generator) -> np.ndarray:
    """rgb plus i.i.d. Gaussian (sigma) and uniform (+-amplitude) noise per pixel and channel, clipped to 8 bits."""
    if noise.gaussian_sigma <= 0 and noise.uniform_amplitude <= 0:
        return rgb
    noisy = rgb.astype(np.float64)
    if noise.gaussian_sigma > 0:
        noisy += rng.normal(0.0, noise.gaussian_sigma, size=rgb.shape)
    if noise.uniform_amplitude > 0:
        noisy += rng.uniform(-noise.uniform_amplitude, noise.uniform_amplitude, size=rgb.shape)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
