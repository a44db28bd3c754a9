"""Rotation and rigid-transform helpers, vectorised over a leading time axis.

Quaternions are w-first (w, x, y, z) and Hamilton, as in EuRoC's q_RS.
Euler angles are the z-y-x (yaw, pitch, roll) sequence: R = Rz(yaw) Ry(pitch) Rx(roll).
"""

import numpy as np


def quat_from_euler_zyx(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(N,4) w-first quaternions of Rz(yaw) Ry(pitch) Rx(roll); continuous when the angles are."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """(N,3,3) rotation matrices of (N,4) w-first unit quaternions."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def pose_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(N,4,4) homogeneous transforms from (N,3,3) rotations and (N,3) translations."""
    rotation = np.asarray(rotation, dtype=float)
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4) without a general matrix inverse."""
    T = np.asarray(T, dtype=float)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    return pose_matrix(R_t, -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3]))
