"""What volume bounces buy under water: PSNR and seconds per view at volume_bounces 0, 1, 2, 4 and 8.

Run: .venv/bin/python bench/underwater_haze.py [--size 96x54] [--types IB 3C] [--repeats 3]
                                              [--reference-samples 512] [--figure docs/images/underwater_haze.png]

One hand-built view from 2 m under calm water, looking 5 deg down past a pile, a mooring and kelp towards
boulders on rippled sand 5 m deep, per Jerlov type. Each row is the tiny preset (the dataset's) with only
volume_bounces changed (and max_bounces, which caps it, raised to it past the preset's 4); the reference is the
same view at --reference-samples samples, no denoising, 32 volume bounces (max_bounces 40) and another seed,
so PSNR (8-bit RGB) measures how far each row is from converged multiple scattering. Time: the median over
--repeats colour renders of one view (no ground truth), after one warm-up render of the row; rows alternate
within each round, so a drifting load hits them alike.
"""

from __future__ import annotations

import argparse
import statistics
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
from aquasim.scene.camera import Intrinsics, StereoRig, look_at, parse_resolution
from aquasim.scene.description import SceneDescription, Water
from aquasim.scene.objects import make_object
from aquasim.scene.seabed import floor_of
from aquasim.scene.submerged import fitted_to_depth

BOUNCES = (0, 1, 2, 4, 8)
DEPTH_M = 5.0


def _placed(category, instance_id, xyz, medium):
    pose = np.eye(4)
    pose[:3, 3] = xyz
    rng = np.random.default_rng(instance_id)
    return fitted_to_depth(make_object(category, instance_id, medium, pose[None], rng), DEPTH_M)


def haze_scene(water_type: str, width: int, height: int) -> SceneDescription:
    absorption, scattering = jerlov.coefficients_rgb(water_type)
    water = Water(
        size_m=40.0,
        bottom_m=-DEPTH_M - 1.0,
        grid_step_m=0.5,
        jerlov_type=water_type,
        absorption_rgb_per_m=absorption,
        scattering_rgb_per_m=scattering,
    )
    objects = (
        _placed("pile", 2, (-1.8, 6.0, 0.0), "above"),
        _placed("mooring", 3, (1.5, 8.0, 0.0), "above"),
        _placed("kelp", 4, (0.4, 4.5, -DEPTH_M), "floor"),
        _placed("boulders", 5, (2.5, 6.5, -DEPTH_M), "floor"),
    )
    intrinsics = Intrinsics(width, height, np.radians(75.0))
    cam0 = look_at((0.0, 0.0, -2.0), (0.0, 6.0, -2.0 - 6.0 * np.tan(np.radians(5.0))))
    cam1 = cam0 @ np.linalg.inv(StereoRig(intrinsics, 0.12).T_cam1_cam0)
    poses = np.stack([np.stack([cam0, cam0]), np.stack([cam1, cam1])])
    floor = floor_of("sand", DEPTH_M, seed=1)
    return SceneDescription("haze", 1, 30.0, intrinsics, poses, water=water, floor=floor, objects=objects)


def colour(desc, settings, seed: int, log: Path) -> tuple[np.ndarray, float]:
    """cam0's 8-bit image and the render's wall seconds (the scene built beforehand, not timed)."""
    built = build_scene(desc, settings)
    start = time.perf_counter()
    rgb = render_view(built, 0, 0, seed=seed, log_path=log, ground_truth=False)["rgb"]
    return rgb, time.perf_counter() - start


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    mse = float(np.mean((image.astype(float) - reference.astype(float)) ** 2))
    return 10.0 * np.log10(255.0**2 / mse) if mse > 0 else float("inf")


def measure(water_type: str, size, repeats: int, reference_samples: int, log: Path) -> dict:
    desc = haze_scene(water_type, *size)
    tiny = preset("tiny", width=size[0], height=size[1])
    rows = {b: replace(tiny, volume_bounces=b, max_bounces=max(tiny.max_bounces, b)) for b in BOUNCES}
    reference_settings = replace(
        tiny, samples=reference_samples, denoise=False, adaptive_threshold=0.0, max_bounces=40, volume_bounces=32
    )
    reference, reference_s = colour(desc, reference_settings, seed=7, log=log)
    images, times = {}, {b: [] for b in BOUNCES}
    for b in BOUNCES:
        images[b], _ = colour(desc, rows[b], seed=0, log=log)  # warm-up, and the image PSNR is taken of
    for _ in range(repeats):
        for b in BOUNCES:
            times[b].append(colour(desc, rows[b], seed=0, log=log)[1])
    return {
        "reference": reference,
        "reference_s": reference_s,
        "rows": {b: (images[b], psnr(images[b], reference), statistics.median(times[b])) for b in BOUNCES},
    }


def figure(results: dict, path: Path) -> None:
    """Per type a row: the reference, then each volume_bounces row, each captioned."""
    lines = []
    for water_type, result in results.items():
        tiles = [(f"{water_type} reference", result["reference"])]
        tiles += [(f"vb {b}: {p:.1f} dB", image) for b, (image, p, _) in result["rows"].items()]
        scaled = [cv2.resize(t, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST) for _, t in tiles]
        for (caption, _), tile in zip(tiles, scaled):
            cv2.putText(tile, caption, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        lines.append(np.concatenate(scaled, axis=1))
    write_png(path, np.concatenate(lines, axis=0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=parse_resolution, default=(96, 54))
    parser.add_argument("--types", nargs="+", default=["IB", "3C"], choices=jerlov.TYPES)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reference-samples", type=int, default=512)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        results = {t: measure(t, args.size, args.repeats, args.reference_samples, log) for t in args.types}
    print("| type | volume_bounces | PSNR (dB) | s per view | x of 0 | mean level |")
    print("|---|---|---|---|---|---|")
    for water_type, result in results.items():
        base = result["rows"][0][2]
        for b, (image, p, seconds) in result["rows"].items():
            print(f"| {water_type} | {b} | {p:.2f} | {seconds:.2f} | {seconds / base:.2f} | {image.mean():.1f} |")
        print(f"| {water_type} | reference | - | {result['reference_s']:.1f} | - | {result['reference'].mean():.1f} |")
    if args.figure:
        figure(results, args.figure)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
