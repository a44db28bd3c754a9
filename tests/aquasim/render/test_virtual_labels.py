"""virtual_labels: which object a virtual pixel shows, against an analytic reflect-or-refract ray caster."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.contract.files import read_png
from aquasim.render.settings import RenderSettings
from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water
from aquasim.scene.objects import make_object
from tests.analytic import Box, HorizontalRect, Sphere, boundary_band, first_hit_labels, virtual_source_labels
from tests.aquasim.helpers import intrinsics, still

pytestmark = pytest.mark.render

SETTINGS = RenderSettings(width=96, height=54, samples=1, denoise=False, max_bounces=2, transmission_bounces=2)
WATER = Water(size_m=40.0, bottom_m=-10.0, grid_step_m=1.0)
INTERFACE = HorizontalRect(0.0, 20.0, INTERFACE_ID)
FLOOR = HorizontalRect(-6.0, 19.99, 0)


def _placed(category, instance_id, centre, scale, medium):
    pose = np.eye(4)
    pose[:3, 3] = centre
    return make_object(category, instance_id, medium, pose[None], np.random.default_rng(0), scale=scale)


def _render_virtual_labels(render_scene, name, eye, target, objects):
    intr = intrinsics(SETTINGS.width, SETTINGS.height, fov_deg=80.0)
    desc = SceneDescription(
        name, 2, 30.0, intr, still(eye, target), water=WATER, floor=Floor(depth_m=6.0), objects=tuple(objects)
    )
    entry, root = render_scene(desc, SETTINGS, virtual_labels=True)
    files = entry["frames"][0]["cam0"]
    return intr, desc.cam_poses[0, 0], read_png(root / files["virtual_labels"]), read_png(root / files["labels"])


def _agreement(rendered, truth, labels_truth):
    keep = ~boundary_band(truth, 2) & ~boundary_band(labels_truth, 2)
    return float(np.mean(rendered[keep] == truth[keep]))


def test_sphere_above_calm_water_seen_from_below_through_snells_window(render_scene):
    ball = (0.0, 1.5, 2.5)
    intr, T, virtual_labels, labels = _render_virtual_labels(
        render_scene, "snell", (0, 0, -1.5), (0, 1.5, 0), [_placed("sphere", 2, ball, (1.2,) * 3, "flying")]
    )
    surfaces = [Sphere(ball, 1.2, 2), FLOOR]
    truth = virtual_source_labels(intr.K, T, intr.width, intr.height, INTERFACE, surfaces)
    labels_truth, _ = first_hit_labels(intr.K, T, intr.width, intr.height, [INTERFACE, *surfaces])
    assert (truth == 2).sum() > 50  # the sphere really shows through the window
    assert _agreement(virtual_labels, truth, labels_truth) >= 0.99
    assert np.all(virtual_labels[labels != INTERFACE_ID] == 0)  # real pixels carry no source


def test_submerged_box_reflected_by_total_internal_reflection(render_scene):
    crate = (0.0, 2.0, -1.6)
    intr, T, virtual_labels, labels = _render_virtual_labels(
        render_scene, "tir", (0, -6.0, -1.0), (0, 0, -0.4), [_placed("box", 3, crate, (2.0, 2.0, 1.0), "below")]
    )
    surfaces = [Box(crate, (2.0, 2.0, 1.0), 3), FLOOR]
    truth = virtual_source_labels(intr.K, T, intr.width, intr.height, INTERFACE, surfaces)
    labels_truth, _ = first_hit_labels(intr.K, T, intr.width, intr.height, [INTERFACE, *surfaces])
    assert (truth == 3).sum() > 30  # the mirror image of the box is in view
    assert _agreement(virtual_labels, truth, labels_truth) >= 0.99
