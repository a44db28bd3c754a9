"""Sun caustics under a wavy surface: where the waves focus sunlight on the floor, as a map of the surface.

A path tracer finds the floor's sunlit caustics only through paths floor -> refracting surface -> sun, which
next event estimation cannot sample (the sun is nearly a point seen through a specular interface) and
Cycles' manifold next event estimation does not solve inside the water's volume. So AquaSim traces the sun's
rays itself, through the very surface that Cycles renders: each ray refracts (Snell) at the displaced grid
with its interpolated vertex normal, lands on the floor plane, and the landed rays' density against flat
water's is the caustic factor (1 on average, above 1 where crests focus, below where troughs spread).

The renderer lets shadow rays pass the interface as if it were not there (see build.py); the factor is
stored where such a straight shadow ray from the floor towards the sun meets the surface, so multiplying
the shadow ray's transparency by it lights the floor with the caustic pattern. Shadow rays from the
turbid water's volume pass the same map, but its pattern averages out along camera rays: no light shafts show.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: The map's cells per cell of the water's grid along each axis: caustic lines are finer than the waves' grid.
MAP_CELLS_PER_GRID_CELL = 2
#: Rays traced per map cell along each axis: the map's density estimate counts RAYS_PER_MAP_CELL**2 per cell.
RAYS_PER_MAP_CELL = 2


def caustic_map(
    points: np.ndarray, to_sun: np.ndarray, ior: float, floor_depth_m: float, size_m: float, sun_angle_rad: float = 0.0
) -> np.ndarray:
    """Caustic factor on a grid MAP_CELLS_PER_GRID_CELL times as fine as the water's rest grid, (2n + 1) x (2n + 1)
    points (row = y, col = x) spanning -size/2 .. size/2 on x and y.

    points: the displaced top grid, (n + 1) x (n + 1) x 3 in metres, rest position -size/2 .. size/2 on x and y
    (row = y), z up, still water at z = 0; to_sun: unit vector towards the sun (z > 0); floor at z = -floor_depth_m.
    Entry [r, c] is the factor for a shadow ray that meets the surface above map point (x_c, y_r): the floor's
    irradiance at the foot of that ray over flat water's. The sun's disc (sun_angle_rad across) blurs the
    pattern as it does a real caustic; a few cells of density noise are smoothed out as well.
    """
    points = np.asarray(points, dtype=np.float64)
    to_sun = np.asarray(to_sun, dtype=np.float64)
    if points.ndim != 3 or points.shape[0] != points.shape[1] or points.shape[2] != 3 or points.shape[0] < 3:
        raise ValueError(f"points must be an (n + 1) x (n + 1) x 3 grid with n >= 2, got {points.shape}")
    if not (to_sun.shape == (3,) and to_sun[2] > 0.0):
        raise ValueError(f"to_sun must be a 3-vector pointing up (z > 0), got {to_sun}")
    if not (ior > 1.0 and floor_depth_m > 0.0 and size_m > 0.0):
        raise ValueError(f"need ior > 1, floor_depth_m > 0 and size_m > 0, got {ior}, {floor_depth_m}, {size_m}")
    cells = (points.shape[0] - 1) * MAP_CELLS_PER_GRID_CELL
    step = size_m / cells
    to_sun = to_sun / np.linalg.norm(to_sun)
    # Flat water lands RAYS_PER_MAP_CELL**2 rays of flux to_sun.z on every cell that its shifted grid covers.
    flat_shift = _still_water_landing(to_sun, ior, floor_depth_m) / step
    factor = _landed_flux(points, to_sun, ior, floor_depth_m, size_m) / (RAYS_PER_MAP_CELL**2 * to_sun[2])
    # Cells within one of the grid's shifted edge would need rays from outside it: no pattern there.
    index = np.arange(cells + 1)
    covered_x, covered_y = ((index - shift >= 1) & (index - shift <= cells - 1) for shift in flat_shift)
    factor[~(covered_y[:, None] & covered_x[None, :])] = 1.0
    blur_cells = max(floor_depth_m * math.tan(sun_angle_rad / 2) / step, 0.7)
    return cv2.GaussianBlur(factor.astype(np.float32), (0, 0), blur_cells, borderType=cv2.BORDER_REPLICATE)


def _still_water_landing(to_sun: np.ndarray, ior: float, floor_depth_m: float) -> np.ndarray:
    """x and y (metres) from a ray's entry into still water to where its floor point's shadow ray leaves it."""
    direction = _refract(-to_sun, np.array([0.0, 0.0, 1.0]), 1.0 / ior)
    return floor_depth_m * (direction[:2] / -direction[2] + to_sun[:2] / to_sun[2])


def _landed_flux(points: np.ndarray, to_sun: np.ndarray, ior: float, floor_depth_m: float, size_m: float) -> np.ndarray:
    """Sunlight landed on the floor, binned where its straight shadow ray meets still water (cells of the map)."""
    grid_cells = points.shape[0] - 1
    step = size_m / grid_cells
    # Per vertex: the normal scaled by the surface's area over its rest area, so that its dot product with
    # the sun is the flux the surface there intercepts (chop and slopes facing the sun catch more).
    area_normals = np.cross(np.gradient(points, axis=1), np.gradient(points, axis=0)) / step**2
    rays_per_grid_cell = RAYS_PER_MAP_CELL * MAP_CELLS_PER_GRID_CELL
    fine_points, fine_area_normals = (_refine(a.astype(np.float32), rays_per_grid_cell) for a in (points, area_normals))
    sun = to_sun.astype(np.float32)
    flux = np.maximum(fine_area_normals @ sun, 0.0)
    normals = fine_area_normals / np.linalg.norm(fine_area_normals, axis=-1, keepdims=True)
    direction = _refract(-sun, normals, np.float32(1.0 / ior))
    travel = (-floor_depth_m - fine_points[..., 2]) / direction[..., 2]
    landed = fine_points[..., :2] + travel[..., None] * direction[..., :2]
    # The straight shadow ray from a floor point towards the sun meets still water this far along x and y.
    at_surface = landed + (floor_depth_m * to_sun[:2] / to_sun[2]).astype(np.float32)
    map_step = step / MAP_CELLS_PER_GRID_CELL
    return _bin((at_surface + size_m / 2) / map_step, flux, grid_cells * MAP_CELLS_PER_GRID_CELL + 1)


def _rest_grid(cells: int, size_m: float) -> np.ndarray:
    coords = np.linspace(-size_m / 2, size_m / 2, cells + 1)
    gx, gy = np.meshgrid(coords, coords, indexing="xy")
    return np.stack([gx, gy], axis=-1)


def _refine(grid: np.ndarray, factor: int) -> np.ndarray:
    """Bilinear interpolation of an (n + 1) x (n + 1) x 3 float32 grid at `factor` points per cell and axis
    (the centres of a finer grid's cells), so the rays cover the surface evenly: (n * factor)**2 x 3."""
    cells = grid.shape[0] - 1
    position = ((np.arange(cells * factor) + 0.5) / factor).astype(np.float32)
    map_x, map_y = np.meshgrid(position, position, indexing="xy")
    return cv2.remap(grid, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _refract(incident: np.ndarray, normals: np.ndarray, eta: float) -> np.ndarray:
    """Snell's law in vector form, from air into water (no total internal reflection on this side)."""
    cos_in = -(normals @ incident)
    cos_out = np.sqrt(1.0 - eta**2 * (1.0 - cos_in**2))
    return eta * incident + (eta * cos_in - cos_out)[..., None] * normals


def _bin(positions: np.ndarray, weights: np.ndarray, size: int) -> np.ndarray:
    """Bilinear deposit of the weights at (x, y) positions in cell units onto a size x size grid (row = y): a
    uniform lattice of k x k points per cell, at any offset, fills every cell with exactly k**2 times its weight."""
    x, y, weights = positions[..., 0].ravel(), positions[..., 1].ravel(), weights.ravel()
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    cells = np.zeros(size * size)
    for dx, dy, share in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        cx, cy = x0 + dx, y0 + dy
        inside = (cx >= 0) & (cx < size) & (cy >= 0) & (cy < size)
        cells += np.bincount(cy[inside] * size + cx[inside], weights=(share * weights)[inside], minlength=size * size)
    return cells.reshape(size, size)
