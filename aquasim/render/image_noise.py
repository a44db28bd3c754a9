"""What the camera does to the rendered 8-bit colour image: exposure, white balance, a physical sensor's noise
(photon shot noise, read noise, row noise), the paper's Gaussian and uniform noise, and JPEG compression; and
the auto exposure's metering rule, which the renderer applies to the scene-linear image before it is encoded."""

from __future__ import annotations

import cv2
import numpy as np

from aquasim.scene.description import ImageNoise

IDENTITY = ImageNoise()
#: Auto exposure brings a frame's log-average luminance (Reinhard's key of the scene) to middle grey.
MIDDLE_GREY = 0.18
#: Added to every luminance before its log, so that black pixels do not send the log-average to zero.
LOG_FLOOR = 1e-6


def log_average_luminance(linear_rgb: np.ndarray) -> float:
    """exp(mean(log(floor + Y))) of a scene-linear (H, W, 3) image, Y its Rec. 709 luminance: what average
    metering reads; a small bright sky does not darken the water as much as under a plain mean."""
    luminance = linear_rgb[..., :3] @ np.array([0.2126, 0.7152, 0.0722])
    return float(np.exp(np.mean(np.log(LOG_FLOOR + np.maximum(luminance, 0.0)))))


def auto_exposure_ev(luminance: float, limit_ev: float) -> float:
    """The exposure, in stops, that brings a metered log-average luminance to middle grey, within +-limit_ev."""
    return float(np.clip(np.log2(MIDDLE_GREY / max(luminance, LOG_FLOOR)), -limit_ev, limit_ev))


def srgb_to_linear(encoded: np.ndarray) -> np.ndarray:
    return np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(linear: np.ndarray) -> np.ndarray:
    return np.where(linear <= 0.0031308, linear * 12.92, 1.055 * np.power(linear, 1 / 2.4) - 0.055)


def recorded_image(rgb: np.ndarray, noise: ImageNoise, sequence_seed: int, frame: int, camera: int) -> np.ndarray:
    """The image a sequence's camera writes for one rendered view: its noise drawn from its own seed, so a frame
    renders the same bytes whichever worker renders it, in whatever order."""
    return add_image_noise(rgb, noise, np.random.default_rng(np.random.SeedSequence([sequence_seed, 2, frame, camera])))


def add_image_noise(rgb: np.ndarray, noise: ImageNoise, rng: np.random.Generator) -> np.ndarray:
    """The image as the camera records it; with the default ImageNoise, rgb itself.

    The sensor works on linear light: the 8-bit sRGB image is decoded, scaled by exposure and white balance,
    turned into electrons (full_well_e at white), given Poisson shot noise and Gaussian read and row noise,
    and encoded again; Gaussian (sigma) and uniform (+-amplitude) noise are then added in 8-bit levels.
    """
    if noise == IDENTITY:
        return rgb
    image = rgb.astype(np.float64)
    gains = 2.0**noise.exposure_ev * np.asarray(noise.white_balance, float)
    if noise.full_well_e > 0 or np.any(gains != 1.0):
        linear = srgb_to_linear(image / 255.0) * gains
        if noise.full_well_e > 0:
            electrons = rng.poisson(np.clip(linear, 0.0, 1.0) * noise.full_well_e).astype(np.float64)
            electrons += rng.normal(0.0, noise.read_noise_e, size=rgb.shape) if noise.read_noise_e > 0 else 0.0
            if noise.row_noise_e > 0:
                electrons += rng.normal(0.0, noise.row_noise_e, size=(rgb.shape[0], 1, rgb.shape[2]))
            linear = electrons / noise.full_well_e
        image = 255.0 * linear_to_srgb(np.clip(linear, 0.0, 1.0))
    if noise.gaussian_sigma > 0:
        image += rng.normal(0.0, noise.gaussian_sigma, size=rgb.shape)
    if noise.uniform_amplitude > 0:
        image += rng.uniform(-noise.uniform_amplitude, noise.uniform_amplitude, size=rgb.shape)
    out = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    if noise.jpeg_quality > 0:
        ok, encoded = cv2.imencode(
            ".jpg", np.ascontiguousarray(out[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(noise.jpeg_quality)]
        )
        out = cv2.imdecode(encoded, cv2.IMREAD_COLOR)[..., ::-1].copy()
    return out
