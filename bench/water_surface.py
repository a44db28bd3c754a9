"""The adaptive water surface against the uniform grid, side by side, with PSNR against two seeds' noise.

Run: .venv/bin/python bench/water_surface.py [--scenes harbor reef] [--preset preview] [--frame 1]
             [--image docs/images/water_surface.png]

Per scene, one view (cam0, colour only) of one frame is rendered three times: the grid at Cycles seeds 0 and 1,
and the adaptive surface at seed 0 and 1. `grid seeds` is the PSNR of the grid's two seeds: the noise floor.
`same seed` is the adaptive surface against the grid at seed 0: it passes when it is above the floor (the two
surfaces differ by less than two renders of the grid do). `other seed` is the adaptive at seed 1 against the
grid at seed 0: with independent noise it should equal the floor, and falls below it by what the geometry adds.
The image holds, per scene, the grid, the adaptive surface and their difference (x4), at seed 0.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from aquasim.render.blender import build_scene, render_view
from aquasim.render.settings import PRESETS
from aquasim.scene.spec import load_scene, sample_scene


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(float) - b.astype(float)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def renders(scene: str, preset: str, frame: int, log: Path) -> dict[tuple[str, int], np.ndarray]:
    """(water_mesh, seed) -> cam0's colour image of `frame` of the scene's sequence of seed 0."""
    images = {}
    for mesh in ("grid", "adaptive"):
        settings = replace(PRESETS[preset], water_mesh=mesh)
        desc = sample_scene(load_scene(scene), 0, frame + 1, settings.width, settings.height)
        built = build_scene(desc, settings)
        for seed in (0, 1):
            images[mesh, seed] = render_view(built, 0, frame, seed, log, ground_truth=False)["rgb"]
    return images


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=["harbor", "reef"])
    parser.add_argument("--preset", default="preview", choices=list(PRESETS))
    parser.add_argument("--frame", type=int, default=1)
    parser.add_argument("--image", type=Path, help="write the side-by-side figure here (PNG)")
    args = parser.parse_args()
    rows = []
    print(f"{args.preset}, frame {args.frame}, cam0; PSNR dB: grid seeds (floor), same seed, other seed")
    with tempfile.TemporaryDirectory() as scratch:
        for scene in args.scenes:
            images = renders(scene, args.preset, args.frame, Path(scratch) / "blender.log")
            floor = psnr(images["grid", 1], images["grid", 0])
            same = psnr(images["adaptive", 0], images["grid", 0])
            other = psnr(images["adaptive", 1], images["grid", 0])
            verdict = "passes" if same > floor else "FAILS"
            print(f"  {scene:10s} {floor:6.2f} {same:6.2f} {other:6.2f}   same seed above the floor: {verdict}")
            difference = np.clip(4 * np.abs(images["adaptive", 0].astype(int) - images["grid", 0]), 0, 255)
            rows.append(np.concatenate([images["grid", 0], images["adaptive", 0], difference.astype(np.uint8)], 1))
    if args.image is not None:
        args.image.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(args.image), np.concatenate(rows, axis=0)[..., ::-1])
        print(f"wrote {args.image} (per row: grid, adaptive, 4 x |difference|)")


if __name__ == "__main__":
    main()
