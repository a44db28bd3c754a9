"""A clean frame beside the same frame through a real camera, and what each camera effect costs to render.

Run: .venv/bin/python bench/camera_effects.py [--resolution 480x270] [--figure docs/images/camera_effects.png]

One harbor sequence (seed 4, the preview preset) rendered through the render job (render_sequence, as
`aquasim render` does) six times: clean (a pinhole, no sensor, no blur), then with each effect alone
(the sensor: exposure, white balance, shot, read and row noise and JPEG; motion blur over half a frame;
a barrel lens; auto exposure, whose metering render every worker's share of a sequence pays once), then the
first three together. Frame 0 is rendered first (kernels, caches), then frame 1 is timed the
way a worker renders it, scene build included (the same for every variant but the lens's larger render).
Prints seconds per stereo frame and the ratio to clean; the figure shows frame 1 of cam0 of each.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from surroundings import captioned  # bench/, the script's own folder, is first on sys.path

from aquasim.contract.files import read_png, write_png
from aquasim.render.jobs import render_sequence
from aquasim.render.settings import PRESETS
from aquasim.scene.description import ImageNoise
from aquasim.scene.spec import load_scene, sample_scene

SENSOR = ImageNoise(
    full_well_e=1500.0,
    read_noise_e=6.0,
    row_noise_e=2.0,
    exposure_ev=-0.4,
    white_balance=(1.12, 1.0, 0.86),
    jpeg_quality=55,
)
LENS = (-0.28, 0.07, 0.0005, -0.0004)  # a wide-angle action camera's barrel
PINHOLE = (0.0, 0.0, 0.0, 0.0)


def variants(desc):
    clean = replace(desc, noise=ImageNoise(), shutter=0.0, distortion=(PINHOLE, PINHOLE))
    return {
        "clean": clean,
        "sensor": replace(clean, noise=SENSOR),
        "motion blur": replace(clean, shutter=0.5),
        "lens": replace(clean, distortion=(LENS, LENS)),
        "auto exposure": replace(clean, noise=ImageNoise(auto_exposure_limit_ev=8.0)),
        "all three": replace(clean, noise=SENSOR, shutter=0.5, distortion=(LENS, LENS)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resolution", default="480x270")
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args()
    width, height = (int(v) for v in args.resolution.split("x"))
    settings = replace(PRESETS["preview"], width=width, height=height)
    desc = sample_scene(load_scene("harbor"), seed=4, n_frames=2, width=width, height=height, camera="above")
    tiles, seconds = [], {}
    with tempfile.TemporaryDirectory() as scratch:
        for name, variant in variants(desc).items():
            root = Path(scratch) / name.replace(" ", "_")
            render_sequence(variant, settings, root, "seq", "train", frames=range(1))  # build and warm-up
            start = time.perf_counter()
            render_sequence(variant, settings, root, "seq", "train", frames=range(1, 2))
            seconds[name] = time.perf_counter() - start
            tiles.append(captioned(read_png(root / "seq" / "cam0" / "rgb" / "000001.png"), name))
            print(
                f"{name:12s} {seconds[name]:7.2f} s per stereo frame (with its scene build)  "
                f"{seconds[name] / seconds['clean']:5.2f}x clean",
                flush=True,
            )
    if args.figure:
        gap = np.full((height, 4, 3), 255, np.uint8)
        write_png(args.figure, np.concatenate([part for tile in tiles for part in (tile, gap)][:-1], axis=1))
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
