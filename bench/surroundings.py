"""What the surroundings cost: seconds per stereo frame of one harbor sequence at the preview preset, plain
(procedural sky, no clouds, no shore: the scene as it was) against clouds, a bank with trees, a quay with a
skyline, and each of Blender's bundled HDRIs; and a figure of the frame under each.

Run: .venv/bin/python bench/surroundings.py [--frames 1] [--figure docs/images/environments.png]
Every row renders the same sampled sequence (objects, rig, water), colour and ground truth, after one
warm-up view; the ratio is against the plain row of the same run.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from aquasim.contract.files import write_png
from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.settings import PRESETS
from aquasim.scene.description import BUNDLED_HDRIS, Environment
from aquasim.scene.shore import Shore, shore_objects
from aquasim.scene.spec import load_scene, sample_scene

SHORE_CATEGORIES = ("bank", "quay", "skyline", "tree_line")


def variants(desc):
    """(name, SceneDescription) of the same sequence in each surrounding."""
    own = tuple(o for o in desc.objects if o.category not in SHORE_CATEGORIES)
    plain = replace(desc, environment=Environment(), objects=own)
    heading = math.atan2(*(desc.cam_poses[0, 0][:2, 2][::-1]))  # where cam0 looks, in the water plane
    first = 2 + len(own)
    floor = desc.floor.depth_m

    def with_shore(shore):
        return replace(plain, objects=own + shore_objects(shore, first, floor))

    yield "plain", plain
    yield "clouds 0.5", replace(plain, environment=Environment(cloud_coverage=0.5))
    yield (
        "bank + 30 trees",
        with_shore(
            Shore(kind="bank", distance_m=22.0, span_rad=math.radians(160.0), bearing_rad=heading, trees=30, seed=1)
        ),
    )
    yield (
        "quay + 10 buildings",
        with_shore(
            Shore(
                kind="quay",
                distance_m=22.0,
                span_rad=math.radians(160.0),
                bearing_rad=heading,
                height_m=1.5,
                buildings=10,
                seed=1,
            )
        ),
    )
    for name in BUNDLED_HDRIS:
        yield (
            f"hdri {name}",
            replace(plain, environment=Environment(source=name), light=replace(desc.light, sun_strength=0.0)),
        )


def seconds_per_stereo_frame(desc, settings, frames: int, log: Path) -> tuple[float, np.ndarray]:
    built = build_scene(desc, settings)
    first = render_stereo(built, 0, seed=0, log_path=log)[0]  # warm-up: kernels, BVH, importance map
    start = time.perf_counter()
    for frame in range(1, frames + 1):
        render_stereo(built, frame, seed=0, log_path=log)
    return (time.perf_counter() - start) / frames, first["rgb"]


def captioned(rgb: np.ndarray, caption: str) -> np.ndarray:
    tile = rgb.copy()
    cv2.rectangle(tile, (0, 0), (tile.shape[1], 22), (255, 255, 255), -1)
    cv2.putText(tile, caption, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA)
    return tile


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=1)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--figure", type=Path, help="write a contact sheet of the first view under each row")
    args = parser.parse_args()
    settings = PRESETS["preview"]
    desc = sample_scene(
        load_scene("harbor"), args.seed, args.frames + 1, settings.width, settings.height, camera="above"
    )
    print(f"harbor seed {args.seed}, preview {settings.width}x{settings.height}, {settings.samples} samples")
    print(f"{'surroundings':22s} {'s/stereo frame':>15s} {'vs plain':>9s}")
    tiles, plain_seconds = [], None
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for name, variant in variants(desc):
            seconds, rgb = seconds_per_stereo_frame(variant, settings, args.frames, log)
            plain_seconds = plain_seconds or seconds
            print(f"{name:22s} {seconds:>15.2f} {seconds / plain_seconds:>8.2f}x", flush=True)
            tiles.append(captioned(rgb, name))
    if args.figure:
        columns = 4
        tiles += [np.full_like(tiles[0], 255)] * (-len(tiles) % columns)
        rows = [np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)]
        sheet = np.vstack(rows)
        write_png(
            args.figure, cv2.resize(sheet, (sheet.shape[1] // 2, sheet.shape[0] // 2), interpolation=cv2.INTER_AREA)
        )
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
