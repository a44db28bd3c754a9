"""Lens distortion of rendered views: an overscanned pinhole render, remapped into the distorted image.

Blender renders pinholes. A radial-tangential lens (OpenCV's k1, k2, p1, p2) is simulated by rendering a
larger pinhole image with the same focal length, whose principal point is shifted by the padding, that
holds the ray of every distorted pixel; each distorted pixel q then takes what the render shows at its
undistorted point p (cv2.undistortPointsIter of q, in the render's pixels): colour interpolated bilinearly,
ids, depth and the virtual source from the nearest render pixel (never blended), and the forward flow
re-expressed in distorted pixels, distort(p + flow(p)) - q. So every layer of a frame is in the same
distorted image, as docs/dataset.md asks; the image noise is added afterwards, to the distorted image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import cv2
import numpy as np

from aquasim.errors import AquaSimError
from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import Intrinsics
from aquasim.scene.description import SceneDescription

#: cv2.undistortPoints' default (5 iterations) is not enough for a strong lens: iterate to convergence.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
#: Largest |distort(undistort(q)) - q| in pixels for a lens to count as invertible across the image.
ROUND_TRIP_TOLERANCE_PX = 1e-3


def undistort_pixels(K: np.ndarray, D, pixels: np.ndarray) -> np.ndarray:
    """(N,2) undistorted normalised coordinates (X/Z, Y/Z) of distorted pixels, iterated to convergence."""
    points = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    return cv2.undistortPointsIter(points, K, np.asarray(D, float), None, None, UNDISTORT_CRITERIA).reshape(-1, 2)


def distort_normalised(K: np.ndarray, D, normalised: np.ndarray) -> np.ndarray:
    """(N,2) distorted pixels of undistorted normalised coordinates: OpenCV's radial-tangential model (what
    cv2.projectPoints computes, here in numpy: 20x faster on a whole image)."""
    x, y = np.asarray(normalised, dtype=np.float64).reshape(-1, 2).T
    k1, k2, p1, p2 = (float(v) for v in D)
    r2 = x * x + y * y
    radial = 1.0 + k1 * r2 + k2 * r2 * r2
    x_d = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    y_d = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([K[0, 0] * x_d + K[0, 1] * y_d + K[0, 2], K[1, 1] * y_d + K[1, 2]], axis=1)


def pixel_grid(width: int, height: int) -> np.ndarray:
    """(H, W, 2) pixel-centre coordinates (u, v)."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.stack([u, v], axis=-1)


@dataclass(frozen=True, eq=False)
class LensRemap:
    """Where each pixel of one camera's distorted image finds its ray in the overscanned pinhole render."""

    K: np.ndarray  # the distorted image's intrinsics
    D: np.ndarray  # its [k1, k2, p1, p2]
    K_render: np.ndarray  # the pinhole render's: the same focal length, the principal point moved by the padding
    source: np.ndarray  # (H, W, 2): the undistorted point p of each distorted pixel, in render pixels

    @cached_property
    def nearest(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, columns) of the render pixel nearest to each p."""
        columns, rows = np.rint(self.source[..., 0]).astype(np.intp), np.rint(self.source[..., 1]).astype(np.intp)
        return rows, columns


def _undistorted_grid(intrinsics: Intrinsics, D, camera: str) -> np.ndarray:
    """(H, W, 2) normalised undistorted coordinates of every distorted pixel; refuses a lens that folds."""
    K, width, height = intrinsics.K, intrinsics.width, intrinsics.height
    grid = pixel_grid(width, height)
    normalised = undistort_pixels(K, D, grid.reshape(-1, 2))
    round_trip = np.abs(distort_normalised(K, D, normalised) - grid.reshape(-1, 2)).max()
    normalised = normalised.reshape(height, width, 2)
    # The inverse map keeps its orientation (a positive Jacobian) wherever the lens does not fold over.
    du, dv = np.diff(normalised, axis=1)[:-1], np.diff(normalised, axis=0)[:, :-1]
    folds = np.any(du[..., 0] * dv[..., 1] - du[..., 1] * dv[..., 0] <= 0) if width > 1 and height > 1 else False
    if not np.isfinite(round_trip) or round_trip > ROUND_TRIP_TOLERANCE_PX or folds:
        raise AquaSimError(
            f"[rig] lens of {camera} [k1, k2, p1, p2] = {[float(v) for v in D]}: not invertible across a "
            f"{width}x{height} image at {math.degrees(intrinsics.horizontal_fov_rad):.4g} deg field of view (it "
            "folds the image over, or OpenCV's iterative undistortion does not converge there); allowed: "
            "smaller |k1|, |k2|, or a narrower field of view"
        )
    return normalised


def lens_remaps(intrinsics: Intrinsics, distortion) -> tuple[Intrinsics, tuple[LensRemap, ...]]:
    """The pinhole render that covers every camera's distorted pixels (both cameras share one, as Blender's
    scene has one resolution), and each camera's remap into it.

    The padding is symmetric, so the render's principal point stays at its centre (what Intrinsics can
    express), and one pixel wider than the furthest ray, so bilinear and nearest lookups stay inside.
    """
    f, cx, cy = intrinsics.fx, intrinsics.K[0, 2], intrinsics.K[1, 2]
    grids = [_undistorted_grid(intrinsics, D, f"cam{c}") for c, D in enumerate(distortion)]
    pad_x = pad_y = 0
    for normalised in grids:
        u, v = normalised[..., 0] * f + cx, normalised[..., 1] * f + cy
        pad_x = max(pad_x, math.ceil(max(-u.min(), u.max() - (intrinsics.width - 1)) + 1.0))
        pad_y = max(pad_y, math.ceil(max(-v.min(), v.max() - (intrinsics.height - 1)) + 1.0))
    width, height = intrinsics.width + 2 * pad_x, intrinsics.height + 2 * pad_y
    render = Intrinsics(width, height, 2.0 * math.atan(width / (2.0 * f)), intrinsics.sensor_width_mm)
    K_render = render.K
    remaps = tuple(
        LensRemap(K=intrinsics.K, D=np.asarray(D, float), K_render=K_render, source=normalised * f + K_render[:2, 2])
        for D, normalised in zip(distortion, grids)
    )
    return render, remaps


def distort_colour(image: np.ndarray, remap: LensRemap) -> np.ndarray:
    """The colour image seen through the lens, interpolated bilinearly from the pinhole render."""
    map_x, map_y = (remap.source[..., i].astype(np.float32) for i in (0, 1))
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def distort_nearest(layer: np.ndarray, remap: LensRemap) -> np.ndarray:
    """A layer of ids or depths seen through the lens: each pixel takes the nearest render pixel's value exactly."""
    return layer[remap.nearest]


def distort_flow(flow: np.ndarray, remap: LensRemap) -> np.ndarray:
    """(H, W, 2) forward flow in distorted pixels from the pinhole render's: distort(p + flow(p)) - q."""
    height, width = remap.source.shape[:2]
    target = remap.source + flow[remap.nearest]
    f, centre = remap.K_render[0, 0], remap.K_render[:2, 2]
    landed = distort_normalised(remap.K, remap.D, ((target - centre) / f).reshape(-1, 2))
    return (landed.reshape(height, width, 2) - pixel_grid(width, height)).astype(np.float32)


def distorted_view(rendered: dict[str, np.ndarray], remap: LensRemap) -> dict[str, np.ndarray]:
    """The pinhole render's arrays (render_view's, with 'flow' from passes.camera_flow in place of 'vector', in the
    render's pixels) -> the same view through the lens, its flow in the distorted image's pixels."""
    out = {
        "rgb": distort_colour(rendered["rgb"], remap),
        "flow": distort_flow(rendered["flow"], remap),
    }
    for name in ("depth", "object_index", "virtual_source"):
        if name in rendered:
            out[name] = distort_nearest(rendered[name], remap)
    return out


def lens_render_setup(
    desc: SceneDescription, settings: RenderSettings
) -> tuple[SceneDescription, RenderSettings, tuple[LensRemap, ...] | None]:
    """What Blender renders for a sequence: the sequence itself for pinholes, else the overscanned pinhole
    (desc and settings with its intrinsics and size) and each camera's remap into the distorted image."""
    if not any(any(D) for D in desc.distortion):
        return desc, settings, None
    render, remaps = lens_remaps(desc.intrinsics, desc.distortion)
    return (replace(desc, intrinsics=render), replace(settings, width=render.width, height=render.height), remaps)
