"""Contact sheet of what a camera just under the surface sees, each part of the scene off and on.

Run: .venv/bin/python bench/underwater_sheet.py [--size 192x108] [--volume-bounces 2] [--out docs/images/...]

Rows, each rendered through the dataset pipeline (render_sequence) at the tiny preset's samples and bounces:
1. the floor from 1 m above it, 35 deg down: flat (before), rippled sand, rock, mud, seagrass;
2. from 1.5 m deep, 8 deg up: the surface's underside outside Snell's window mirrors the floor and what stands
   on it (total internal reflection), the sky shows through the window: before (flat floor, nothing on it) and
   after (sand, a pile, a mooring, kelp, a fish school), with the after view's labels and mask;
3. the after view in turbid water (Jerlov 3C) at volume_bounces 0 (before) and --volume-bounces (after), and in
   the clear water of row 2 under a surface without its ripple texture: a sharp mirror.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from aquasim.contract.files import read_png, write_png
from aquasim.render.jobs import render_sequence
from aquasim.render.settings import preset
from aquasim.scene import jerlov
from aquasim.scene.camera import Intrinsics, StereoRig, look_at, parse_resolution
from aquasim.scene.description import FLOOR_KINDS, Floor, SceneDescription, SurfaceTexture, Water
from aquasim.scene.objects import make_object
from aquasim.scene.seabed import floor_of
from aquasim.scene.submerged import fitted_to_depth

DEPTH_M = 5.0
WATER = Water(size_m=40.0, bottom_m=-DEPTH_M - 1.0, grid_step_m=0.5)


def _placed(category, instance_id, xyz, medium):
    pose = np.eye(4)
    pose[:3, 3] = xyz
    rng = np.random.default_rng(instance_id)
    return fitted_to_depth(make_object(category, instance_id, medium, pose[None], rng), DEPTH_M)


STRUCTURE = (
    ("pile", (-2.2, 7.0, 0.0), "above"),
    ("mooring", (2.0, 9.0, 0.0), "above"),
    ("kelp", (0.6, 5.0, -DEPTH_M), "floor"),
    ("fish_school", (1.2, 6.5, -2.0), "below"),
)


def _view(name, eye, target, size, floor: Floor, objects=(), water: Water = WATER) -> SceneDescription:
    intrinsics = Intrinsics(*size, np.radians(75.0))
    cam0 = look_at(eye, target)
    cam1 = cam0 @ np.linalg.inv(StereoRig(intrinsics, 0.12).T_cam1_cam0)
    poses = np.stack([np.stack([cam0, cam0]), np.stack([cam1, cam1])])
    return SceneDescription(name, 1, 30.0, intrinsics, poses, water=water, floor=floor, objects=tuple(objects))


def _render(desc, settings, root: Path) -> dict[str, np.ndarray]:
    entry = render_sequence(desc, settings, root, f"{desc.name}/seq_0000", "test")
    files = entry["frames"][0]["cam0"]
    return {layer: read_png(root / files[layer]) for layer in ("rgb", "labels", "mask")}


def _labels_colour(labels: np.ndarray) -> np.ndarray:
    """Instance ids as colours: background black, the interface blue, objects by a fixed palette."""
    palette = np.array(
        [[0, 0, 0], [40, 90, 230], [230, 80, 40], [240, 200, 40], [60, 200, 90], [150, 150, 150], [200, 70, 200]]
    )
    return palette[np.minimum(labels, len(palette) - 1)].astype(np.uint8)


def _row(tiles: list[tuple[str, np.ndarray]]) -> np.ndarray:
    out = []
    for caption, tile in tiles:
        tile = np.ascontiguousarray(np.repeat(tile[..., None], 3, axis=-1) if tile.ndim == 2 else tile)
        cv2.putText(tile, caption, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
        out.append(tile)
    return np.concatenate(out, axis=1)


def sheet(size, volume_bounces: int, root: Path) -> np.ndarray:
    settings = replace(preset("tiny"), width=size[0], height=size[1])
    floors = [
        (
            kind,
            _render(_view(f"floor_{kind}", (0, 0, -4.0), (0, 1.4, -5.0), size, floor_of(kind, 5.0, 2)), settings, root),
        )
        for kind in FLOOR_KINDS
    ]
    up_target = (0.0, 6.0, -1.5 + 6.0 * np.tan(np.radians(8.0)))
    objects = [_placed(c, 2 + k, xyz, medium) for k, (c, xyz, medium) in enumerate(STRUCTURE)]
    before = _render(_view("before", (0, 0, -1.5), up_target, size, floor_of("flat", DEPTH_M, 0)), settings, root)
    sand = floor_of("sand", DEPTH_M, 2)
    after = _render(_view("after", (0, 0, -1.5), up_target, size, sand, objects), settings, root)
    absorption, scattering = jerlov.coefficients_rgb("3C")
    turbid = replace(WATER, jerlov_type="3C", absorption_rgb_per_m=absorption, scattering_rgb_per_m=scattering)
    haze = [
        _render(
            _view(f"haze_{b}", (0, 0, -1.5), up_target, size, sand, objects, turbid),
            replace(settings, volume_bounces=b, max_bounces=max(settings.max_bounces, b)),
            root,
        )
        for b in (0, volume_bounces)
    ]
    calm = replace(WATER, texture=SurfaceTexture(strength=0.0))
    mirror = _render(_view("mirror", (0, 0, -1.5), up_target, size, sand, objects, calm), settings, root)
    blank = np.zeros_like(before["rgb"])
    rows = [
        _row([(f"floor: {k}", f["rgb"]) for k, f in floors]),
        _row(
            [
                ("before: flat, empty", before["rgb"]),
                ("after: sand + structure", after["rgb"]),
                ("after: labels", _labels_colour(after["labels"])),
                ("after: mask (virtual)", after["mask"]),
                ("", blank),
            ]
        ),
        _row(
            [
                ("3C, volume_bounces 0", haze[0]["rgb"]),
                (f"3C, volume_bounces {volume_bounces}", haze[1]["rgb"]),
                ("no ripple texture", mirror["rgb"]),
                ("its labels", _labels_colour(mirror["labels"])),
                ("", blank),
            ]
        ),
    ]
    return np.concatenate(rows, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=parse_resolution, default=(192, 108))
    parser.add_argument("--volume-bounces", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("docs/images/underwater_parts.png"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        image = sheet(args.size, args.volume_bounces, Path(scratch))
    write_png(args.out, image)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
