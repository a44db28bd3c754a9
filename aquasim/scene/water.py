"""The closed mesh of a water body (pure numpy, so its topology is testable without Blender).

Two tops: the uniform grid, and a camera-adaptive one whose cells are the grid's near the cameras and grow
with distance (a quadtree on the grid's own lattice). Both are flat at z = 0 and the Ocean modifier displaces
every vertex by the wave field at its rest position, so both are samples of one surface; the adaptive top's
fine cells are the grid's very vertices and faces.
"""

from __future__ import annotations

import math

import numpy as np


def _lattice(size_m: float, step_m: float) -> tuple[int, np.ndarray]:
    """Cells per side of the grid and the x (= y) of its lattice lines."""
    n = max(2, int(math.ceil(size_m / step_m)))
    return n, np.linspace(-size_m / 2, size_m / 2, n + 1)


def grid_top_vertices(size_m: float, step_m: float) -> np.ndarray:
    """((n + 1)^2, 3) vertices of the uniform grid's top, row-major (row = y, col = x), at z = 0."""
    _, coords = _lattice(size_m, step_m)
    gx, gy = np.meshgrid(coords, coords, indexing="xy")
    return np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)


def water_body_mesh(size_m: float, step_m: float, bottom_m: float):
    """Vertices, faces and per-face material (0 interface, 1 closing) of a closed water body.

    The top is a grid at z = 0; the sides hang from the grid's border ring to a
    ring at bottom_m; the bottom is a fan, so it stays valid however the Ocean
    modifier displaces the rings.
    """
    n, _ = _lattice(size_m, step_m)
    top = grid_top_vertices(size_m, step_m)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)  # idx[row=y, col=x]
    quads = np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], axis=-1).reshape(-1, 4)
    # Border ring of the top grid, counter-clockwise seen from above.
    ring = np.concatenate([idx[0, :-1], idx[:-1, -1], idx[-1, :0:-1], idx[:0:-1, 0]])
    return _closed_body(top, [tuple(q) for q in quads], ring, bottom_m)


def _closed_body(top: np.ndarray, top_faces: list, ring: np.ndarray, bottom_m: float):
    """The top's faces closed by side quads from its border ring down to bottom_m and a bottom fan."""
    faces = list(top_faces)
    materials = [0] * len(faces)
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


def adaptive_cells(
    size_m: float, step_m: float, viewpoints: np.ndarray, cell_angle_rad: float, fine_boxes=()
) -> np.ndarray:
    """(k, 4) lattice rectangles x0, y0, x1, y1 of the adaptive top's leaves.

    A quadtree over the grid's lattice: a cell is split while it is wider than cell_angle_rad times its distance
    to the nearest viewpoint (so it never spans more than that angle from any camera position) or while it
    overlaps one of the fine_boxes (x0, y0, x1, y1 in metres), which keep the grid's own cells.
    """
    n, _ = _lattice(size_m, step_m)
    step = size_m / n
    level = int(math.ceil(math.log2(n)))
    cells = np.zeros((1, 2), dtype=np.int64)  # cell indices at the current level
    leaves = []
    viewpoints = np.asarray(viewpoints, float).reshape(-1, 3)
    boxes = (np.asarray(fine_boxes, float).reshape(-1, 4) + size_m / 2) / step  # in lattice units
    while len(cells):
        span = 2**level
        rect = np.concatenate([cells * span, np.minimum((cells + 1) * span, n)], axis=1)
        if level == 0:
            leaves.append(rect)
            break
        split = _too_coarse(rect, step, viewpoints, cell_angle_rad, size_m) | _overlaps(rect, boxes)
        leaves.append(rect[~split])
        children = (cells[split, None, :] * 2 + np.array([[0, 0], [1, 0], [0, 1], [1, 1]])).reshape(-1, 2)
        level -= 1
        cells = children[np.all(children * 2**level < n, axis=1)]
    return np.concatenate(leaves)


def _too_coarse(rect: np.ndarray, step: float, viewpoints: np.ndarray, cell_angle_rad: float, size_m: float):
    """Whether each rectangle is wider than cell_angle_rad at its distance from the nearest viewpoint."""
    lo, hi = rect[:, None, :2] * step - size_m / 2, rect[:, None, 2:] * step - size_m / 2
    xy = viewpoints[None, :, :2]
    gap = np.maximum(np.maximum(lo - xy, xy - hi), 0.0)  # per axis, outside the rectangle
    distance = np.sqrt(np.sum(gap**2, axis=-1) + viewpoints[None, :, 2] ** 2).min(axis=1)
    width = (rect[:, 2:] - rect[:, :2]).max(axis=1) * step
    return width > cell_angle_rad * distance


def _overlaps(rect: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    if not len(boxes):
        return np.zeros(len(rect), bool)
    lo, hi = rect[:, None, :2], rect[:, None, 2:]
    return np.any(np.all((lo < boxes[None, :, 2:]) & (hi > boxes[None, :, :2]), axis=-1), axis=1)


def adaptive_water_body_mesh(
    size_m: float,
    step_m: float,
    bottom_m: float,
    viewpoints: np.ndarray,
    cell_angle_rad: float,
    fine_boxes=(),
):
    """water_body_mesh's closed body with the adaptive top of adaptive_cells.

    A leaf whose edges hold no corner of a smaller neighbour is one quad, as in the grid; one that does is a
    fan of triangles from its centre through every such corner, so neighbours share their vertices and the
    displaced surface has no cracks.
    """
    n, coords = _lattice(size_m, step_m)
    rect = adaptive_cells(size_m, step_m, viewpoints, cell_angle_rad, fine_boxes)
    corners = np.concatenate([rect[:, [0, 1]], rect[:, [2, 1]], rect[:, [2, 3]], rect[:, [0, 3]]])
    keys = np.unique(corners[:, 1] * (n + 1) + corners[:, 0])  # y-major: rows of vertices sorted by x
    lattice = np.stack([keys % (n + 1), keys // (n + 1)], axis=1)
    by_column = np.sort(lattice[:, 0] * (n + 1) + lattice[:, 1])  # x-major: columns sorted by y

    def index(x, y):
        return np.searchsorted(keys, y * (n + 1) + x)

    def between(sorted_keys, line, a, b):  # keys on one line strictly between a and b
        lo = np.searchsorted(sorted_keys, line * (n + 1) + a, side="right")
        return lo, np.searchsorted(sorted_keys, line * (n + 1) + b, side="left")

    x0, y0, x1, y1 = rect.T
    edges = [between(keys, y0, x0, x1), between(by_column, x1, y0, y1), between(keys, y1, x0, x1)]
    edges.append(between(by_column, x0, y0, y1))
    hanging = sum(hi - lo for lo, hi in edges)
    quads = np.stack([index(x0, y0), index(x1, y0), index(x1, y1), index(x0, y1)], axis=1)
    faces = [tuple(q) for q in quads[hanging == 0]]
    top = np.stack([coords[lattice[:, 0]], coords[lattice[:, 1]], np.zeros(len(lattice))], axis=1)
    centres = []
    for k in np.flatnonzero(hanging):
        (b0, b1), (r0, r1), (t0, t1), (l0, l1) = ((edge[0][k], edge[1][k]) for edge in edges)
        loop = [index(x0[k], y0[k]), *range(b0, b1), index(x1[k], y0[k])]  # a row's keys are its vertex indices
        loop += [index(x1[k], y) for y in by_column[r0:r1] % (n + 1)] + [index(x1[k], y1[k])]
        loop += [*range(t1 - 1, t0 - 1, -1), index(x0[k], y1[k])]
        loop += [index(x0[k], y) for y in by_column[l0:l1][::-1] % (n + 1)]
        centre = len(top) + len(centres)
        centres.append([(coords[x0[k]] + coords[x1[k]]) / 2, (coords[y0[k]] + coords[y1[k]]) / 2, 0.0])
        faces += [(centre, loop[i], loop[(i + 1) % len(loop)]) for i in range(len(loop))]
    top = np.concatenate([top, np.reshape(centres, (-1, 3))])
    return _closed_body(top, faces, _border_ring(lattice, n), bottom_m)


def _border_ring(lattice: np.ndarray, n: int) -> np.ndarray:
    """Indices of the lattice vertices on the square's border, counter-clockwise seen from above from (0, 0)."""
    x, y = lattice[:, 0], lattice[:, 1]
    sides = [
        (y == 0) & (x < n),
        (x == n) & (y < n),
        (y == n) & (x > 0),
        (x == 0) & (y > 0),
    ]
    along = [x, y, -x, -y]
    return np.concatenate([np.flatnonzero(s)[np.argsort(a[s])] for s, a in zip(sides, along)])
