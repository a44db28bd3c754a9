"""Ground-truth passes -> the dataset's labels, mask, depth and flow (pure numpy).

Blender's Object Index pass holds each first hit's pass_index exactly (it is
taken from the first camera sample, never filtered), so labels are a cast,
and the virtual mask is "the first hit is the interface".
"""

from __future__ import annotations

import numpy as np

from aquasim.scene.description import INTERFACE_ID

#: Blender writes this depth (1e10) where a ray hits nothing.
_NO_HIT_DEPTH = 1e9


def labels_from_object_index(object_index: np.ndarray) -> np.ndarray:
    """uint16 instance ids; refuses anything that is not an exact integer (a filtered pass would be)."""
    labels = np.rint(object_index)
    if not np.array_equal(labels, object_index) or labels.min() < 0 or labels.max() > np.iinfo(np.uint16).max:
        raise ValueError("object index pass holds non-integer or out-of-range values: it was filtered")
    return labels.astype(np.uint16)


def virtual_mask(labels: np.ndarray) -> np.ndarray:
    """255 where the camera ray first meets the air-water interface, 0 elsewhere."""
    return np.where(labels == INTERFACE_ID, 255, 0).astype(np.uint8)


def planar_depth(depth: np.ndarray) -> np.ndarray:
    """Camera-z depth in metres, inf where the ray hits nothing."""
    return np.where(depth >= _NO_HIT_DEPTH, np.inf, depth).astype(np.float32)


def forward_flow(vector: np.ndarray) -> np.ndarray:
    """(H,W,2) flow to the next frame in OpenCV pixels (u right, v down) from Blender's Vector pass.

    Measured, not assumed (tests/aquasim/render/test_geometry_render.py): (Z, W) is the
    displacement from a point's position in the next frame back to where it is
    now, in pixels with y pointing up the image; so u = -Z and v = +W.
    """
    return np.stack([-vector[..., 2], vector[..., 3]], axis=-1).astype(np.float32)


def camera_flow(
    vector: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_now: np.ndarray, T_world_next: np.ndarray
):
    """(H,W,2) forward flow in OpenCV pixels: forward_flow of the Vector pass where a ray hits something, and where it
    hits nothing (the sky, at infinity, which the Vector pass leaves at zero) the flow of the camera's rotation alone,
    p' = K R K^-1 p with R taking the camera's axes now to its axes at the next frame (T_world_cam, OpenCV axes)."""
    flow = forward_flow(vector)
    rows, cols = np.nonzero(depth >= _NO_HIT_DEPTH)
    if rows.size:
        rotation = T_world_next[:3, :3].T @ T_world_now[:3, :3]
        pixels = np.stack([cols, rows, np.ones_like(cols)]).astype(np.float64)
        moved = K @ rotation @ np.linalg.solve(K, pixels)
        flow[rows, cols] = (moved[:2] / moved[2] - pixels[:2]).T
    return flow


def virtual_labels(source: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """uint16: at virtual pixels the id of the object their reflection or refraction shows, 0 elsewhere.

    source is the virtual-source render's red channel, in which objects emit their id exactly.
    """
    ids = np.rint(source)
    if not np.allclose(ids, source, atol=1e-3) or ids.min() < 0:
        raise ValueError("virtual-source render holds non-integer ids: light leaked into it")
    return np.where(labels == INTERFACE_ID, ids, 0).astype(np.uint16)
