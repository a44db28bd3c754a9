"""Photographed environments and the cloud layer on real renders: where a known bright spot reflects, and each
parameter's visible effect measured against the render noise of the same settings."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import OpenEXR
import pytest

from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import project
from aquasim.scene.description import BUNDLED_HDRIS, Environment, Light, SceneDescription, SurfaceTexture, Water
from tests.aquasim.helpers import intrinsics, read_frame, render_colour, still

pytestmark = pytest.mark.render

MIRROR = Water(
    size_m=200.0,
    bottom_m=-10.0,
    grid_step_m=5.0,
    roughness=0.0,
    turbidity_per_m=0.0,
    texture=SurfaceTexture(strength=0.0),
)  # flat, no ripples, a sharp mirror
SETTINGS = RenderSettings(width=160, height=90, samples=16, denoise=False, max_bounces=4, transmission_bounces=4)
EYE, TARGET = (0.0, 0.0, 3.0), (10.0, 4.0, 0.0)


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])


def write_spot_map(path, azimuth_deg: float, elevation_deg: float, width: int = 512) -> None:
    """An equirectangular map, dim everywhere but a bright spot of 3 degrees radius at the given direction.

    Written from the equirectangular convention alone (longitude 0 = +x at the map's centre column, longitude
    growing from +x towards +y to the left, the zenith on row 0), not from AquaSim's code.
    """
    height = width // 2
    col, row = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    longitude = (0.5 - col / width) * 2 * math.pi
    latitude = (0.5 - row / height) * math.pi
    d = np.stack([np.cos(latitude) * np.cos(longitude), np.cos(latitude) * np.sin(longitude), np.sin(latitude)], -1)
    spot = d @ _direction(azimuth_deg, elevation_deg) > math.cos(math.radians(3.0))
    rgb = np.where(spot[..., None], 200.0, 0.05).astype(np.float32) * np.ones(3, np.float32)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": rgb}) as exr:
        exr.write(str(path))


def _scene(
    name: str,
    environment: Environment,
    water=MIRROR,
    seed: int = 7,
    settings: RenderSettings = SETTINGS,
    eye=EYE,
    target=TARGET,
) -> SceneDescription:
    light = Light(sun_strength=0.0) if environment.is_hdri else Light()
    return SceneDescription(
        name,
        seed,
        30.0,
        intrinsics(settings.width, settings.height, 70.0),
        still(eye, target),
        light=light,
        environment=environment,
        water=water,
        floor=None,
    )


def _colour(environment: Environment, settings: RenderSettings, **scene) -> np.ndarray:
    """cam0's colour image alone: what the parameter tests compare."""
    return render_colour(_scene("environment", environment, settings=settings, **scene), settings).astype(float)


@pytest.mark.parametrize("rotation_deg", [0.0, 50.0])
def test_the_bright_spot_of_a_map_reflects_where_the_mirror_direction_projects(render_scene, tmp_path, rotation_deg):
    spot_azimuth, spot_elevation = -10.0, 12.0
    hdri = tmp_path / "spot.exr"
    write_spot_map(hdri, spot_azimuth, spot_elevation)
    env = Environment(source=str(hdri), rotation_rad=math.radians(rotation_deg))
    name = f"spot{int(rotation_deg)}"
    _, root = render_scene(_scene(name, env), SETTINGS)
    frame = read_frame(root, f"{name}/seq_0000")
    seen = _direction(spot_azimuth + rotation_deg, spot_elevation) * (1.0, 1.0, -1.0)  # mirrored in z = 0
    intr = intrinsics(SETTINGS.width, SETTINGS.height, 70.0)
    T = still(EYE, TARGET)[0, 0]
    expected, _ = project(intr.K, T, (np.asarray(EYE) + 1e4 * seen)[None])
    water = frame["mask"] == 255
    brightness = np.where(water, frame["rgb"].astype(float).sum(-1), -1.0)
    assert brightness.max() > 600  # a saturated highlight, not the dim rest of the map
    rows, cols = np.nonzero(brightness >= 0.9 * brightness.max())  # the spot's image is a few pixels wide
    miss = math.hypot(cols.mean() - expected[0, 0], rows.mean() - expected[0, 1])
    assert miss <= 1.5, (cols, rows, expected)  # 0.7 and 0.3 px measured


def _mean_abs(a, b) -> float:
    """Mean absolute difference of 6x6 block means: path-tracing noise averages out, a real change does not."""

    def blocks(rgb):
        h, w = rgb.shape[0] // 6 * 6, rgb.shape[1] // 6 * 6
        return rgb[:h, :w].reshape(h // 6, 6, w // 6, 6, 3).mean(axis=(1, 3))

    return float(np.mean(np.abs(blocks(a) - blocks(b))))


def test_bundled_hdris_are_found_and_every_parameter_changes_the_image_beyond_render_noise():
    settings = replace(SETTINGS, width=96, height=54, samples=8)
    view = dict(settings=settings, target=(10.0, 4.0, 2.0))
    base = Environment(source="forest")
    reference = _colour(base, **view)
    noise = _mean_abs(reference, _colour(base, seed=8, **view))
    changed = {
        "rotation": replace(base, rotation_rad=math.radians(120.0)),
        "exposure": replace(base, exposure_ev=1.0),
        "saturation": replace(base, saturation=0.0),
        "map": replace(base, source="city"),
    }
    images = {name: _colour(env, **view) for name, env in changed.items()}
    for name, image in images.items():
        difference = _mean_abs(reference, image)
        assert difference > 3 * noise + 1.0, (name, difference, noise)
    grey = images["saturation"]
    assert np.mean(np.ptp(grey, axis=-1)) < 0.2 * np.mean(np.ptp(reference, axis=-1))  # saturation 0: no chroma
    assert set(BUNDLED_HDRIS) >= {"forest", "city", "sunset"}


def test_clouds_cover_more_of_the_sky_as_coverage_grows():
    settings = replace(SETTINGS, width=96, height=54, samples=2)
    up = dict(eye=(0.0, 0.0, 1.0), target=(10.0, 0.0, 6.0))  # the sky ahead and above, no water in view

    def sky(coverage: float, seed: int = 7) -> np.ndarray:
        return _colour(Environment(cloud_coverage=coverage), settings, water=None, seed=seed, **up)

    clear = sky(0.0)

    def cloud_fraction(image: np.ndarray) -> float:
        return float(np.mean(np.abs(image - clear).sum(-1) > 15.0))  # pixels where a cloud hides the sky

    noise, some, most = cloud_fraction(sky(0.0, seed=8)), cloud_fraction(sky(0.4)), cloud_fraction(sky(0.9))
    assert noise < 0.01  # the sky alone renders the same at another seed
    assert 0.2 < some < most - 0.3, (noise, some, most)  # measured: 0.34 and 0.98
