"""The light tree setting reaches Cycles, changes only the noise of a render, and older jobs keep the tree."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from aquasim.render.settings import PRESETS, RenderSettings, preset, with_added_fields
from aquasim.scene.spec import load_scene, sample_scene

pytestmark = pytest.mark.render


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(float) - b.astype(float)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def test_light_tree_is_off_by_default_and_on_for_jobs_recorded_before_the_field():
    assert all(not settings.light_tree for settings in PRESETS.values())
    recorded = {k: v for k, v in RenderSettings().__dict__.items() if k not in ("light_tree", "water_mesh")}
    assert with_added_fields(recorded)["light_tree"] is True


def test_light_tree_changes_the_noise_not_the_picture():
    import bpy

    from aquasim.render.blender import build_scene, render_view

    settings = preset("tiny", width=64, height=36, samples=4)
    desc = sample_scene(load_scene("harbor"), 0, 2, settings.width, settings.height, "above")
    built = build_scene(desc, settings)
    images = {}
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for tree, seed in ((False, 0), (True, 0), (True, 1)):
            built.settings = replace(settings, light_tree=tree)
            images[tree, seed] = render_view(built, 0, 1, seed, log, ground_truth=False)["rgb"]
            assert bpy.context.scene.cycles.use_light_tree is tree
    # Another way of picking lights: other pixels than the tree's, but no further from them than a second seed is.
    assert not np.array_equal(images[False, 0], images[True, 0])
    assert psnr(images[False, 0], images[True, 0]) > psnr(images[True, 1], images[True, 0])
