"""Volume bounces give turbid water its haze: the light that single scattering loses, tinted as the water is."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.render.settings import RenderSettings
from aquasim.scene import jerlov
from aquasim.scene.description import Floor, SceneDescription, Water
from tests.aquasim.helpers import intrinsics, render_colour, still

pytestmark = pytest.mark.render


def _turbid_view(volume_bounces: int) -> np.ndarray:
    absorption, scattering = jerlov.coefficients_rgb("3C")
    water = Water(
        size_m=30.0,
        bottom_m=-6.0,
        grid_step_m=1.0,
        jerlov_type="3C",
        absorption_rgb_per_m=absorption,
        scattering_rgb_per_m=scattering,
    )
    intr = intrinsics(32, 18)
    desc = SceneDescription(
        "haze", 1, 30.0, intr, still((0, 0, -2.0), (0, 5.0, -2.5)), water=water, floor=Floor(depth_m=5.0)
    )
    settings = RenderSettings(width=32, height=18, samples=16, denoise=False, volume_bounces=volume_bounces)
    return render_colour(desc, settings).reshape(-1, 3).astype(float).mean(axis=0)


def test_volume_bounces_bring_back_the_haze_of_turbid_water():
    single, multiple = _turbid_view(0), _turbid_view(RenderSettings().volume_bounces)
    assert RenderSettings().volume_bounces >= 4
    assert multiple.mean() > 3.0 * single.mean()  # measured: about 10x in bench/underwater_haze.py's view
    # 3C scatters green and blue far more than it absorbs them, red the other way round: the haze is blue-green.
    absorption, scattering = jerlov.coefficients_rgb("3C")
    albedo = np.asarray(scattering) / (np.asarray(absorption) + np.asarray(scattering))
    assert albedo[0] < min(albedo[1], albedo[2])
    assert multiple[0] < min(multiple[1], multiple[2])
