"""What OpenImageDenoise's settings cost and give at `make dataset`'s size: CPU time and PSNR per setting.

Run: .venv/bin/python bench/denoise.py [--resolution 192x108] [--samples 4] [--reference-samples 512]

Four scenes (harbor and open_sea from above, reef and pond from below), both cameras of frame 1. Each
setting renders the colour images at `samples` with the same seed; the reference is an undenoised render
at `reference_samples` without adaptive sampling and with another seed. PSNR of the 8-bit images against
it, averaged over the scenes (the reference's own noise caps every row alike), and CPU seconds (every
thread) per stereo colour render, after a warm-up frame. Takes about 15 minutes on 2 busy cores.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.settings import PRESETS, RenderSettings
from aquasim.scene.spec import load_scene, sample_scene

VIEWS = (("harbor", "above", 1), ("reef", "below", 2), ("open_sea", "above", 3), ("pond", "below", 4))
REFERENCE_SEED, SEED = 99, 7


def settings_rows(base: RenderSettings) -> dict[str, RenderSettings]:
    return {
        f"{quality}/{prefilter}": replace(base, denoise_quality=quality, denoise_prefilter=prefilter)
        for quality, prefilter in (("high", "accurate"), ("balanced", "fast"), ("fast", "fast"), ("fast", "none"))
    } | {"no denoising": replace(base, denoise=False)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--resolution", default="192x108")
    parser.add_argument("--samples", type=int, default=4)
    parser.add_argument("--reference-samples", type=int, default=512)
    args = parser.parse_args()
    width, height = (int(v) for v in args.resolution.split("x"))
    base = replace(
        PRESETS["tiny"],
        width=width,
        height=height,
        samples=args.samples,
        denoise_quality="high",
        denoise_prefilter="accurate",
    )
    rows = settings_rows(base)
    psnr = {name: [] for name in rows}
    cpu = dict.fromkeys(rows, 0.0)
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for scene, camera, seed in VIEWS:
            desc = sample_scene(load_scene(scene), seed=seed, n_frames=3, width=width, height=height, camera=camera)
            reference_settings = replace(base, samples=args.reference_samples, adaptive_threshold=0.0, denoise=False)
            built = build_scene(desc, reference_settings)
            reference = [
                v["rgb"].astype(float) for v in render_stereo(built, 1, REFERENCE_SEED, log, ground_truth=False)
            ]
            for name, settings in rows.items():
                row = replace(built, settings=settings)
                render_stereo(row, 0, SEED, log, ground_truth=False)  # warm-up
                start = time.process_time()
                images = render_stereo(row, 1, SEED, log, ground_truth=False)
                cpu[name] += (time.process_time() - start) / len(VIEWS)
                mse = np.mean([np.mean((image["rgb"] - r) ** 2) for image, r in zip(images, reference)])
                psnr[name].append(10 * np.log10(255.0**2 / mse))
            print(f"{scene:9s} " + "  ".join(f"{name} {values[-1]:.2f}" for name, values in psnr.items()), flush=True)
    print(f"\n{width}x{height}, {args.samples} samples, reference {args.reference_samples} samples undenoised")
    print(f"{'quality/prefilter':18s} {'PSNR dB':>8s} {'CPU s/stereo colour':>20s}")
    for name in rows:
        print(f"{name:18s} {np.mean(psnr[name]):8.2f} {cpu[name]:20.2f}")


if __name__ == "__main__":
    main()
