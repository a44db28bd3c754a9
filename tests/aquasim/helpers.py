"""Helpers for tests that render hand-built scenes for real (tiny frames, few samples) and read the files back."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from aquasim.contract.files import read_exr, read_png
from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import Intrinsics, StereoRig, look_at

FAST = RenderSettings(width=96, height=54, samples=1, denoise=False, max_bounces=2, transmission_bounces=2)


def stereo_poses(T_world_cam0_frames: list[np.ndarray], baseline: float = 0.12) -> np.ndarray:
    """(2, n, 4, 4) poses of a rectified rig from cam0's poses: cam1 sits baseline along cam0's +x."""
    T_cam0_cam1 = np.linalg.inv(StereoRig(Intrinsics(8, 8, 1.0), baseline).T_cam1_cam0)
    cam0 = np.stack(T_world_cam0_frames)
    return np.stack([cam0, cam0 @ T_cam0_cam1])


def still(eye, target, frames: int = 1) -> np.ndarray:
    """Poses of a rig that does not move (frames + 1 poses, for the forward flow of the last frame)."""
    return stereo_poses([look_at(eye, target)] * (frames + 1))


def read_frame(root: Path, seq: str, frame: int = 0, cam: str = "cam0") -> dict:
    base = root / seq / cam
    return {
        "rgb": read_png(base / "rgb" / f"{frame:06d}.png"),
        "mask": read_png(base / "mask" / f"{frame:06d}.png"),
        "labels": read_png(base / "labels" / f"{frame:06d}.png"),
        "depth": read_exr(base / "depth" / f"{frame:06d}.exr")["Z"],
        "flow": np.stack([read_exr(base / "flow" / f"{frame:06d}.exr")[c] for c in "uv"], axis=-1),
    }


def intrinsics(width=FAST.width, height=FAST.height, fov_deg=75.0) -> Intrinsics:
    return Intrinsics(width, height, math.radians(fov_deg))


def render_linear_rgb(built, seed: int = 1) -> np.ndarray:
    """Scene-linear colour (H x W x 3) of the built scene's current camera and frame, with the colour render's own
    settings, read back from a 32-bit EXR: the light itself, before any view transform or 8-bit rounding."""
    import bpy

    from aquasim.render.blender.render import configure_colour_render

    configure_colour_render(built, seed=seed)
    bpy.ops.render.render(write_still=False)
    image = built.scene.render.image_settings
    image.media_type = "MULTI_LAYER_IMAGE"
    image.file_format = "OPEN_EXR_MULTILAYER"
    image.color_depth = "32"
    with tempfile.TemporaryDirectory() as scratch:
        path = Path(scratch) / "combined.exr"
        bpy.data.images["Render Result"].save_render(str(path), scene=built.scene)
        channels = read_exr(path)
    return np.stack([channels[f"ViewLayer.Combined.{c}"] for c in "RGB"], axis=-1)


def render_colour(desc, settings: RenderSettings) -> np.ndarray:
    """cam0's 8-bit colour image of frame 0, seeded as a dataset render seeds it: for the tests that compare images
    alone, without the second view and the ground-truth passes a dataset render adds (a third of its time)."""
    from aquasim.render.blender import build_scene, render_view

    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        return render_view(build_scene(desc, settings), 0, 0, seed=desc.seed, log_path=log, ground_truth=False)["rgb"]
