"""Floating objects ride the waves: heave and tilt from the water surface under their footprint (pure numpy)."""

from __future__ import annotations

import numpy as np


def surface_height(z_grid: np.ndarray, size_m: float, xy: np.ndarray) -> np.ndarray:
    """Bilinear water height at world xy (k,2) from the displaced grid's z, on its undisplaced (square) layout."""
    n = z_grid.shape[0] - 1
    step = size_m / n
    g = np.clip((np.asarray(xy, float) + size_m / 2) / step, 0, n - 1e-9)
    i0 = np.floor(g).astype(int)
    f = g - i0
    col, row = i0[:, 0], i0[:, 1]  # the grid is indexed [row = y, col = x]
    z00, z01 = z_grid[row, col], z_grid[row, col + 1]
    z10, z11 = z_grid[row + 1, col], z_grid[row + 1, col + 1]
    fx, fy = f[:, 0], f[:, 1]
    return (z00 * (1 - fx) + z01 * fx) * (1 - fy) + (z10 * (1 - fx) + z11 * fx) * fy


def footprint(vertices: np.ndarray, per_axis: int = 3) -> np.ndarray:
    """A per_axis x per_axis grid of xy points over the object's horizontal extent, in its own frame."""
    lo, hi = vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)
    u = np.linspace(0.0, 1.0, per_axis)
    gx, gy = np.meshgrid(lo[0] + u * (hi[0] - lo[0]), lo[1] + u * (hi[1] - lo[1]))
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def float_on_surface(base_pose: np.ndarray, points_xy: np.ndarray, z_grid: np.ndarray, size_m: float) -> np.ndarray:
    """The pose of an object resting on the surface: the least-squares plane through the water heights
    under its footprint gives its heave (at its origin) and its tilt; its heading stays that of base_pose."""
    world_xy = points_xy @ base_pose[:2, :2].T + base_pose[:2, 3]
    heights = surface_height(z_grid, size_m, world_xy)
    offsets = world_xy - base_pose[:2, 3]
    design = np.column_stack([np.ones(len(offsets)), offsets])
    (heave, slope_x, slope_y), *_ = np.linalg.lstsq(design, heights, rcond=None)
    normal = np.array([-slope_x, -slope_y, 1.0])
    normal /= np.linalg.norm(normal)
    pose = base_pose.copy()
    pose[:3, :3] = _rotation_taking_z_to(normal) @ base_pose[:3, :3]
    pose[2, 3] = base_pose[2, 3] + heave
    return pose


def _rotation_taking_z_to(normal: np.ndarray) -> np.ndarray:
    """The smallest rotation that turns +z into normal (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, normal)
    s, c = np.linalg.norm(axis), float(np.dot(z, normal))
    if s < 1e-12:
        return np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K
