"""Pinhole intrinsics, the stereo rig and its lenses, and the OpenCV <-> Blender camera conventions.

Everything written out uses OpenCV camera frames (x right, y down, z forward)
with pixel centres at integer coordinates. Blender cameras look along their
local -z with +y up; the two differ by a rotation of pi about x. A lens is
OpenCV's radial-tangential model [k1, k2, p1, p2]; all zero is a pinhole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aquasim.errors import AquaSimError

#: Maps OpenCV camera coordinates to Blender camera coordinates (and back: it is its own inverse).
CV_TO_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0, 1.0])
#: Radial-tangential coefficients [k1, k2, p1, p2] of a lens that does not distort.
PINHOLE = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera with square pixels, as Blender renders it with sensor_fit='HORIZONTAL'."""

    width: int
    height: int
    horizontal_fov_rad: float
    sensor_width_mm: float = 36.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise AquaSimError(f"resolution {self.width}x{self.height}: width and height must be positive")
        if not 0.0 < self.horizontal_fov_rad < math.pi:
            raise AquaSimError(
                f"field of view {math.degrees(self.horizontal_fov_rad):.3g} deg: allowed is between 0 and 180 deg"
            )

    @property
    def focal_mm(self) -> float:
        """Blender's camera.lens for this field of view and sensor width."""
        return self.sensor_width_mm / (2.0 * math.tan(self.horizontal_fov_rad / 2.0))

    @property
    def fx(self) -> float:
        return self.focal_mm / self.sensor_width_mm * self.width

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix; the principal point is the image centre in OpenCV's pixel-centre convention."""
        f = self.fx
        return np.array([[f, 0.0, (self.width - 1) / 2.0], [0.0, f, (self.height - 1) / 2.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class StereoRig:
    """Two rectified cameras with the same intrinsics, each with its own lens; cam1 sits baseline_m along +x of cam0.

    distortion holds cam0's and cam1's radial-tangential coefficients [k1, k2, p1, p2] (OpenCV's convention).
    """

    intrinsics: Intrinsics
    baseline_m: float = 0.12
    distortion: tuple[tuple[float, ...], tuple[float, ...]] = (PINHOLE, PINHOLE)

    def __post_init__(self) -> None:
        if not self.baseline_m > 0.0:
            raise AquaSimError(f"baseline {self.baseline_m} m: must be positive")
        if len(self.distortion) != 2 or not all(
            len(d) == 4 and all(isinstance(v, float) and math.isfinite(v) for v in d) for d in self.distortion
        ):
            raise AquaSimError(
                f"lens distortion {self.distortion!r}: expected two lists of four finite "
                "floats [k1, k2, p1, p2], one per camera"
            )

    @property
    def T_cam1_cam0(self) -> np.ndarray:
        """Maps points in cam0 coordinates into cam1 coordinates."""
        T = np.eye(4)
        T[0, 3] = -self.baseline_m
        return T

    @property
    def is_pinhole(self) -> bool:
        return not any(any(d) for d in self.distortion)

    def calibration(self) -> dict:
        """The calibration block of the manifest (plain lists, JSON-able); D0 and D1 only for a distorting lens."""
        K = self.intrinsics.K
        block = {
            "K0": K.tolist(),
            "K1": K.tolist(),
            "T_cam1_cam0": self.T_cam1_cam0.tolist(),
            "baseline_m": float(self.baseline_m),
            "resolution": [self.intrinsics.width, self.intrinsics.height],
            "distortion_model": "radtan",
        }
        if not self.is_pinhole:
            block |= {"D0": list(self.distortion[0]), "D1": list(self.distortion[1])}
        return block


def parse_resolution(text: str) -> tuple[int, int]:
    """'960x540' -> (960, 540), with a message that says what is allowed."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise AquaSimError(f"--resolution {text!r}: expected WIDTHxHEIGHT with positive integers, e.g. 960x540")
    width, height = int(parts[0]), int(parts[1])
    if not (8 <= width <= 8192 and 8 <= height <= 8192):
        raise AquaSimError(f"--resolution {text!r}: width and height must be between 8 and 8192 pixels")
    return width, height


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_cam (OpenCV camera frame) of a camera at eye looking at target, image 'up' towards up."""
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, float)
    if abs(np.dot(z, up)) > 1.0 - 1e-9:
        up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def project(K: np.ndarray, T_world_cam: np.ndarray, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N,2) and camera depths (N,) of world points."""
    T_cam_world = np.linalg.inv(T_world_cam)
    pts = np.asarray(points_world, float).reshape(-1, 3)
    cam = pts @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    uvw = cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3], cam[:, 2]


def pixel_rays(K: np.ndarray, T_world_cam: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) and world directions (H,W,3) through every pixel centre; direction has camera z = 1."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    d_cam = pix @ np.linalg.inv(K).T
    return T_world_cam[:3, 3].copy(), d_cam @ T_world_cam[:3, :3].T
