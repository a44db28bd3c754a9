"""Every water, wave, texture, light and noise parameter changes the render, in the expected direction where
one is knowable. Each test renders the same tiny scene twice, changing one parameter and nothing else; where the
colour is compared, against the difference another render seed alone makes, so a test proves a visible effect and
not only that a value reaches Blender (any change to a shader reshuffles its samples)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from aquasim.render.blender import build_scene, render_view
from aquasim.render.image_noise import add_image_noise
from aquasim.render.passes import labels_from_object_index, planar_depth
from aquasim.render.settings import RenderSettings
from aquasim.scene.description import (
    Floor,
    ImageNoise,
    Light,
    SceneDescription,
    SurfaceTexture,
    Water,
    Waves,
)
from aquasim.scene.objects import make_object
from tests.aquasim.helpers import intrinsics, still

pytestmark = pytest.mark.render

SETTINGS = RenderSettings(width=64, height=36, samples=8, max_bounces=4, transmission_bounces=4)
DEFAULT_LIGHT = Light()
BASE_WATER = Water(size_m=30.0, bottom_m=-6.0, grid_step_m=0.25, texture=SurfaceTexture(strength=0.0))


#: A visible effect: the changed render differs from the base by this many times what another seed alone makes.
#: Measured ratios (64x36, 8 samples): texture strength 10.9, scale 5.8, detail 7.1, dimension 5.7, lacunarity
#: 4.9, metallic 11.5; material roughness 2.0, ior 4.9, absorption 6.8. Raising detail 4 -> 10 only adds octaves
#: finer than a pixel here: 0.99, no visible effect, so the test lowers it instead.
VISIBLE_OVER_SEED = 1.5


def _render(desc, settings=SETTINGS, tmp_log=None, seed=None):
    built = build_scene(desc, settings)
    out = render_view(built, 0, 0, seed=desc.seed if seed is None else seed, log_path=tmp_log)
    out["labels"] = labels_from_object_index(out["object_index"])
    out["depth"] = planar_depth(out["depth"])
    return out


def _colour(desc, log, settings=SETTINGS, seed=None) -> np.ndarray:
    """The colour image alone, for the tests that need no ground-truth pass."""
    built = build_scene(desc, settings)
    seed = desc.seed if seed is None else seed
    return render_view(built, 0, 0, seed=seed, log_path=log, ground_truth=False)["rgb"].astype(float)


def _target(distance):
    pose = np.eye(4)
    pose[:3, 3] = (0.0, distance, -1.5)
    return make_object("sphere", 2, "below", pose[None], np.random.default_rng(0), scale=(0.7,) * 3)


def below_view(water=BASE_WATER, light=DEFAULT_LIGHT, distance=6.0):
    """From 1.5 m deep, looking level at a white sphere `distance` m away, sea floor 4 m down."""
    return SceneDescription(
        "below",
        1,
        30.0,
        intrinsics(64, 36, 60.0),
        still((0, 0, -1.5), (0, 10, -1.5)),
        light=light,
        water=water,
        floor=Floor(depth_m=4.0),
        objects=(_target(distance),),
    )


def above_view(water=BASE_WATER, light=DEFAULT_LIGHT):
    return SceneDescription(
        "above",
        1,
        30.0,
        intrinsics(64, 36, 70.0),
        still((0, -6, 2.5), (0, 2, 0)),
        light=light,
        water=water,
        floor=Floor(depth_m=4.0),
    )


def looking_up(water=BASE_WATER, light=DEFAULT_LIGHT):
    return SceneDescription(
        "up",
        1,
        30.0,
        intrinsics(64, 36, 70.0),
        still((0, 0, -2.0), (0, 2, 0)),
        light=light,
        water=water,
        floor=Floor(depth_m=4.0),
    )


def _luma(rgb):
    return rgb.astype(float) @ [0.2126, 0.7152, 0.0722]


@pytest.fixture
def log(tmp_path):
    return tmp_path / "blender.log"


@pytest.fixture(scope="module")
def module_log(tmp_path_factory):
    """Blender's log of the renders that the module's tests share."""
    return tmp_path_factory.mktemp("blender_log") / "blender.log"


def test_more_turbidity_lowers_the_contrast_of_a_distant_target(log):
    def contrast(turbidity):
        out = _render(below_view(dataclasses.replace(BASE_WATER, turbidity_per_m=turbidity)), tmp_log=log)
        luma, target = _luma(out["rgb"]), out["labels"] == 2
        ring = ~target & (np.abs(np.arange(64) - 31.5)[None, :] < 12)  # background beside the target
        return abs(luma[target].mean() - luma[ring].mean())

    clear, murky = contrast(0.01), contrast(1.0)
    assert murky < 0.6 * clear, (clear, murky)


def test_higher_waves_displace_the_interface_more(log):
    def significant_height(height):
        waves = Waves(height_m=height, spatial_size_m=10, seed=4)
        desc = above_view(dataclasses.replace(BASE_WATER, waves=waves))
        out = _render(desc, dataclasses.replace(SETTINGS, samples=1), tmp_log=log)
        surface = out["labels"] == 1
        v, u = np.nonzero(surface)
        rays = np.stack([u, v, np.ones_like(u)], axis=1) @ np.linalg.inv(desc.intrinsics.K).T
        points = (rays * out["depth"][surface][:, None]) @ desc.cam_poses[0, 0][:3, :3].T + desc.cam_poses[0, 0][:3, 3]
        return 4.0 * points[:, 2].std()  # significant wave height seen by the camera

    calm, rough = significant_height(0.1), significant_height(0.6)
    assert rough > 3.0 * calm
    assert 0.3 < rough < 0.9  # the configured 0.6 m, as much as one view of a patch can tell


BASE_WAVES = Waves(height_m=0.4, spatial_size_m=10, seed=4, alignment=0.6)  # aligned: direction matters


def _wave_depth(waves: Waves, log) -> np.ndarray:
    desc = above_view(dataclasses.replace(BASE_WATER, waves=waves))
    desc = dataclasses.replace(desc, cam_poses=still((0, -6, 2.5), (0, 2, 0), frames=3))
    built = build_scene(desc, dataclasses.replace(SETTINGS, samples=1))
    return planar_depth(render_view(built, 0, 2, seed=1, log_path=log)["depth"])  # frame 2: time matters


@pytest.fixture(scope="module")
def wave_depth_reference(module_log):
    """The depth of BASE_WAVES, rendered once for every wave parameter's comparison."""
    return _wave_depth(BASE_WAVES, module_log)


@pytest.mark.parametrize(
    "change",
    [
        {"direction_rad": math.radians(90.0)},
        {"choppiness": 2.5},
        {"alignment": 0.0},
        {"spectrum": "JONSWAP"},
        {"seed": 9},
        {"time_scale": 3.0},
    ],
)
def test_each_wave_parameter_moves_the_surface(log, wave_depth_reference, change):
    a, b = wave_depth_reference, _wave_depth(dataclasses.replace(BASE_WAVES, **change), log)
    finite = np.isfinite(a) & np.isfinite(b)
    # The depth pass is noise-free: another render seed changes it by exactly 0. Measured mean changes: choppiness
    # 0.049 m, time_scale 0.098, JONSWAP 0.134, alignment 0.185, seed 0.312, direction 0.383.
    assert np.abs(a[finite] - b[finite]).mean() > 0.02


def test_image_noise_raises_the_variance_of_a_flat_region():
    flat = np.full((40, 60, 3), 120, np.uint8)
    rng = np.random.default_rng(0)
    for field, low, high in (("gaussian_sigma", 1.0, 6.0), ("uniform_amplitude", 2.0, 10.0)):
        quiet = add_image_noise(flat, ImageNoise(**{field: low}), rng).astype(float).var()
        loud = add_image_noise(flat, ImageNoise(**{field: high}), rng).astype(float).var()
        assert loud > 4 * quiet > 0
    np.testing.assert_allclose(add_image_noise(flat, ImageNoise(gaussian_sigma=6.0), rng).std(), 6.0, rtol=0.1)
    np.testing.assert_allclose(
        add_image_noise(flat, ImageNoise(uniform_amplitude=10.0), rng).std(), 10.0 / math.sqrt(3), rtol=0.1
    )


def test_image_noise_reaches_the_written_frames(render_scene):
    from tests.aquasim.helpers import read_frame

    clean, _ = render_scene(dataclasses.replace(above_view(), name="clean"))
    noisy, root = render_scene(dataclasses.replace(above_view(), name="noisy", noise=ImageNoise(gaussian_sigma=8.0)))
    a = read_frame(root, "clean/seq_0000")["rgb"].astype(float)
    b = read_frame(root, "noisy/seq_0000")["rgb"].astype(float)
    assert 5.0 < (b - a).std() < 9.0


def test_water_colour_shifts_the_mean_colour_of_underwater_pixels(log):
    def mean_rgb(colour):
        water = dataclasses.replace(BASE_WATER, colour=colour, absorption_per_m=0.3)
        return _colour(below_view(water), log).reshape(-1, 3).mean(axis=0)

    reddish, bluish = mean_rgb((0.9, 0.3, 0.2)), mean_rgb((0.2, 0.4, 0.9))
    assert reddish[0] - reddish[2] > bluish[0] - bluish[2] + 10


def test_stronger_sun_lights_the_floor_under_water_more(log):
    def floor_luma(light):
        out = _render(below_view(light=light), tmp_log=log)
        floor_rows = out["depth"][18:, :]  # lower half: the floor seen through the water
        return _luma(out["rgb"][18:, :])[np.isfinite(floor_rows)].mean()

    weak, strong = floor_luma(Light(sun_strength=1.0)), floor_luma(Light(sun_strength=6.0))
    assert strong > weak + 5
    low, high = floor_luma(Light(sun_elevation_rad=math.radians(8))), floor_luma(Light(sun_elevation_rad=1.3))
    assert high > low + 5  # a high sun penetrates the surface, a grazing one mostly reflects


BASE_TEXTURE = SurfaceTexture(strength=0.1)


def _from_below(texture: SurfaceTexture, seed: int, log) -> tuple[np.ndarray, np.ndarray]:
    out = _render(looking_up(dataclasses.replace(BASE_WATER, texture=texture)), tmp_log=log, seed=seed)
    return out["rgb"].astype(float), out["labels"] == 1


@pytest.fixture(scope="module")
def textured_from_below(module_log):
    """BASE_TEXTURE seen from below at render seeds 1 and 2, rendered once for every texture parameter."""
    return _from_below(BASE_TEXTURE, 1, module_log), _from_below(BASE_TEXTURE, 2, module_log)


@pytest.mark.parametrize(
    "change",
    [
        {"strength": 0.02},
        {"scale": 12.0},
        {"detail": 0.0},
        {"dimension": 0.9},
        {"lacunarity": 3.5},
        {"metallic": 0.8},
    ],
)
def test_each_water_texture_parameter_changes_the_surface_seen_from_below(log, textured_from_below, change):
    (a, surface), (a_reseeded, _) = textured_from_below
    b, changed_surface = _from_below(dataclasses.replace(BASE_TEXTURE, **change), 2, log)
    both = surface & changed_surface
    seed_only, effect = np.abs(a - a_reseeded)[both].mean(), np.abs(a - b)[both].mean()
    assert effect > VISIBLE_OVER_SEED * seed_only, (effect, seed_only)


@pytest.fixture(scope="module")
def above_reference(module_log):
    """The base water seen from above at render seeds 1 and 2, rendered once for every material parameter."""
    return tuple(_colour(above_view(), module_log, seed=seed) for seed in (1, 2))


@pytest.mark.parametrize("change", [{"roughness": 0.3}, {"ior": 1.6}, {"absorption_per_m": 0.5}])
def test_each_water_material_parameter_changes_the_view(log, above_reference, change):
    a, a_reseeded = above_reference
    b = _colour(above_view(dataclasses.replace(BASE_WATER, **change)), log, seed=2)
    seed_only, effect = np.abs(a - a_reseeded).mean(), np.abs(a - b).mean()
    assert effect > VISIBLE_OVER_SEED * seed_only, (effect, seed_only)


def test_water_shaders_fit_the_closure_limit_of_cycles(log):
    """Over the limit, Cycles logs a warning and clips its closure buffer; a turbid, textured water must stay under."""
    water = dataclasses.replace(BASE_WATER, turbidity_per_m=0.5, texture=SurfaceTexture(strength=0.002))
    _colour(below_view(water), log, dataclasses.replace(SETTINGS, samples=1))
    assert "Maximum number of closures exceeded" not in log.read_text(errors="replace")
