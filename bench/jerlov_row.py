"""One frame per Jerlov water type, and what each costs against the free-colour water: CPU and wall seconds
per view (colour and ground truth, as a dataset renders it) of one harbor sequence seen from below the surface
at the preview preset, its water swapped for each type and nothing else changed; and a figure of the frames.

At volume_bounces 0 (the presets' value until 2026-12-22) light scatters in the water once: light scattered out
of a ray is lost, so turbid water renders far darker than it is. A second row renders the same frames with more
volume bounces.

Run: .venv/bin/python bench/jerlov_row.py [--size 240x135] [--seed 3] [--volume-bounces 0 4]
                                          [--figure docs/images/jerlov.png]
Every frame renders the same sampled sequence (objects, rig, light, waves), after one warm-up view; the ratio
is of CPU seconds (all render threads), against the free-colour frame (the scene's own water) of the same row.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from aquasim.contract.files import write_png
from aquasim.render.blender import build_scene, render_view
from aquasim.render.settings import preset
from aquasim.scene import jerlov
from aquasim.scene.camera import parse_resolution
from aquasim.scene.spec import load_scene, sample_scene


def variants(desc):
    """(caption, SceneDescription) of the same sequence with its own free water, then each Jerlov type."""
    yield "free colour", desc
    for water_type in jerlov.TYPES:
        absorption, scattering = jerlov.coefficients_rgb(water_type)
        yield (
            water_type,
            replace(
                desc,
                water=replace(
                    desc.water, jerlov_type=water_type, absorption_rgb_per_m=absorption, scattering_rgb_per_m=scattering
                ),
            ),
        )


def seconds_per_view(desc, settings, log: Path) -> tuple[float, float, np.ndarray]:
    """CPU and wall seconds of the second view (the first warms kernels and the BVH up), and its colour image.
    CPU seconds, summed over Blender's threads, are what a shared machine's load disturbs least."""
    built = build_scene(desc, settings)
    render_view(built, 0, 0, seed=0, log_path=log)
    cpu, wall = time.process_time(), time.perf_counter()
    rgb = render_view(built, 0, 0, seed=0, log_path=log)["rgb"]
    return time.process_time() - cpu, time.perf_counter() - wall, rgb


def _captioned(rgb: np.ndarray, caption: str) -> np.ndarray:
    """The frame with its caption in a white band underneath."""
    band = np.full((24, rgb.shape[1], 3), 255, np.uint8)
    (width, _), _ = cv2.getTextSize(caption, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    cv2.putText(
        band, caption, ((rgb.shape[1] - width) // 2, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA
    )
    return np.vstack([rgb, band])


def _title(width: int, text: str) -> np.ndarray:
    band = np.full((26, width, 3), 255, np.uint8)
    cv2.putText(band, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (20, 20, 20), 1, cv2.LINE_AA)
    return band


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", default="240x135", help="WIDTHxHEIGHT of each frame")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument(
        "--volume-bounces", type=int, nargs="+", default=[0, 4], help="one row per value; the preview preset's own is 0"
    )
    parser.add_argument("--figure", type=Path, help="write the frames, each type under its frame, a row per value")
    args = parser.parse_args()
    width, height = parse_resolution(args.size)
    desc = sample_scene(load_scene("harbor"), args.seed, 1, width, height, camera="below")
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for bounces in args.volume_bounces:
            settings = preset("preview", width=width, height=height, volume_bounces=bounces)
            print(
                f"harbor seed {args.seed} from below, preview {width}x{height}, {settings.samples} samples, "
                f"volume_bounces {bounces}"
            )
            print(f"{'water':12s} {'CPU s':>7s} {'wall s':>7s} {'CPU vs free':>12s}")
            tiles, free_cpu = [], None
            for caption, variant in variants(desc):
                cpu, wall, rgb = seconds_per_view(variant, settings, log)
                free_cpu = free_cpu or cpu
                print(f"{caption:12s} {cpu:>7.2f} {wall:>7.2f} {cpu / free_cpu:>11.2f}x", flush=True)
                tiles.append(_captioned(rgb, caption))
            gap = np.full((tiles[0].shape[0], 4, 3), 255, np.uint8)
            strip = np.hstack([part for tile in tiles for part in (tile, gap)][:-1])
            rows.append(np.vstack([_title(strip.shape[1], f"preview preset, volume_bounces {bounces}"), strip]))
    if args.figure:
        write_png(args.figure, np.vstack(rows))
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
