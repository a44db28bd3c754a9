"""Jerlov water on real renders: a white emitter seen through a known path of each type's water is as bright,
per channel, as radiative transfer says it must be with the type's published absorption and scattering.

What Cycles computes here (measured, and checked below): at volume_bounces = 0 a camera ray in
the water scatters at most once, so the radiance it brings back from an emitter is the unscattered part,
exp(-(a + b) d) over its path d, plus the light that one Henyey-Greenstein scattering (AquaSim's anisotropy
0.8) turns into it. Light scattered out of the ray is not lost altogether: the render is 1.5 to 2 times as
bright as plain Beer-Lambert, exp(-(a + b) d), for II, III and the coastal types. The truth below is the
direct term plus the single-scattering integral over the emitter, by quadrature. The camera ray starts at
the camera's near clip distance, so the water path is the emitter's distance less that.

Measured (32x18, 16 samples, 10 degree field of view, emitter 0.24-4 m away): every channel of every type
within 0.72 % of that truth, and two render seeds 0.3 % apart; the tolerance is 2 %.
"""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from aquasim.render.blender import build_scene
from aquasim.render.settings import RenderSettings
from aquasim.scene import jerlov
from aquasim.scene.description import Light, SceneDescription, SurfaceTexture, Water
from tests.aquasim.helpers import intrinsics, render_linear_rgb, still

pytestmark = pytest.mark.render

#: The colour render's own settings at a tiny size: no denoising, no adaptive stop, no volume bounce.
SETTINGS = RenderSettings(width=32, height=18, samples=16, adaptive_threshold=0.0, denoise=False, volume_bounces=0)
CAMERA_Z = -5.0  # metres below the surface: the emitter and every ray to it stay inside the water
EMITTER_HALF_SIZE = 3.5  # the square emitter's half side (m), centred on the camera's axis
ANISOTROPY = 0.8  # the water's Henyey-Greenstein phase function (docs/scenes.md)
TOLERANCE = 0.02  # relative, per channel


def _jerlov_water(water_type: str) -> Water:
    absorption, scattering = jerlov.coefficients_rgb(water_type)
    return Water(
        size_m=30.0,
        bottom_m=-10.0,
        grid_step_m=5.0,
        texture=SurfaceTexture(strength=0.0),
        jerlov_type=water_type,
        absorption_rgb_per_m=absorption,
        scattering_rgb_per_m=scattering,
    )


def _render_emitter(water: Water, distance: float, volume_scale: float = 1.0) -> tuple[np.ndarray, float]:
    """Mean linear RGB of a narrow view, from CAMERA_Z, of a white emitter (radiance 1) `distance` m ahead,
    everything else black; and the camera's near clip distance."""
    desc = SceneDescription(
        "jerlov",
        1,
        30.0,
        intrinsics(SETTINGS.width, SETTINGS.height, 10.0),
        still((0, 0, CAMERA_Z), (0, 10, CAMERA_Z)),
        light=Light(sun_strength=0.0, sky_strength=0.0),
        water=water,
        floor=None,
    )
    built = build_scene(desc, SETTINGS)
    h = EMITTER_HALF_SIZE
    mesh = bpy.data.meshes.new("emitter")
    mesh.from_pydata(
        [
            (-h, distance, CAMERA_Z - h),
            (h, distance, CAMERA_Z - h),
            (h, distance, CAMERA_Z + h),
            (-h, distance, CAMERA_Z + h),
        ],
        [],
        [(0, 1, 2, 3)],
    )
    material = bpy.data.materials.new("white_emitter")
    if material.node_tree is None:  # Blender 5 creates materials with a node tree already
        material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    emission = tree.nodes.new("ShaderNodeEmission")
    emission.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    emission.inputs["Strength"].default_value = 1.0
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(emission.outputs["Emission"], output.inputs["Surface"])
    mesh.materials.append(material)
    built.scene.collection.objects.link(bpy.data.objects.new("emitter", mesh))
    for node in built.volume_scales:
        node.outputs["Value"].default_value = volume_scale
    built.scene.camera = built.cameras[0]
    built.scene.frame_set(1)
    rgb = render_linear_rgb(built).reshape(-1, 3).mean(axis=0)
    return rgb, built.cameras[0].data.clip_start


def single_scattering_radiance(a: float, b: float, path: float, half: float, g: float = ANISOTROPY) -> float:
    """Radiance along the axis of a square Lambertian emitter of radiance 1 and half side `half`, `path` m
    away through water of absorption a and scattering b (1/m), counting the unscattered light and the light
    scattered once into the ray (Henyey-Greenstein, anisotropy g), by Gauss-Legendre quadrature over the
    scattering point and the direction towards the emitter."""
    c = a + b
    s, ws = np.polynomial.legendre.leggauss(48)
    s, ws = (s + 1) * path / 2, ws * path / 2
    u, wu = np.polynomial.legendre.leggauss(400)  # 1 - cos(angle) = u^2 gathers nodes in the forward peak
    u, wu = (u + 1) / 2, wu / 2
    cos, weight_cos = 1 - u**2, 2 * u * wu
    phi = (np.arange(96) + 0.5) * 2 * np.pi / 96
    phase = (1 - g * g) / (4 * np.pi * (1 + g * g - 2 * g * cos) ** 1.5)
    sin = np.sqrt(np.clip(1 - cos**2, 0.0, None))
    scattered = 0.0
    for si, wsi in zip(s, ws):
        reach = (path - si) / np.maximum(cos, 1e-12)  # from the scattering point to the emitter's plane
        x, z = (sin * reach)[:, None] * np.cos(phi), (sin * reach)[:, None] * np.sin(phi)
        on_emitter = (np.abs(x) < half) & (np.abs(z) < half)
        towards = (phase * np.exp(-c * reach))[:, None] * on_emitter
        scattered += wsi * b * np.exp(-c * si) * (towards.sum(axis=1) @ weight_cos) * (2 * np.pi / 96)
    return float(np.exp(-c * path) + scattered)


@pytest.mark.parametrize("water_type", jerlov.TYPES)
def test_an_emitter_through_jerlov_water_matches_single_scattering_radiative_transfer(water_type):
    absorption, scattering = (np.array(v) for v in jerlov.coefficients_rgb(water_type))
    extinction = absorption + scattering
    distance = min(4.0, 1.2 / extinction.max())  # the most attenuated channel keeps about 30 % directly
    measured, clip = _render_emitter(_jerlov_water(water_type), distance)
    path = distance - clip
    truth = np.array(
        [single_scattering_radiance(a, b, path, EMITTER_HALF_SIZE) for a, b in zip(absorption, scattering)]
    )
    np.testing.assert_allclose(measured, truth, rtol=TOLERANCE, err_msg=water_type)
    # The order of the channels is the type's: red fades first in oceanic water, blue in the most turbid coastal.
    assert np.argmin(measured) == np.argmin(truth)


def test_the_scattering_is_not_absorption():
    """Beer-Lambert with a + b and with a alone both miss the render of turbid water by far more than the
    tolerance: the type's b scatters, and one scattering brings part of it back."""
    absorption, scattering = (np.array(v) for v in jerlov.coefficients_rgb("3C"))
    measured, clip = _render_emitter(_jerlov_water("3C"), 1.0)
    path = 1.0 - clip
    assert np.all(measured > np.exp(-(absorption + scattering) * path) * (1 + 5 * TOLERANCE))
    assert np.all(measured < np.exp(-absorption * path) * (1 - 5 * TOLERANCE))


def test_the_ground_truth_renders_volume_scale_clears_jerlov_water():
    """The ground-truth render sets the volume scale to 0: the emitter must then arrive unattenuated."""
    measured, _ = _render_emitter(_jerlov_water("9C"), 1.0, volume_scale=0.0)
    np.testing.assert_allclose(measured, 1.0, rtol=1e-4)
