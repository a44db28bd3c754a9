"""Seconds per stereo frame of the harbor scene for each preset, and what the ground-truth passes
and the optional virtual_labels layer add.

Run: .venv/bin/python bench/render.py [--presets tiny preview final] [--frames 2]
Each preset renders `frames` stereo frames after one warm-up frame, both cameras in one multiview
render per pass as a render job does: colour only, with the ground truth (colour + one-sample pass
render), and with virtual labels too.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.settings import PRESETS
from aquasim.scene.spec import load_scene, sample_scene


def seconds_per_stereo_frame(built, frames: int, log: Path, **layers) -> float:
    render_stereo(built, 0, seed=0, log_path=log, **layers)  # warm-up: kernels, BVH, caches
    start = time.perf_counter()
    for frame in range(1, frames + 1):
        render_stereo(built, frame, seed=0, log_path=log, **layers)
    return (time.perf_counter() - start) / frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--presets",
        nargs="+",
        default=["tiny", "preview", "final"],
        choices=list(PRESETS),
        help="default: tiny preview final (high takes minutes a view)",
    )
    parser.add_argument("--frames", type=int, default=2)
    args = parser.parse_args()
    spec = load_scene("harbor")
    print(
        f"{'preset':8s} {'resolution':>10s} {'samples':>7s} {'colour only':>12s} {'+ ground truth':>15s} "
        f"{'(adds)':>8s} {'+ virtual labels':>17s} {'(adds)':>8s}"
    )
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for name in args.presets:
            settings = PRESETS[name]
            desc = sample_scene(spec, seed=0, n_frames=args.frames + 1, width=settings.width, height=settings.height)
            built = build_scene(desc, settings)
            colour = seconds_per_stereo_frame(built, args.frames, log, ground_truth=False)
            with_gt = seconds_per_stereo_frame(built, args.frames, log)
            with_vl = seconds_per_stereo_frame(built, args.frames, log, virtual_source=True)
            print(
                f"{name:8s} {settings.width:>5d}x{settings.height:<4d} {settings.samples:>7d} {colour:>12.2f} "
                f"{with_gt:>15.2f} {100 * (with_gt / colour - 1):>7.0f}% {with_vl:>17.2f} "
                f"{100 * (with_vl / with_gt - 1):>7.0f}%",
                flush=True,
            )


if __name__ == "__main__":
    main()
