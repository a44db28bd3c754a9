"""The camera model: sensor noise recovered from flat targets (photon transfer), exposure, white balance and
JPEG on the image alone; motion blur on real renders, with the ground truth still at the shutter's centre; auto
exposure that undoes a change of the light, with the ground truth untouched."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import gmean

from aquasim.render.image_noise import (
    LOG_FLOOR,
    MIDDLE_GREY,
    add_image_noise,
    auto_exposure_ev,
    linear_to_srgb,
    log_average_luminance,
    srgb_to_linear,
)
from aquasim.render.jobs import render_sequence
from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import look_at
from aquasim.scene.description import ImageNoise, Material, SceneDescription, Water
from aquasim.scene.objects import make_object
from aquasim.scene.spec import load_scene, sample_scene
from tests.aquasim.helpers import intrinsics, read_frame, stereo_poses


def _flat(level: int, size=(200, 200)) -> np.ndarray:
    return np.full((*size, 3), level, np.uint8)


def test_photon_transfer_recovers_the_configured_shot_and_read_noise():
    """Variance against mean of flat grey targets, in electrons: slope 1 (Poisson), intercept read noise^2."""
    full_well, read = 400.0, 6.0
    noise = ImageNoise(full_well_e=full_well, read_noise_e=read)
    rng = np.random.default_rng(0)
    means, variances = [], []
    for level in (70, 100, 140, 180, 215):
        electrons = srgb_to_linear(add_image_noise(_flat(level), noise, rng) / 255.0) * full_well
        means.append(electrons.mean())
        variances.append(electrons.var())
    slope, intercept = np.polyfit(means, variances, 1)
    assert slope == pytest.approx(1.0, abs=0.05)  # 1 electron of variance per electron: shot noise
    assert np.sqrt(intercept) == pytest.approx(read, rel=0.15)


def test_row_noise_shifts_whole_rows():
    rng = np.random.default_rng(1)
    flat = (
        srgb_to_linear(
            add_image_noise(_flat(150, (400, 400)), ImageNoise(full_well_e=1e6, row_noise_e=2e4), rng) / 255.0
        )
        * 1e6
    )
    row_means = flat.mean(axis=1)  # (rows, channels)
    assert row_means.std() == pytest.approx(2e4, rel=0.15)
    assert (flat - row_means[:, None, :]).std() < 0.2 * row_means.std()  # within a row: only shot noise


def test_exposure_and_white_balance_scale_linear_light_and_jpeg_stays_close():
    y, x = np.mgrid[0:36, 0:64]
    image = np.stack([20 + x, 40 + 2 * y, 60 + x + y], axis=-1).astype(np.uint8)  # smooth, as renders are
    brighter = add_image_noise(image, ImageNoise(exposure_ev=1.0, white_balance=(1.0, 1.0, 0.5)), None)
    expected = np.rint(255 * linear_to_srgb(np.clip(srgb_to_linear(image / 255.0) * (2.0, 2.0, 1.0), 0, 1)))
    np.testing.assert_array_equal(brighter, expected)
    assert add_image_noise(image, ImageNoise(), None) is image  # the default changes nothing
    compressed = add_image_noise(image, ImageNoise(jpeg_quality=40), None)
    error = np.mean((compressed.astype(float) - image) ** 2)
    assert 1.0 < error < 255**2 / 10**2.5  # changed, and PSNR above 25 dB


@pytest.mark.render
def test_motion_blur_smears_the_colour_image_and_leaves_the_ground_truth_at_the_frame(render_scene):
    """A rig panning fast past a box: blur changes the colour image; labels, depth and flow stay identical."""
    settings = RenderSettings(width=64, height=36, samples=8, denoise=False, max_bounces=2, transmission_bounces=2)
    poses = stereo_poses([look_at((0.0, y, 1.0), (5.0, y, 0.5)) for y in (0.0, 0.4, 0.8)])
    pose = np.eye(4)[None]
    pose[0, :3, 3] = (5.0, 0.4, 0.5)
    box = make_object("box", 2, "above", pose, np.random.default_rng(0), scale=(1.0, 1.0, 1.0))
    box = replace(box, materials=(Material("black", (0.02, 0.02, 0.02)),))  # dark against the bright sky
    base = SceneDescription("still", 7, 30.0, intrinsics(64, 36, 60.0), poses, water=None, floor=None, objects=(box,))
    frames = {}
    for name, shutter in (("sharp", 0.0), ("blurred", 1.0)):  # frame 1 alone: the rig is keyed at every frame
        _, root = render_scene(replace(base, name=name, shutter=shutter), settings, frames=range(1, 2))
        frames[name] = read_frame(root, f"{name}/seq_0000", frame=1)
    sharp, blurred = frames["sharp"], frames["blurred"]
    for layer in ("labels", "mask", "depth", "flow"):
        np.testing.assert_array_equal(sharp[layer], blurred[layer])
    rows = np.flatnonzero((sharp["labels"] == 2).any(axis=1))  # the rows the box spans

    def steepest_step(frame):  # of the column profile across the pan, averaged over those rows and channels
        profile = frame["rgb"][rows].astype(float).mean(axis=(0, 2))
        return np.abs(np.diff(profile)).max()

    assert steepest_step(blurred) < 0.6 * steepest_step(sharp), (steepest_step(blurred), steepest_step(sharp))


@pytest.mark.render
def test_the_sensor_reaches_the_written_frames_and_leaves_the_masks_alone(render_scene):
    settings = RenderSettings(width=64, height=36, samples=4, denoise=True, max_bounces=2, transmission_bounces=2)
    poses = stereo_poses([look_at((0, 0, 1.0), (5, 0, 0.8))] * 2)
    base = SceneDescription("clean", 7, 30.0, intrinsics(64, 36, 60.0), poses, water=Water(size_m=30.0), floor=None)
    sensor = ImageNoise(full_well_e=500.0, read_noise_e=5.0, row_noise_e=3.0, white_balance=(1.1, 1.0, 0.9))
    frames = {}
    for name, noise in (("clean", ImageNoise()), ("sensed", sensor)):
        _, root = render_scene(replace(base, name=name, noise=noise), settings)
        frames[name] = read_frame(root, f"{name}/seq_0000")
    clean, sensed = frames["clean"], frames["sensed"]
    np.testing.assert_array_equal(clean["mask"], sensed["mask"])
    sky = clean["labels"] == 0
    ratio = sensed["rgb"][sky].astype(float).mean(axis=0) / clean["rgb"][sky].astype(float).mean(axis=0)
    assert ratio[0] > 1.02 and ratio[2] < 0.98  # white balance: more red, less blue

    def grain(frame):  # pixel-to-pixel differences in the top rows (sky)
        return np.diff(frame["rgb"][:8].astype(float), axis=1).std()

    assert grain(sensed) > 2 * grain(clean)


def test_auto_exposure_brings_the_log_average_luminance_to_middle_grey_within_its_limit():
    rng = np.random.default_rng(2)
    linear = rng.uniform(0.0, 0.05, size=(36, 64, 3))
    luminance = 0.2126 * linear[..., 0] + 0.7152 * linear[..., 1] + 0.0722 * linear[..., 2]
    assert log_average_luminance(linear) == pytest.approx(gmean(LOG_FLOOR + luminance.ravel()), rel=1e-9)
    key = log_average_luminance(linear)
    assert key * 2 ** auto_exposure_ev(key, 16.0) == pytest.approx(MIDDLE_GREY)
    assert auto_exposure_ev(MIDDLE_GREY / 2**9, 6.0) == 6.0  # a camera out of gain stays dark
    assert auto_exposure_ev(MIDDLE_GREY * 2**9, 6.0) == -6.0
    assert auto_exposure_ev(0.0, 4.0) == 4.0  # black: as far as it goes


@pytest.mark.render
def test_auto_exposure_undoes_halving_the_light_and_leaves_the_ground_truth_alone(tmp_path):
    """A dusk lake seen from below, its sun, sky and photographed map halved: the metered luminance halves, the
    exposure rises one stop, and the frames match the unhalved ones; a fixed exposure keeps them dark."""
    settings = RenderSettings(width=64, height=36, samples=4, denoise=False, max_bounces=4, transmission_bounces=4)
    desc = sample_scene(load_scene("lake_dusk"), 3, 2, 64, 36, "below")
    assert desc.environment.is_hdri and desc.noise.auto_exposure_limit_ev == 0.0
    frames, metered = {}, {}
    for name, limit, scale in (("fixed", 0.0, 1.0), ("auto", 8.0, 1.0), ("halved", 8.0, 0.5)):  # frame 1 is compared
        light = replace(
            desc.light, sun_strength=scale * desc.light.sun_strength, sky_strength=scale * desc.light.sky_strength
        )
        environment = replace(desc.environment, exposure_ev=desc.environment.exposure_ev + np.log2(scale))
        noise = replace(desc.noise, auto_exposure_limit_ev=limit)
        render_sequence(
            replace(desc, name=name, light=light, environment=environment, noise=noise),
            settings,
            tmp_path,
            f"{name}/seq_0000",
            "test",
            frames=None if name == "auto" else range(1, 2),  # "auto" whole, for the worker below
        )
        frames[name] = read_frame(tmp_path, f"{name}/seq_0000", frame=1)
        metered[name] = json.loads((tmp_path / name / "seq_0000" / "scene.json").read_text()).get("auto_exposure")
    assert metered["fixed"] is None
    # Without the light tree Cycles ends light samples under its threshold at random (unbiased, but the halved
    # lights draw other terminations): the meter halves to 0.27 % here, where it was exact with the tree.
    assert metered["halved"]["metered_luminance"] == pytest.approx(metered["auto"]["metered_luminance"] / 2, rel=1e-2)
    assert metered["halved"]["exposure_ev"] == pytest.approx(metered["auto"]["exposure_ev"] + 1.0, abs=1.5e-2)
    assert 0.0 < metered["auto"]["exposure_ev"] < 8.0
    auto, halved, fixed = frames["auto"], frames["halved"], frames["fixed"]
    # The same brightness (measured: 111.82 and 111.68); pixel by pixel they differ by those terminations' noise.
    assert abs(auto["rgb"].mean() - halved["rgb"].mean()) < 0.5
    assert np.median(np.abs(auto["rgb"].astype(int) - halved["rgb"])) <= 1
    assert auto["rgb"].mean() > 2 * fixed["rgb"].mean()
    for layer in ("labels", "mask", "depth", "flow"):
        np.testing.assert_array_equal(auto[layer], fixed[layer])
    # A worker that renders only frame 1 meters frame 0 all the same: the sequence has one exposure.
    render_sequence(
        replace(desc, name="auto", noise=replace(desc.noise, auto_exposure_limit_ev=8.0)),
        settings,
        tmp_path / "worker",
        "auto/seq_0000",
        "test",
        frames=range(1, 2),
    )
    worker = json.loads((tmp_path / "worker" / "auto" / "seq_0000" / "scene.json").read_text())["auto_exposure"]
    assert worker == metered["auto"]
    np.testing.assert_array_equal(read_frame(tmp_path / "worker", "auto/seq_0000", frame=1)["rgb"], auto["rgb"])
