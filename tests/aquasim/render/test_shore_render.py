"""A shore on real renders: its labels and depth against rays cast at its mesh and the calm water plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aquasim.scene.camera import pixel_rays
from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water
from aquasim.scene.shore import Shore, shore_objects
from tests.analytic import HorizontalRect, _first_hit, boundary_band
from tests.aquasim.helpers import intrinsics, read_frame, still
from tests.mesh_rays import hit_mesh

pytestmark = pytest.mark.render


@pytest.mark.parametrize("eye, target, in_view", [
    ((0.0, 0.0, 2.0), (12.0, 3.0, 0.5), {INTERFACE_ID, 2, 3}),  # water, the bank and its trees
    ((0.0, 0.0, -1.5), (12.0, -2.0, 0.5), {INTERFACE_ID, 2}),  # the surface from below and the bank's front
], ids=["above", "below"])
def test_a_shore_is_labelled_where_its_mesh_is_first_hit_and_seen_through_the_surface_as_virtual(
        render_scene, eye, target, in_view):
    water = Water(size_m=40.0, bottom_m=-5.0, grid_step_m=1.0)  # calm: the interface is z = 0
    shore = Shore(kind="bank", distance_m=12.0, span_rad=math.radians(140.0), bearing_rad=0.1, height_m=1.5,
                  slope=0.3, width_m=12.0, trees=8, seed=3)
    objects = shore_objects(shore, 2, floor_depth_m=4.0)
    intr = intrinsics()
    poses = still(eye, target)
    desc = SceneDescription("shore", 7, 30.0, intr, poses, water=water, floor=Floor(depth_m=4.0), objects=objects)
    _, root = render_scene(desc)
    frame = read_frame(root, "shore/seq_0000")

    origin, d = pixel_rays(intr.K, poses[0, 0], intr.width, intr.height)
    truth, depth = _first_hit(origin, d, [HorizontalRect(z=0.0, half_size=20.0, label=INTERFACE_ID)])
    for obj in objects:
        t = hit_mesh(np.broadcast_to(origin, d.shape), d, obj.vertices, obj.faces).reshape(truth.shape)
        closer = np.isfinite(t) & (t < depth)
        truth[closer], depth[closer] = obj.instance_id, t[closer]
    assert set(np.unique(truth)) >= in_view
    keep = ~boundary_band(truth)
    assert np.mean(frame["labels"][keep] == truth[keep]) > 0.995
    np.testing.assert_array_equal(frame["mask"][keep] == 255, truth[keep] == INTERFACE_ID)
    land = keep & (truth >= 2)
    np.testing.assert_allclose(frame["depth"][land], depth[land], rtol=1e-3)
