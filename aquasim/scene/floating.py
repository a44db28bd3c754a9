"""Floating things ride the waves: heave and tilt from the water surface under their footprint (pure numpy).

Floating objects rest on the least-squares plane through the water heights under them; a hull-mounted rig
(aquasim.sensors.trajectory.HullTrajectory) rides the same plane under its hull, frame by frame.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from aquasim.scene.description import SceneDescription
from aquasim.sensors.rotations import matrix_from_quat, quat_from_euler_zyx
from aquasim.sensors.streams import frame_timestamps_ns
from aquasim.sensors.trajectory import HullTrajectory, camera_poses

#: The spacing of the points at which the surface under a hull is read, in grid steps (a fifth: the
#: least-squares plane is then the mean of the surface over the waterplane's area to a millimetre, where
#: half a step left 4 mm on short steep waves), and the most points along its length or beam.
HULL_POINT_SPACING = 0.2
HULL_POINTS_ALONG = 64
#: Fixed-point steps that find where choppy waves carried a point of the surface from (each shrinks the error by
#: the displacement's slope, well under 1 where the surface does not fold over).
CHOPPY_ITERATIONS = 40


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


def displaced_surface_height(grid: np.ndarray, size_m: float, xy: np.ndarray) -> np.ndarray:
    """Water height at world xy (k,2) on the displaced grid: its z (row = y, col = x), or its points' x, y, z,
    whose horizontal motion (choppy waves) is then followed: the rest position that the waves carry to xy is
    found by fixed-point iteration and its height read there, not the height of whatever rests at xy."""
    if grid.ndim == 2:
        return surface_height(grid, size_m, xy)
    rest = np.linspace(-size_m / 2, size_m / 2, grid.shape[0])
    shift_x, shift_y = grid[..., 0] - rest[None, :], grid[..., 1] - rest[:, None]
    xy = np.asarray(xy, float)
    source = xy.copy()
    for _ in range(CHOPPY_ITERATIONS):
        source = xy - np.column_stack(
            [surface_height(shift_x, size_m, source), surface_height(shift_y, size_m, source)]
        )
    return surface_height(grid[..., 2], size_m, source)


def footprint(vertices: np.ndarray, per_axis: int = 3) -> np.ndarray:
    """A per_axis x per_axis grid of xy points over the object's horizontal extent, in its own frame."""
    lo, hi = vertices[:, :2].min(axis=0), vertices[:, :2].max(axis=0)
    u = np.linspace(0.0, 1.0, per_axis)
    gx, gy = np.meshgrid(lo[0] + u * (hi[0] - lo[0]), lo[1] + u * (hi[1] - lo[1]))
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def waterplane(world_xy: np.ndarray, centre_xy: np.ndarray, grid: np.ndarray, size_m: float) -> np.ndarray:
    """(height at centre_xy, slope along x, slope along y) of the least-squares plane through the water heights
    at world_xy (on grid, as displaced_surface_height reads it): the mean surface under a footprint, which waves
    shorter than it leave level."""
    heights = displaced_surface_height(grid, size_m, world_xy)
    design = np.column_stack([np.ones(len(world_xy)), world_xy - centre_xy])
    plane, *_ = np.linalg.lstsq(design, heights, rcond=None)
    return plane


def float_on_surface(base_pose: np.ndarray, points_xy: np.ndarray, z_grid: np.ndarray, size_m: float) -> np.ndarray:
    """The pose of an object resting on the surface: the least-squares plane through the water heights
    under its footprint gives its heave (at its origin) and its tilt; its heading stays that of base_pose."""
    world_xy = points_xy @ base_pose[:2, :2].T + base_pose[:2, 3]
    heave, slope_x, slope_y = waterplane(world_xy, base_pose[:2, 3], z_grid, size_m)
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


def hull_points(trajectory: HullTrajectory, spacing_m: float) -> np.ndarray:
    """(k, 2) points at most spacing_m apart over the hull's waterplane (length along the heading, beam across),
    about its centre."""
    along, across = (
        np.linspace(-0.5, 0.5, 1 + math.ceil(size / spacing_m)) * size
        for size in (trajectory.length_m, trajectory.beam_m)
    )
    u, v = np.meshgrid(along, across)
    c, s = math.cos(trajectory.heading_rad), math.sin(trajectory.heading_rad)
    return np.column_stack([u.ravel() * c - v.ravel() * s, u.ravel() * s + v.ravel() * c])


def ride_hull(trajectory: HullTrajectory, times_s: np.ndarray, grids, size_m: float) -> HullTrajectory:
    """The hull on the water surface grids[i] (the displaced grid, as displaced_surface_height reads it) at
    times_s[i]: each sample puts the hull on the waterplane under its footprint (heave, roll and pitch from the
    plane's height and normal, its heading kept) and the cameras' midpoint depth_m straight under that plane."""
    still = replace(trajectory, sample_times_s=(), height_m=(), roll_rad=(), wave_pitch_rad=())
    centres = still.poses(times_s)[:, :2, 3]
    offset = np.asarray(trajectory.rig_offset_m, float)
    longest = max(trajectory.length_m, trajectory.beam_m)
    step = size_m / (np.shape(grids[0])[0] - 1)
    points = hull_points(trajectory, max(HULL_POINT_SPACING * step, longest / HULL_POINTS_ALONG))
    c, s = math.cos(trajectory.heading_rad), math.sin(trajectory.heading_rad)
    heights, rolls, pitches = [], [], []
    for centre, grid in zip(centres, grids):
        heave, slope_x, slope_y = waterplane(points + centre, centre, np.asarray(grid), size_m)
        normal = np.array([-slope_x, -slope_y, 1.0]) / math.sqrt(slope_x**2 + slope_y**2 + 1.0)
        ahead, left = c * normal[0] + s * normal[1], -s * normal[0] + c * normal[1]  # the normal in the hull's axes
        roll, pitch = math.asin(-left), math.atan2(ahead, normal[2])
        euler = (np.array([roll]), np.array([trajectory.pitch_rad + pitch]), np.array([trajectory.heading_rad]))
        rig = matrix_from_quat(quat_from_euler_zyx(*euler))[0] @ offset
        heights.append(float(heave + slope_x * rig[0] + slope_y * rig[1] - trajectory.depth_m - rig[2]))
        rolls.append(roll)
        pitches.append(pitch)
    times = tuple(float(t) for t in np.asarray(times_s, float))
    return replace(
        trajectory, sample_times_s=times, height_m=tuple(heights), roll_rad=tuple(rolls), wave_pitch_rad=tuple(pitches)
    )


def rides_hull(desc: SceneDescription) -> bool:
    return isinstance(desc.trajectory, HullTrajectory)


def with_hull_on_surface(desc: SceneDescription, grids) -> SceneDescription:
    """desc with its hull rig riding the surface grids[i] at frame i (frames 0 .. n_frames, as cam_poses):
    the trajectory the IMU reads and the cameras' poses both follow the waves."""
    times = frame_timestamps_ns(desc.n_frames + 1, desc.fps) / 1e9
    trajectory = ride_hull(desc.trajectory, times, grids, desc.water.size_m)
    mounts = (np.asarray(desc.parameters["T_cam0_imu"]), np.asarray(desc.parameters["T_cam1_imu"]))
    cam_poses = np.stack([camera_poses(trajectory, T_cam_imu, times) for T_cam_imu in mounts])
    return replace(desc, trajectory=trajectory, cam_poses=cam_poses)
