"""Floating objects heave and tilt with the surface under their footprint, measured on rendered frames.

The truth comes from renders alone, not from aquasim/scene/floating.py: the depth pass, K and the camera pose
give 3D points (at a virtual pixel, of the interface point the ray hit). The same waves are rendered twice,
with the raft and without it; a plane through the raft's top face in the one and through the water inside its
footprint in the other says where the raft sits and how the surface under it lies, frame by frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aquasim.render.settings import RenderSettings
from aquasim.scene.description import (
    INTERFACE_ID,
    Floor,
    SceneDescription,
    Water,
    Waves,
)
from aquasim.scene.objects import make_object
from tests.analytic import boundary_band
from tests.aquasim.helpers import intrinsics, read_frame, still

pytestmark = pytest.mark.render

SETTINGS = RenderSettings(width=128, height=72, samples=1, denoise=False, max_bounces=1, transmission_bounces=1)
RAFT = (1.6, 1.6, 0.3)  # metres; its origin at its centre, so half of it rides above the surface
CENTRE = np.array([3.0, 2.0])  # off the water's centre, about which Blender's ocean is point-symmetric (flat there)
FRAMES = 4
WAVES = Waves(height_m=0.8, spatial_size_m=40, seed=3, time_scale=4.0)  # long waves moving fast: heave and tilt


def _points(frame: dict, K: np.ndarray, T_world_cam: np.ndarray, where: np.ndarray) -> np.ndarray:
    """World points of the pixels `where`, horizontally about the raft's centre."""
    v, u = np.nonzero(where)
    rays = np.stack([u, v, np.ones_like(u)], axis=1) @ np.linalg.inv(K).T
    world = (rays * frame["depth"][where][:, None]) @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    return world - [*CENTRE, 0.0]


def _plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    """z = a + b x + c y by least squares, refitted without outliers (the raft's visible sides): (normal, a)."""
    keep = np.ones(len(points), bool)
    for _ in range(3):
        design = np.column_stack([np.ones(keep.sum()), points[keep, :2]])
        (a, b, c), *_ = np.linalg.lstsq(design, points[keep, 2], rcond=None)
        residual = np.abs(points[:, 2] - (a + b * points[:, 0] + c * points[:, 1]))
        keep = residual < max(0.01, 3 * np.median(residual[keep]))
    normal = np.array([-b, -c, 1.0])
    return normal / np.linalg.norm(normal), a


def test_a_raft_heaves_and_tilts_with_the_surface_under_its_footprint(render_scene):
    intr = intrinsics(SETTINGS.width, SETTINGS.height, fov_deg=60.0)
    poses = still((CENTRE[0], CENTRE[1] - 1.2, 6.0), (*CENTRE, 0.0), frames=FRAMES)
    base = np.eye(4)
    base[:2, 3] = CENTRE
    raft = make_object("box", 2, "floating", base[None], np.random.default_rng(0), scale=RAFT)
    water = Water(size_m=40.0, bottom_m=-8.0, grid_step_m=0.25, waves=WAVES)
    with_raft = SceneDescription("raft", 1, 30.0, intr, poses, water=water, floor=Floor(depth_m=6.0), objects=(raft,))
    render_scene(with_raft, SETTINGS)
    _, root = render_scene(dataclasses.replace(with_raft, name="open", objects=()), SETTINGS)
    rows = []
    for index in range(FRAMES):
        T_world_cam = poses[0, index]
        frame, open_water = read_frame(root, "raft/seq_0000", index), read_frame(root, "open/seq_0000", index)
        top = _points(frame, intr.K, T_world_cam, (frame["labels"] == 2) & ~boundary_band(frame["labels"], 2))
        surface = _points(open_water, intr.K, T_world_cam, open_water["labels"] == INTERFACE_ID)
        under = surface[(np.abs(surface[:, 0]) < RAFT[0] / 2) & (np.abs(surface[:, 1]) < RAFT[1] / 2)]
        assert len(top) > 300 and len(under) > 300, (len(top), len(under))
        (top_normal, top_height), (surface_normal, surface_height) = _plane(top), _plane(under)
        rows.append(
            (
                top_height - surface_height,
                surface_height,
                np.degrees(np.arccos(surface_normal[2])),
                np.degrees(np.arccos(np.clip(top_normal @ surface_normal, -1, 1))),
            )
        )
    above, heave, tilt, misfit = np.array(rows).T
    # Measured over the 4 frames (128x72, and 192x108 within 0.04 deg): the surface under the footprint heaves 2.8 to
    # 10.3 cm and tilts 2.3 to 3.6 deg; the raft's top stays 15.1 to 15.3 cm above it (half its height: 15 cm) and
    # parallel to it within 0.60 deg (floating.py samples the surface at 3 x 3 points of its undisplaced grid;
    # choppiness moves the real one). 650 to 680 pixels of the top are fitted, 825 to 850 of the water under it.
    assert np.ptp(heave) > 0.05 and tilt.min() > 2.0, (heave, tilt)  # the surface really moves under the raft
    np.testing.assert_allclose(above, RAFT[2] / 2, atol=0.01)
    assert misfit.max() < 1.0, (misfit, tilt)
