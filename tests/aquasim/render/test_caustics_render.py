"""Sun caustics on real renders: the floor's sunlight, with caustics over without, is the caustic map where the
floor point's shadow ray leaves the water, frame by frame; calm water and the tiny preset render none.

The scene is lit by an overhead sun only (no sky), seen straight down from under water, so each floor pixel's
light is the sun's through the interface, and its shadow ray rises vertically: the map is read at the floor
point's own x, y. Measured (48x27, 16 samples): correlation 0.999 with the map, mean error 0.3 % of the sunlight;
the other frame's map correlates -0.65.
"""

from __future__ import annotations

import math
from dataclasses import replace

import bpy
import numpy as np
import pytest

from aquasim.render.blender import build_scene
from aquasim.render.blender.blend_file import save_blend
from aquasim.render.blender.build import show_caustics
from aquasim.render.blender.render import render_views
from aquasim.render.settings import PRESETS, RenderSettings
from aquasim.scene.description import Floor, Light, SceneDescription, SurfaceTexture, Water, Waves
from tests.aquasim.helpers import intrinsics, render_linear_rgb, still

pytestmark = pytest.mark.render

SETTINGS = RenderSettings(width=48, height=27, samples=16, adaptive_threshold=0.0, denoise=False, sun_caustics=True)
FLOOR_DEPTH_M, EYE_Z = 2.0, -0.6
EYE, TARGET = (0.0, 0.0, EYE_Z), (0.0, 0.05, -FLOOR_DEPTH_M)
FOV_DEG = 40.0


def _scene(height_m: float = 0.15) -> SceneDescription:
    water = Water(
        size_m=12.0,
        grid_step_m=0.1,
        absorption_per_m=0.02,
        turbidity_per_m=0.0,
        roughness=0.0,
        texture=SurfaceTexture(strength=0.0),
        waves=Waves(height_m=height_m, spatial_size_m=6, seed=3),
    )
    return SceneDescription(
        "caustics",
        1,
        10.0,
        intrinsics(SETTINGS.width, SETTINGS.height, FOV_DEG),
        still(EYE, TARGET, frames=3),
        light=Light(sun_elevation_rad=math.pi / 2, sun_strength=3.0, sky_strength=0.0),
        water=water,
        floor=Floor(depth_m=FLOOR_DEPTH_M, colour=(0.6, 0.6, 0.6)),
    )


def _linear_luminance(built, frame: int) -> np.ndarray:
    built.scene.camera = built.cameras[0]
    built.scene.frame_set(frame + 1)
    show_caustics(built, frame)
    return render_linear_rgb(built).mean(axis=-1)


def _floor_points(desc: SceneDescription) -> np.ndarray:
    """World x, y of the floor point at each pixel's centre (H x W x 2), through cam0's pose and intrinsics."""
    k = desc.intrinsics.K
    v, u = np.mgrid[0 : desc.intrinsics.height, 0 : desc.intrinsics.width]
    rays_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(u.shape)], axis=-1)
    pose = desc.cam_poses[0, 0]
    rays = rays_cam @ pose[:3, :3].T
    travel = (-FLOOR_DEPTH_M - pose[2, 3]) / rays[..., 2]
    return pose[:2, 3] + travel[..., None] * rays[..., :2]


def _map_at(factor: np.ndarray, size_m: float, xy: np.ndarray) -> np.ndarray:
    """Bilinear sample of a caustic map (row = y) at world x, y, as the shader's image texture reads it."""
    cells = factor.shape[0] - 1
    position = (xy + size_m / 2) / size_m * cells
    x0, y0 = np.floor(position[..., 0]).astype(int), np.floor(position[..., 1]).astype(int)
    fx, fy = position[..., 0] - x0, position[..., 1] - y0
    return (
        (1 - fx) * (1 - fy) * factor[y0, x0]
        + fx * (1 - fy) * factor[y0, x0 + 1]
        + (1 - fx) * fy * factor[y0 + 1, x0]
        + fx * fy * factor[y0 + 1, x0 + 1]
    )


def test_the_floor_is_lit_by_the_frames_own_caustic_map():
    desc = _scene()
    with_caustics = build_scene(desc, SETTINGS)
    maps = with_caustics.caustic_maps
    assert len(maps) == desc.n_frames
    lit = [_linear_luminance(with_caustics, frame) for frame in (0, 2)]
    without = build_scene(desc, replace(SETTINGS, sun_caustics=False))
    assert without.caustic_image is None
    plain = [_linear_luminance(without, frame) for frame in (0, 2)]
    floor = _floor_points(desc)
    for frame, image, reference in zip((0, 2), lit, plain, strict=True):
        ratio = image / reference
        own, other = (_map_at(maps[f], desc.water.size_m, floor) for f in (frame, 2 - frame))
        assert own.std() > 0.08  # the view holds a pattern worth testing
        correlation = np.corrcoef(ratio.ravel(), own.ravel())[0, 1]
        assert correlation > 0.98
        assert np.abs(ratio - own).mean() < 0.02
        assert np.corrcoef(ratio.ravel(), other.ravel())[0, 1] < correlation - 0.5


def test_render_views_loads_each_frames_map(tmp_path):
    desc = _scene()
    built = build_scene(desc, replace(SETTINGS, width=16, height=9, samples=1))
    render_views(built, (0,), 2, 0, tmp_path / "blender.log", ground_truth=False)
    shown = np.array(built.caustic_image.pixels[:]).reshape(*built.caustic_maps[2].shape, 4)[..., 0]
    np.testing.assert_array_equal(shown, built.caustic_maps[2])
    assert not np.array_equal(built.caustic_maps[2], built.caustic_maps[0])


def test_calm_water_and_the_tiny_preset_trace_no_caustics():
    assert build_scene(_scene(height_m=0.0), SETTINGS).caustic_image is None
    assert build_scene(_scene(), replace(PRESETS["tiny"], width=16, height=9)).caustic_image is None
    assert all(PRESETS[name].sun_caustics for name in ("preview", "final", "high"))


def test_a_saved_blend_file_holds_frame_0s_map(tmp_path):
    desc = _scene()
    built = build_scene(desc, replace(SETTINGS, width=16, height=9, samples=1))
    first = built.caustic_maps[0]
    save_blend(built, desc, tmp_path / "scene.blend")
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "scene.blend"))
    image = bpy.data.images["sun_caustics"]
    assert image.packed_file is not None
    np.testing.assert_array_equal(np.array(image.pixels[:]).reshape(*first.shape, 4)[..., 0], first)
