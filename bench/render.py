"""Seconds per stereo frame of the harbor scene for each preset, and what the ground-truth passes add.

Run: .venv/bin/python bench/render.py [--presets tiny preview final] [--frames 2]
Each preset renders `frames` stereo frames after one warm-up frame, once with the
ground truth (colour + one-sample pass render) and once colour only.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from aquasim.blender import build_scene, render_view
from aquasim.scene_spec import load_scene, sample_scene
from aquasim.settings import PRESETS


def seconds_per_stereo_frame(built, frames: int, ground_truth: bool, log: Path) -> float:
    render_view(built, 0, 0, seed=0, log_path=log, ground_truth=ground_truth)  # warm-up: kernels, BVH, caches
    start = time.perf_counter()
    for frame in range(1, frames + 1):
        for camera in (0, 1):
            render_view(built, camera, frame, seed=0, log_path=log, ground_truth=ground_truth)
    return (time.perf_counter() - start) / frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=list(PRESETS), choices=list(PRESETS))
    parser.add_argument("--frames", type=int, default=2)
    args = parser.parse_args()
    spec = load_scene("harbor")
    print(f"{'preset':8s} {'resolution':>10s} {'samples':>7s} {'s/stereo frame':>15s} {'colour only':>12s} "
          f"{'passes add':>10s}")
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for name in args.presets:
            settings = PRESETS[name]
            desc = sample_scene(spec, seed=0, n_frames=args.frames + 1, width=settings.width, height=settings.height)
            built = build_scene(desc, settings)
            with_gt = seconds_per_stereo_frame(built, args.frames, True, log)
            colour = seconds_per_stereo_frame(built, args.frames, False, log)
            print(f"{name:8s} {settings.width:>5d}x{settings.height:<4d} {settings.samples:>7d} {with_gt:>15.2f} "
                  f"{colour:>12.2f} {100 * (with_gt / colour - 1):>9.1f}%", flush=True)


if __name__ == "__main__":
    main()
