"""A floating raft sits on the adaptive water surface where that surface is coarse all around it.

At water_cell_pixels = 32 the adaptive cells at the raft's distance are four grid steps wide, except around its
footprint, which keeps the grid's cells. The truth is the uniform grid rendered without the raft: the water seen
around the raft is that grid's, depth for depth, while farther away it is not; and planes through the raft's top
and through the grid's water under its footprint, from the depth pass (as in test_floating_render.py), say that
the raft sits on that water.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water
from aquasim.scene.objects import make_object
from tests.analytic import boundary_band
from tests.aquasim.helpers import intrinsics, read_frame, still
from tests.aquasim.scene.test_floating_render import CENTRE, FRAMES, RAFT, SETTINGS, WAVES, _plane, _points

pytestmark = pytest.mark.render

COARSE = dataclasses.replace(SETTINGS, water_mesh="adaptive", water_cell_pixels=32.0)
GRID = dataclasses.replace(SETTINGS, water_mesh="grid")


GRID_STEP = 0.25


def _under_footprint(frame: dict, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    surface = _points(frame, K, T_world_cam, frame["labels"] == INTERFACE_ID)
    return surface[(np.abs(surface[:, 0]) < RAFT[0] / 2) & (np.abs(surface[:, 1]) < RAFT[1] / 2)]


def test_a_raft_sits_on_the_adaptive_surface_where_it_is_coarse(render_scene):
    intr = intrinsics(SETTINGS.width, SETTINGS.height, fov_deg=60.0)
    poses = still((CENTRE[0], CENTRE[1] - 1.2, 6.0), (*CENTRE, 0.0), frames=FRAMES)
    base = np.eye(4)
    base[:2, 3] = CENTRE
    raft = make_object("box", 2, "floating", base[None], np.random.default_rng(0), scale=RAFT)
    water = Water(size_m=40.0, bottom_m=-8.0, grid_step_m=GRID_STEP, waves=WAVES)
    with_raft = SceneDescription("raft", 1, 30.0, intr, poses, water=water, floor=Floor(depth_m=6.0), objects=(raft,))
    open_water = dataclasses.replace(with_raft, name="open", objects=())
    render_scene(with_raft, COARSE)
    _, root = render_scene(open_water, GRID)
    rows = []
    for index in range(FRAMES):
        T_world_cam = poses[0, index]
        frame = read_frame(root, "raft/seq_0000", index)
        grid = read_frame(root, "open/seq_0000", index)
        top = _points(frame, intr.K, T_world_cam, (frame["labels"] == 2) & ~boundary_band(frame["labels"], 2))
        under = _under_footprint(grid, intr.K, T_world_cam)
        assert len(top) > 300 and len(under) > 300, (len(top), len(under))
        (top_normal, top_height), (surface_normal, surface_height) = _plane(top), _plane(under)
        rows.append((top_height - surface_height, np.degrees(np.arccos(np.clip(top_normal @ surface_normal, -1, 1)))))
        water = (frame["labels"] == INTERFACE_ID) & (grid["labels"] == INTERFACE_ID)
        xy = np.abs(_points(grid, intr.K, T_world_cam, water)[:, :2])
        gap = np.abs(frame["depth"][water] - grid["depth"][water])
        near = np.all(xy < np.array(RAFT[:2]) / 2 + GRID_STEP, axis=1)  # the footprint and one grid step around it
        assert near.sum() > 100 and gap[near].max() < 1e-4, (near.sum(), gap[near].max())
        far = np.all(xy > 2.0, axis=1)
        assert gap[far].max() > 0.005, gap[far].max()  # there the surface really is coarser than the grid
    above, misfit = np.array(rows).T
    # docs/scenes.md's tolerance, as on the grid: within 1 cm of half its height above the water, parallel within 1 deg.
    np.testing.assert_allclose(above, RAFT[2] / 2, atol=0.01)
    assert misfit.max() < 1.0, misfit
