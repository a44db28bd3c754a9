"""A shore on real renders: its labels and depth against rays cast at its mesh and the calm water plane."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import pixel_rays
from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water
from aquasim.scene.shore import Shore, shore_objects
from tests.analytic import HorizontalRect, _first_hit, boundary_band
from tests.aquasim.helpers import intrinsics, read_frame, render_colour, still
from tests.mesh_rays import hit_mesh

pytestmark = pytest.mark.render
SETTINGS = RenderSettings(width=96, height=54, samples=8, denoise=True, max_bounces=2, transmission_bounces=2)


@pytest.mark.parametrize(
    "eye, target, in_view",
    [
        ((0.0, 0.0, 2.0), (12.0, 3.0, 0.5), {INTERFACE_ID, 2, 3}),  # water, the bank and its trees
        ((0.0, 0.0, -1.5), (12.0, -2.0, 0.5), {INTERFACE_ID, 2}),  # the surface from below and the bank's front
    ],
    ids=["above", "below"],
)
def test_a_shore_is_labelled_where_its_mesh_is_first_hit_and_seen_through_the_surface_as_virtual(
    render_scene, eye, target, in_view
):
    water = Water(size_m=40.0, bottom_m=-5.0, grid_step_m=1.0)  # calm: the interface is z = 0
    shore = Shore(
        kind="bank",
        distance_m=12.0,
        span_rad=math.radians(140.0),
        bearing_rad=0.1,
        height_m=1.5,
        slope=0.3,
        width_m=12.0,
        trees=8,
        seed=3,
    )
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


def _blocks(rgb: np.ndarray, size: int = 6) -> np.ndarray:
    h, w = rgb.shape[0] // size * size, rgb.shape[1] // size * size
    return rgb[:h, :w].astype(float).reshape(h // size, size, w // size, size, 3).mean(axis=(1, 3))


def test_every_shore_key_changes_the_image_beyond_render_noise():
    """Each key against the seed-to-seed difference of 6x6 block means at the same settings."""
    base = Shore(
        kind="bank",
        distance_m=14.0,
        span_rad=math.radians(120.0),
        height_m=1.5,
        slope=0.3,
        width_m=15.0,
        ground="grass",
        trees=4,
        buildings=0,
        seed=5,
    )
    intr = intrinsics(SETTINGS.width, SETTINGS.height)
    poses = still((0.0, 0.0, 1.5), (14.0, 0.0, 1.0))
    water = Water(size_m=40.0, bottom_m=-5.0, grid_step_m=1.0)

    def image(shore: Shore, name: str, seed: int = 7) -> np.ndarray:
        desc = SceneDescription(
            name,
            seed,
            30.0,
            intr,
            poses,
            water=water,
            floor=Floor(depth_m=4.0),
            objects=shore_objects(shore, 2, floor_depth_m=4.0),
        )
        return _blocks(render_colour(desc, SETTINGS))

    reference = image(base, "base")
    noise = np.abs(reference - image(base, "base_seed", seed=8)).mean()
    changes = {
        "kind": dict(kind="quay"),
        "distance_m": dict(distance_m=9.0),
        "span_deg": dict(span_rad=0.3),
        "height_m": dict(height_m=4.0),
        "slope": dict(slope=0.08),
        "width_m": dict(width_m=3.0),
        "ground": dict(ground="sand"),
        "trees": dict(trees=25),
        "buildings": dict(buildings=6),
    }
    for key, change in changes.items():
        difference = np.abs(reference - image(replace(base, **change), key)).mean()
        assert difference > 3 * noise + 0.5, (key, difference, noise)
