"""The virtual mask on real Blender renders, against an independent ray caster (tests/analytic.py)."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water
from aquasim.scene.objects import make_object
from tests.analytic import Box, HorizontalRect, Sphere, boundary_band, first_hit_labels
from tests.aquasim.helpers import intrinsics, read_frame, still

pytestmark = pytest.mark.render

WATER = Water(size_m=40.0, bottom_m=-10.0, grid_step_m=1.0)  # calm: no waves, the interface is z = 0
FLOOR = Floor(depth_m=6.0)
INTERFACE = HorizontalRect(z=0.0, half_size=20.0, label=INTERFACE_ID)


def _pose(xyz):
    T = np.eye(4)
    T[:3, 3] = xyz
    return T[None]


def sphere(instance_id, centre, radius, medium="floating"):
    return make_object("sphere", instance_id, medium, _pose(centre), np.random.default_rng(0), scale=(radius,) * 3)


def box(instance_id, centre, size, medium="floating"):
    return make_object("box", instance_id, medium, _pose(centre), np.random.default_rng(0), scale=size)


def render_and_truth(render_scene, name, eye, target, objects, surfaces):
    intr = intrinsics()
    poses = still(eye, target)
    desc = SceneDescription(name, 7, 30.0, intr, poses, water=WATER, floor=FLOOR, objects=tuple(objects))
    _, root = render_scene(desc)
    frame = read_frame(root, f"{name}/seq_0000")
    truth, _ = first_hit_labels(intr.K, poses[0, 0], intr.width, intr.height, surfaces)
    return frame, truth


def agreement_off_boundaries(labels, truth):
    keep = ~boundary_band(truth)
    return float(np.mean(labels[keep] == truth[keep]))


def test_underwater_camera_looking_up_sees_only_virtual_surface(render_scene):
    # Looking 20 deg up from 2 m deep: the upper image meets the surface, the lower the floor,
    # and a thin band in between leaves through the (transparent) side of the water body.
    frame, truth = render_and_truth(
        render_scene,
        "up",
        (0, 0, -2.0),
        (0, 5.0, -2.0 + 5.0 * np.tan(np.radians(20))),
        [],
        [INTERFACE, HorizontalRect(-6.0, 19.99, 0)],
    )
    meets_surface = truth == INTERFACE_ID
    assert meets_surface.mean() > 0.4 and (~meets_surface).mean() > 0.1  # both regions really exist
    assert np.all(frame["mask"][meets_surface & ~boundary_band(truth)] == 255)
    assert agreement_off_boundaries(frame["labels"], truth) == 1.0
    assert set(np.unique(frame["mask"])) <= {0, 255}
    np.testing.assert_array_equal(frame["mask"] == 255, frame["labels"] == INTERFACE_ID)


def test_underwater_camera_looking_down_sees_no_virtual_pixel(render_scene):
    frame, _ = render_and_truth(render_scene, "down", (0, 0, -2.0), (0, 0.5, -6.0), [], [])
    assert np.count_nonzero(frame["mask"]) == 0
    assert np.all(frame["labels"] == 0)  # the floor: scenery, real
    centre = frame["depth"][26:28, 47:49].mean()  # the optical axis meets the floor 4 m below, tilted by atan(0.5/4)
    np.testing.assert_allclose(centre, 4.0 / np.cos(np.arctan(0.5 / 4.0)), rtol=0.02)


def test_half_submerged_sphere_from_just_below_the_surface(render_scene):
    ball = sphere(2, (0, 0, 0), 1.0)
    frame, truth = render_and_truth(
        render_scene,
        "half",
        (0, -4.0, -0.3),
        (0, 0, -0.3),
        [ball],
        [INTERFACE, HorizontalRect(-6.0, 19.99, 0), Sphere((0, 0, 0), 1.0, 2)],
    )
    labels = frame["labels"]
    assert (truth == 2).sum() > 100 and (truth == 1).sum() > 100
    assert agreement_off_boundaries(labels, truth) >= 0.995
    # In every image column through the sphere, the row where the real (submerged) part ends and the
    # surface begins is where geometry puts it, to within one pixel.
    for col in range(labels.shape[1]):
        if (truth[:, col] == 2).sum() < 3:
            continue
        top_real_truth = np.flatnonzero(truth[:, col] == 2).min()
        top_real_render = np.flatnonzero(labels[:, col] == 2).min()
        assert abs(int(top_real_render) - int(top_real_truth)) <= 1, col


def test_above_water_camera_sees_virtual_water_and_real_dry_box_top(render_scene):
    crate = box(2, (0, 0, 0), (1.2, 1.2, 1.0))
    frame, truth = render_and_truth(
        render_scene, "crate", (0, -5.0, 3.0), (0, 0, 0), [crate], [INTERFACE, Box((0, 0, 0), (1.2, 1.2, 1.0), 2)]
    )
    labels, mask = frame["labels"], frame["mask"]
    assert agreement_off_boundaries(labels, truth) >= 0.995
    water = (truth == INTERFACE_ID) & ~boundary_band(truth)
    dry = (truth == 2) & ~boundary_band(truth)
    assert water.sum() > 1000 and dry.sum() > 50
    assert np.all(mask[water] == 255) and np.all(mask[dry] == 0)


def test_object_seen_only_through_the_closing_faces_is_real(render_scene):
    # The camera stands in air beside the water body, below its surface level, and looks in through
    # a side face, like at an aquarium: the side face is not the interface.
    ball = sphere(2, (0, -16.0, -2.0), 1.0, medium="below")
    frame, truth = render_and_truth(
        render_scene,
        "side",
        (0, -23.0, -1.0),
        (0, -16.0, -1.5),
        [ball],
        [INTERFACE, HorizontalRect(-6.0, 19.99, 0), Sphere((0, -16.0, -2.0), 1.0, 2)],
    )
    inner = (truth == 2) & ~boundary_band(truth)
    assert inner.sum() > 20
    assert np.all(frame["labels"][inner] == 2) and np.all(frame["mask"][inner] == 0)
    assert agreement_off_boundaries(frame["labels"], truth) >= 0.995
