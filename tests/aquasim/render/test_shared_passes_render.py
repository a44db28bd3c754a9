"""The virtual-source ids come from the ground-truth render itself: its passes must be those of the ground truth alone.

A moving rig over waves, with a floating, a flying and a submerged object, so depth, flow and labels all vary:
render_stereo with and without virtual_source gives bit-identical depth, vector and object index passes (the
override changes no first hit), and the ids it adds are exact integers on the ground truth's virtual pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.settings import RenderSettings
from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water, Waves
from aquasim.scene.objects import make_object
from tests.aquasim.helpers import intrinsics, still

pytestmark = pytest.mark.render

SETTINGS = RenderSettings(width=96, height=54, samples=2, denoise=False, max_bounces=2, transmission_bounces=2)


def _placed(category, instance_id, centre, medium):
    pose = np.eye(4)
    pose[:3, 3] = centre
    return make_object(category, instance_id, medium, pose[None], np.random.default_rng(0), scale=(1.5, 1.5, 1.0))


def test_ground_truth_passes_are_the_same_with_the_virtual_source_in_the_same_render(tmp_path: Path):
    intr = intrinsics(SETTINGS.width, SETTINGS.height, fov_deg=70.0)
    poses = still((0.0, -6.0, 1.5), (0.0, 4.0, -0.5), frames=3)
    poses[:, 1:, 0, 3] += 0.3  # the rig moves sideways after the first frame: flow everywhere
    objects = (
        _placed("box", 2, (0.0, 3.0, 0.0), "floating"),
        _placed("sphere", 3, (-2.0, 5.0, 2.0), "flying"),
        _placed("box", 4, (2.0, 4.0, -1.5), "below"),
    )
    water = Water(size_m=40.0, bottom_m=-8.0, grid_step_m=0.25, waves=Waves(height_m=0.3, seed=2))
    desc = SceneDescription("shared", 3, 30.0, intr, poses, water=water, floor=Floor(depth_m=5.0), objects=objects)
    built = build_scene(desc, SETTINGS)
    log = tmp_path / "blender.log"
    for frame in (0, 1):
        alone = render_stereo(built, frame, 0, log)
        shared = render_stereo(built, frame, 0, log, virtual_source=True)
        for a, s in zip(alone, shared):
            for name in ("depth", "vector", "object_index"):
                np.testing.assert_array_equal(a[name], s[name], err_msg=name)
            np.testing.assert_array_equal(a["rgb"], s["rgb"])  # the override leaves nothing behind
            virtual = a["object_index"] == INTERFACE_ID
            assert virtual.sum() > 500 and np.abs(a["vector"]).max() > 0.5
            ids = s["virtual_source"][virtual]
            np.testing.assert_array_equal(ids, np.rint(ids))
            assert set(np.unique(ids)) >= {0.0, 2.0}, np.unique(ids)  # sky and the floating box's reflection
