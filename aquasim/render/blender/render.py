"""Render the cameras of a rig at one frame and return their colour images and ground-truth passes as arrays.

Two renders per frame: the colour images (Cycles or EEVEE, with all the
samples), then the ground truth (depth, vector, object index) from a
one-sample Cycles render of the same scene state with the water's volume
densities at zero and its one sample at the pixel centre; the virtual labels'
source ids come from that same render's colour, under an override material. Cycles takes data
passes from the first camera sample only, and in the colour render a ray that
scatters in the water records no hit; the separate render makes the masks
exact, unfiltered, and the same for both engines. Both cameras of the rig are
views of one multiview render, so each render syncs the scene and builds its
geometry once for the pair.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import bpy
import cv2
import numpy as np

from aquasim.contract.files import read_exr
from aquasim.render.blender.build import CAMERA_BASE_NAME, BuiltScene, blender_frame, show_caustics
from aquasim.render.blender.device import blender_output_to
from aquasim.render.image_noise import auto_exposure_ev, log_average_luminance
from aquasim.render.settings import RenderSettings

PASS_CHANNELS = {
    "depth": ["ViewLayer.Depth.Z"],
    "vector": ["ViewLayer.Vector.X", "ViewLayer.Vector.Y", "ViewLayer.Vector.Z", "ViewLayer.Vector.W"],
    "object_index": ["ViewLayer.Object Index.X"],
}


#: The auto exposure's metering render: a quarter of the frame's width and height, a few samples.
METERING_PERCENT = 25
METERING_SAMPLES = 4


def blender_version() -> str:
    return bpy.app.version_string


def _configure_cycles(
    scene, settings: RenderSettings, samples: int, denoise: bool, max_bounces: int, device: str = "CPU"
) -> None:
    """The settings of one render, all set before every render so no state carries over (the limits and
    samples left alone, such as diffuse_bounces, keep Blender's factory values: `factory_settings` needs no more)."""
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU" if device == "CPU" else "GPU"
    cycles.samples = samples
    cycles.use_adaptive_sampling = samples > 1 and settings.adaptive_threshold > 0
    cycles.adaptive_threshold = settings.adaptive_threshold
    cycles.use_denoising = denoise
    cycles.denoising_quality = settings.denoise_quality.upper()
    cycles.denoising_prefilter = settings.denoise_prefilter.upper()
    cycles.max_bounces = max_bounces
    cycles.glossy_bounces = min(settings.glossy_bounces, max_bounces)
    cycles.transmission_bounces = min(settings.transmission_bounces, max_bounces)
    cycles.volume_bounces = settings.volume_bounces
    cycles.transparent_max_bounces = settings.transparent_bounces
    cycles.caustics_reflective = settings.caustics_reflective
    cycles.caustics_refractive = settings.caustics_refractive
    cycles.use_light_tree = settings.light_tree
    scene.render.use_persistent_data = settings.persistent_data


def factory_settings(settings: RenderSettings) -> RenderSettings:
    """`settings` with every field that _configure_cycles sets replaced by Blender's factory default."""
    cycles = bpy.types.Scene.bl_rna.properties["cycles"].fixed_type.properties
    render = bpy.types.RenderSettings.bl_rna.properties
    return replace(
        settings,
        samples=cycles["samples"].default,
        adaptive_threshold=cycles["adaptive_threshold"].default if cycles["use_adaptive_sampling"].default else 0.0,
        denoise=cycles["use_denoising"].default,
        denoise_quality=cycles["denoising_quality"].default.lower(),
        denoise_prefilter=cycles["denoising_prefilter"].default.lower(),
        max_bounces=cycles["max_bounces"].default,
        glossy_bounces=cycles["glossy_bounces"].default,
        transmission_bounces=cycles["transmission_bounces"].default,
        volume_bounces=cycles["volume_bounces"].default,
        transparent_bounces=cycles["transparent_max_bounces"].default,
        caustics_reflective=cycles["caustics_reflective"].default,
        caustics_refractive=cycles["caustics_refractive"].default,
        light_tree=cycles["use_light_tree"].default,
        persistent_data=render["use_persistent_data"].default,
    )


def _configure_common(built: BuiltScene, seed: int, region: tuple[int, int, int, int] | None) -> None:
    scene = built.scene
    scene.render.use_motion_blur = False  # the vector pass needs it off
    scene.render.use_border = scene.render.use_crop_to_border = region is not None
    if region is not None:
        x0, y0, x1, y1 = region  # pixels from the top left; Blender's border is fractions from the bottom left
        width, height = scene.render.resolution_x, scene.render.resolution_y
        scene.render.border_min_x, scene.render.border_max_x = x0 / width, x1 / width
        scene.render.border_min_y, scene.render.border_max_y = 1 - y1 / height, 1 - y0 / height
    scene.cycles.seed = seed % (2**31)
    scene.cycles.use_animated_seed = True


def _set_volume_scale(built: BuiltScene, scale: float) -> None:
    for node in built.volume_scales:
        node.outputs["Value"].default_value = scale


def _enable_ground_truth_passes(layer, enabled: bool) -> None:
    layer.use_pass_z = enabled
    layer.use_pass_vector = enabled
    layer.use_pass_object_index = enabled


def use_views(built: BuiltScene, cameras: tuple[int, ...]) -> None:
    """One camera: a plain render from it. Several: one multiview render with a view per camera (view `camK`
    finds camera `camK` by its suffix `K`), so Cycles syncs the scene and builds its geometry once for all."""
    scene = built.scene
    render = scene.render
    scene.camera = built.cameras[cameras[0]]
    render.use_multiview = len(cameras) > 1
    if not render.use_multiview:
        return
    render.views_format = "MULTIVIEW"
    names = [built.cameras[c].name for c in cameras]
    for name in names:  # created in camera order, so the views render in it (their noise depends on the order)
        if name not in render.views:
            render.views.new(name).camera_suffix = _view_suffix(name)
    for view in render.views:
        view.use = view.name in names


def _view_suffix(camera_name: str) -> str:
    if not camera_name.startswith(CAMERA_BASE_NAME):
        raise ValueError(f"camera {camera_name!r}: a rig camera's name is {CAMERA_BASE_NAME!r} and its index")
    return camera_name[len(CAMERA_BASE_NAME) :]


def _render_stills(built: BuiltScene, cameras: tuple[int, ...], base: Path, kind: str) -> list[Path]:
    """Render the views and write one file per camera: kind 'png' (8-bit RGB) or 'exr' (multilayer, 32-bit)."""
    scene = built.scene
    settings = scene.render.image_settings
    if kind == "exr":
        settings.media_type = "MULTI_LAYER_IMAGE"
        settings.file_format = "OPEN_EXR_MULTILAYER"
        settings.color_depth = "32"
        settings.exr_codec = "ZIP"
    else:
        settings.media_type = "IMAGE"
        settings.file_format = "PNG"
        settings.color_mode = "RGB"
        settings.color_depth = "8"
    settings.views_format = "INDIVIDUAL"
    scene.render.use_file_extension = True
    scene.render.filepath = str(base)
    bpy.ops.render.render(write_still=True)
    if not scene.render.use_multiview:
        return [base.with_name(f"{base.name}.{kind}")]
    return [base.with_name(f"{base.name}{_view_suffix(built.cameras[c].name)}.{kind}") for c in cameras]


def configure_colour_render(built: BuiltScene, seed: int, region: tuple[int, int, int, int] | None = None) -> None:
    """Every render setting of the colour image, so a saved .blend renders what render_view does."""
    scene, settings = built.scene, built.settings
    _configure_common(built, seed, region)
    _enable_ground_truth_passes(scene.view_layers[0], False)
    if settings.engine == "cycles":
        _configure_cycles(
            scene, settings, settings.samples, settings.denoise, settings.max_bounces, built.compute_device
        )
    else:
        scene.render.engine = "BLENDER_EEVEE"
        scene.eevee.taa_render_samples = settings.samples
    scene.cycles.filter_width = 1.5  # Blender's default pixel filter for the colour image
    scene.view_settings.exposure = built.exposure_ev  # on the scene-linear image, before the view transform
    if built.shutter > 0:  # the rig's motion during the exposure, centred on the frame's time (the ground truth's)
        scene.render.use_motion_blur = True
        scene.render.motion_blur_position = "CENTER"
        scene.render.motion_blur_shutter = built.shutter


def auto_expose(built: BuiltScene, limit_ev: float, seed: int, log_path: Path) -> float:
    """Meter as a camera's auto exposure does, once per sequence: render frame 0 of the first camera at
    METERING_PERCENT of its size and METERING_SAMPLES samples at most, undenoised, read its scene-linear colour,
    and set the film exposure of every later colour render of `built` (auto_exposure_ev of the log-average
    luminance, within +-limit_ev). Returns that luminance. The ground truth does not depend on it."""
    scene, settings = built.scene, built.settings
    use_views(built, (0,))
    scene.frame_set(blender_frame(0))
    show_caustics(built, 0)
    with tempfile.TemporaryDirectory(prefix="aquasim_") as scratch, blender_output_to(log_path):
        configure_colour_render(built, seed)
        if settings.engine == "cycles":
            scene.cycles.samples = min(settings.samples, METERING_SAMPLES)
            scene.cycles.use_denoising = False
        scene.render.resolution_percentage = METERING_PERCENT
        try:
            channels = read_exr(_render_stills(built, (0,), Path(scratch) / "meter", "exr")[0])
        finally:
            scene.render.resolution_percentage = 100
    linear = np.stack([channels[f"ViewLayer.Combined.{c}"] for c in "RGB"], axis=-1)
    luminance = log_average_luminance(linear)
    built.exposure_ev = auto_exposure_ev(luminance, limit_ev)
    return luminance


def render_view(
    built: BuiltScene,
    camera: int,
    frame: int,
    seed: int,
    log_path: Path,
    ground_truth: bool = True,
    virtual_source: bool = False,
    region: tuple[int, int, int, int] | None = None,
) -> dict[str, np.ndarray]:
    """{'rgb': uint8 (H,W,3), 'depth': (H,W), 'vector': (H,W,4), 'object_index': (H,W)} of one view,
    plus 'virtual_source' (H,W): the id each pixel's reflected or refracted ray reaches, when asked for.

    ground_truth=False renders the colour image alone (bench/render.py measures what the passes cost);
    region=(x0, y0, x1, y1) renders and returns only those pixels (bench/render_quality.py's costly reference).
    """
    return render_views(built, (camera,), frame, seed, log_path, ground_truth, virtual_source, region)[0]


def render_stereo(
    built: BuiltScene, frame: int, seed: int, log_path: Path, ground_truth: bool = True, virtual_source: bool = False
) -> list[dict[str, np.ndarray]]:
    """render_view's arrays for both cameras of the rig, from one multiview render per pass."""
    return render_views(built, (0, 1), frame, seed, log_path, ground_truth, virtual_source)


def render_views(
    built: BuiltScene,
    cameras: tuple[int, ...],
    frame: int,
    seed: int,
    log_path: Path,
    ground_truth: bool = True,
    virtual_source: bool = False,
    region: tuple[int, int, int, int] | None = None,
) -> list[dict[str, np.ndarray]]:
    """render_view's arrays for each of the cameras, in their order."""
    scene = built.scene
    use_views(built, cameras)
    scene.frame_set(blender_frame(frame))
    show_caustics(built, frame)
    with tempfile.TemporaryDirectory(prefix="aquasim_") as scratch, blender_output_to(log_path):
        configure_colour_render(built, seed, region)
        pngs = _render_stills(built, cameras, Path(scratch) / "rgb", "png")
        outs = [{"rgb": cv2.imread(str(png), cv2.IMREAD_COLOR)[..., ::-1].copy()} for png in pngs]
        if not ground_truth:
            return outs
        exrs = _render_ground_truth(built, cameras, Path(scratch) / "passes", virtual_source)
        for out, exr in zip(outs, exrs):
            channels = read_exr(exr)
            passes = {name: np.stack([channels[c] for c in names], axis=-1) for name, names in PASS_CHANNELS.items()}
            out |= {
                "depth": passes["depth"][..., 0],
                "vector": passes["vector"],
                "object_index": passes["object_index"][..., 0],
            }
            if virtual_source:
                out["virtual_source"] = channels["ViewLayer.Combined.R"]
    return outs


def _render_ground_truth(built: BuiltScene, cameras: tuple[int, ...], base: Path, virtual_source: bool) -> list[Path]:
    """One sample at the pixel centre, at the frame's time, with no sky, no sun and the water's volume densities at
    zero: its depth, vector and object index passes are the first hit's. With virtual_source the same render also
    uses the virtual-source override, so its red channel is the instance id the camera ray reaches after the
    interface (0 for nothing); the override changes no first hit, so the passes stay the same."""
    scene = built.scene
    layer = scene.view_layers[0]
    world = scene.world
    bounces = 8 if virtual_source else 0
    _configure_cycles(scene, built.settings, samples=1, denoise=False, max_bounces=bounces, device=built.compute_device)
    scene.cycles.transmission_bounces = bounces
    scene.cycles.filter_width = 0.01
    scene.render.use_motion_blur = False  # the vector pass needs it off
    _enable_ground_truth_passes(layer, True)
    if virtual_source:
        layer.material_override = built.virtual_source_material
    scene.world = None  # no first hit depends on the lights, and without them Cycles syncs and samples less
    built.sun.hide_render = True
    _set_volume_scale(built, 0.0)
    try:
        return _render_stills(built, cameras, base, "exr")
    finally:
        layer.material_override = None
        scene.world = world
        built.sun.hide_render = False
        _set_volume_scale(built, 1.0)
