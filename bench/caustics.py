"""What the preview preset's caustics cost and change: caustic paths (Cycles' own) and sun caustics (the floor's
sunlit pattern, traced by AquaSim through the waves: aquasim/render/caustics.py), on views from below.

Run: .venv/bin/python bench/caustics.py [--image docs/images/sun_caustics.png]

Rows: reef and harbor, frame 1 of both cameras, once looking up at the surface (the scene files' own view) and
once down at the floor (45 deg), each at the preview preset with sun caustics off and on (what caustic paths
cost and change was measured before: docs/benchmarks.md). Printed: the scene build's seconds (which trace every frame's
caustic map), CPU seconds of the stereo colour render (every thread), the mean 8-bit level of cam0 and its
detail (standard deviation after subtracting an 8-pixel Gaussian blur), which the caustic pattern raises.
--image writes cam0's floor views, sun caustics off then on, reef above harbor.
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
from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.settings import PRESETS
from aquasim.scene.spec import load_scene, sample_scene, with_overrides

VIEWS = (("reef", 2), ("harbor", 3))
LOOKS = (("surface", None), ("floor", 45.0))  # None: the scene file's own pitch
ROWS = (("sun caustics off", False), ("sun caustics on", True))


def detail(rgb: np.ndarray) -> float:
    grey = rgb.astype(np.float64).mean(axis=-1)
    return float((grey - cv2.GaussianBlur(grey, (0, 0), 8)).std())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image", type=Path)
    args = parser.parse_args()
    rows_of_tiles = []
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for scene, seed in VIEWS:
            for look, pitch in LOOKS:
                spec = load_scene(scene)
                if pitch is not None:
                    spec = with_overrides(spec, {"rig": {"below_pitch_deg": [pitch, pitch]}})
                desc = sample_scene(spec, seed=seed, n_frames=3, width=480, height=270, camera="below")
                tiles = []
                for name, sun in ROWS:
                    settings = replace(PRESETS["preview"], sun_caustics=sun)
                    wall = time.perf_counter()
                    built = build_scene(desc, settings)
                    build_s = time.perf_counter() - wall
                    cpu = time.process_time()
                    views = render_stereo(built, 1, 0, log, ground_truth=False)
                    rgb = views[0]["rgb"]
                    render_s = time.process_time() - cpu
                    print(
                        f"{scene:7s} {look:7s} {name:16s} build {build_s:5.1f} s  render {render_s:6.1f} CPU s  "
                        f"mean level {rgb.mean():6.1f}  detail {detail(rgb):5.2f}",
                        flush=True,
                    )
                    if look == "floor":
                        tiles.append(rgb)
                if tiles:
                    rows_of_tiles.append(np.concatenate(tiles, axis=1))
    if args.image:
        write_png(args.image, np.concatenate(rows_of_tiles, axis=0))


if __name__ == "__main__":
    main()
