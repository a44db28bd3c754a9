"""Shorelines as meshes (no Blender): where the land meets the water, what stands on it, and how scenes draw them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aquasim.scene.shore import GROUNDS, Shore, shore_objects
from aquasim.scene.spec import load_scene, sample_scene
from tests.mesh_rays import hit_mesh


def _land(objects):
    return next(o for o in objects if o.category in ("bank", "quay"))


def _ring_height(obj, angle: float, radius: float) -> float:
    """The land's height at (bearing, radius): a vertical ray from far above, down onto the mesh."""
    origin = np.array([[radius * math.cos(angle), radius * math.sin(angle), 500.0]])
    return 500.0 - float(hit_mesh(origin, np.array([[0.0, 0.0, -1.0]]), obj.vertices, obj.faces)[0])


@pytest.mark.parametrize("span_deg", [360.0, 120.0])
def test_a_bank_rises_out_of_the_water_at_its_distance_and_reaches_down_to_the_floor(span_deg):
    shore = Shore(
        kind="bank",
        distance_m=20.0,
        span_rad=math.radians(span_deg),
        bearing_rad=0.3,
        height_m=2.0,
        slope=0.3,
        width_m=25.0,
        seed=4,
    )
    land = _land(shore_objects(shore, 5, floor_depth_m=4.0))
    assert land.instance_id == 5 and land.medium == "above"
    assert land.vertices[:, 2].min() <= -4.0  # the underwater front ends below the floor
    for angle in 0.3 + np.radians(np.linspace(-0.45, 0.45, 7) * span_deg):
        profile = [_ring_height(land, angle, r) for r in (14.0, 19.0, 21.5, 30.0, 40.0)]
        assert profile[0] < profile[1] < 0.0 < profile[2] < profile[3], profile  # under water, then land
        assert 2.0 * 0.6 < profile[4] < 2.0 * 1.3 + 0.01, profile  # levels off at its height, rolling 30 %
        assert abs(profile[2] - profile[3]) < 3.0
    if span_deg < 360:  # outside its span there is only water
        assert math.isnan(_ring_height(land, 0.3 + math.pi, 25.0))


def test_a_quay_is_a_vertical_wall_with_a_flat_top_and_trees_and_buildings_stand_on_the_land():
    shore = Shore(
        kind="quay",
        distance_m=22.0,
        span_rad=math.radians(150.0),
        height_m=1.5,
        width_m=30.0,
        trees=6,
        buildings=5,
        seed=9,
    )
    quay, skyline, trees = shore_objects(shore, 7, floor_depth_m=5.0)
    assert [o.category for o in (quay, skyline, trees)] == ["quay", "skyline", "tree_line"]
    assert [o.instance_id for o in (quay, skyline, trees)] == [7, 8, 9]
    np.testing.assert_allclose(np.unique(np.round(quay.vertices[:, 2], 6)), [-5.3, 1.5])
    names = {m.name for m in quay.materials}
    assert names == {"concrete", "paving"}
    ground = quay.vertices[:, 2].max()
    for obj in (skyline, trees):  # everything stands on the top (sunk into it a little) and rises above it
        radius = np.hypot(*obj.vertices[:, :2].T)
        assert radius.min() > 22.0 * 0.95 and obj.vertices[:, 2].min() >= ground - 1.01
        assert obj.vertices[:, 2].max() > ground + 3.0


def test_shores_are_drawn_per_sequence_from_the_scene_file_and_listed_in_scene_json():
    kinds, grounds = set(), set()
    for seed in range(16):
        desc = sample_scene(load_scene("harbor"), seed, 2, 32, 18)
        again = sample_scene(load_scene("harbor"), seed, 2, 32, 18)
        shore = [o for o in desc.objects if o.category in ("bank", "quay", "skyline", "tree_line")]
        assert [o.summary() for o in desc.objects] == [o.summary() for o in again.objects]
        drawn = desc.parameters["drawn"]["shore"]
        kinds.add(drawn["kind"])
        grounds.add(drawn["ground"])
        assert (drawn["kind"] == "none") == (not shore)
        labels = desc.summary()["labels"]
        assert all(labels[str(o.instance_id)] == o.category for o in shore)
        assert [o.instance_id for o in desc.objects] == list(range(2, 2 + len(desc.objects)))
    assert kinds == {"quay", "bank", "none"} and grounds <= set(GROUNDS) and len(grounds) >= 2
