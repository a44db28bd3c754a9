"""The closed mesh of a water body (pure numpy, so its topology is testable without Blender)."""

from __future__ import annotations

import math

import numpy as np


def water_body_mesh(size_m: float, step_m: float, bottom_m: float):
    """Vertices, faces and per-face material (0 interface, 1 closing) of a closed water body.

    The top is a grid at z = 0; the sides hang from the grid's border ring to a
    ring at bottom_m; the bottom is a fan, so it stays valid however the Ocean
    modifier displaces the rings.
    """
    n = max(2, int(math.ceil(size_m / step_m)))
    coords = np.linspace(-size_m / 2, size_m / 2, n + 1)
    gx, gy = np.meshgrid(coords, coords, indexing="xy")
    top = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)  # idx[row=y, col=x]
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    faces = [tuple(q) for q in quads]
    materials = [0] * len(faces)
    # Border ring of the top grid, counter-clockwise seen from above.
    ring = np.concatenate([idx[0, :-1], idx[:-1, -1], idx[-1, :0:-1], idx[:0:-1, 0]])
    base = len(top)
    bottom = top[ring].copy()
    bottom[:, 2] = bottom_m
    centre = base + len(ring)
    for k in range(len(ring)):
        a, b = ring[k], ring[(k + 1) % len(ring)]
        faces.append((b, a, base + k, base + (k + 1) % len(ring)))  # outward-facing side quad
        faces.append((centre, base + (k + 1) % len(ring), base + k))  # downward-facing bottom fan
        materials += [1, 1]
    vertices = np.concatenate([top, bottom, [[0.0, 0.0, bottom_m]]])
    return vertices, faces, materials
