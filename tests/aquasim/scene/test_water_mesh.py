"""The water body's two tops, checked on their geometry: closed, covering the square, and sized as promised."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from aquasim.scene.water import adaptive_cells, adaptive_water_body_mesh, water_body_mesh

SIZE, STEP, BOTTOM = 60.0, 0.2, -6.0
CAMERAS = np.array([[4.0, -9.0, 2.0], [4.1, -8.5, 2.0], [-20.0, 25.0, -1.5]])  # the last one under water
ANGLE = 4 / 96  # four pixels of a 192-pixel-wide image with a 90 deg field of view


def _directed_edges(faces) -> Counter:
    return Counter((a, b) for face in faces for a, b in zip(face, (*face[1:], face[0])))


def _signed_area(vertices: np.ndarray, face) -> float:
    x, y = vertices[list(face), 0], vertices[list(face), 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("fine_boxes", [(), [(10.0, 10.0, 12.5, 11.0)]])
def test_the_adaptive_body_is_closed_and_its_top_tiles_the_square(fine_boxes):
    vertices, faces, materials = adaptive_water_body_mesh(SIZE, STEP, BOTTOM, CAMERAS, ANGLE, fine_boxes)
    edges = _directed_edges(faces)
    # Closed and consistently oriented: every edge is used once in each direction, so no crack, no T-junction.
    assert all(count == 1 and edges[(b, a)] == 1 for (a, b), count in edges.items())
    top = [face for face, material in zip(faces, materials) if material == 0]
    areas = np.array([_signed_area(vertices, face) for face in top])
    assert areas.min() > 0  # counter-clockwise from above (facing up), none degenerate
    assert areas.sum() == pytest.approx(SIZE**2, rel=1e-12)
    assert np.all(vertices[np.unique(np.concatenate(top)), 2] == 0.0)  # flat until the Ocean modifier displaces it
    _, grid_faces, grid_materials = water_body_mesh(SIZE, STEP, BOTTOM)
    grid_triangles = sum(len(f) - 2 for f, m in zip(grid_faces, grid_materials) if m == 0)
    assert sum(len(f) - 2 for f in top) < grid_triangles / 3


def test_cells_are_the_grids_near_the_cameras_and_never_wider_than_the_angle():
    rect = adaptive_cells(SIZE, STEP, CAMERAS, ANGLE, [(10.0, 10.0, 12.5, 11.0)])
    lo, hi = rect[:, :2] * STEP - SIZE / 2, rect[:, 2:] * STEP - SIZE / 2
    width = (hi - lo).max(axis=1)
    gap = np.maximum(np.maximum(lo[:, None] - CAMERAS[None, :, :2], CAMERAS[None, :, :2] - hi[:, None]), 0)
    distance = np.sqrt((gap**2).sum(-1) + CAMERAS[None, :, 2] ** 2).min(axis=1)
    coarse = width > STEP + 1e-9
    assert np.all(width[coarse] <= ANGLE * distance[coarse])  # wider than a grid cell only where that is allowed
    assert np.all(width[~coarse] == pytest.approx(STEP))
    # Directly below each camera, and inside the fine box, the cells are the grid's own.
    for x, y in [*CAMERAS[:, :2], (11.0, 10.5), (12.4, 10.9)]:
        inside = np.all((lo <= [x, y]) & ([x, y] < hi), axis=1)
        assert inside.sum() == 1 and width[inside][0] == pytest.approx(STEP), (x, y)
    # and far from them they grow
    assert len(rect) < (SIZE / STEP) ** 2 / 3
    assert width.max() >= 8 * STEP


def test_fine_cells_are_the_grids_vertices_and_faces():
    """Where the adaptive top keeps the grid's step its quads are the grid's, vertex for vertex (bit-identical)."""
    vertices, faces, materials = adaptive_water_body_mesh(SIZE, STEP, BOTTOM, CAMERAS, ANGLE)
    grid_vertices, grid_faces, grid_materials = water_body_mesh(SIZE, STEP, BOTTOM)
    grid_quads = {tuple(map(tuple, grid_vertices[list(f)])) for f, m in zip(grid_faces, grid_materials) if m == 0}
    quads = [tuple(map(tuple, vertices[list(f)])) for f, m in zip(faces, materials) if m == 0 and len(f) == 4]
    fine = [q for q in quads if abs(q[1][0] - q[0][0] - STEP) < 1e-9]
    assert len(fine) > 1000 and all(q in grid_quads for q in fine)
