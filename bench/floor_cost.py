"""What a floor kind costs against the flat plane: scene build, and the first and a later stereo frame (colour
and ground truth, as a dataset renders a frame) at the tiny preset, from below and from above the surface.

Run: .venv/bin/python bench/floor_cost.py [--size 128x72] [--repeats 3]

Each kind renders the same two-frame views of an empty calm water body 60 m across and 5 m deep; the first
frame pays for syncing the scene into Cycles (its BVH), the second shows what persistent data leaves per frame.
Kinds alternate within each round and the table holds the median over rounds, after one warm-up per kind.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.settings import preset
from aquasim.scene.camera import Intrinsics, StereoRig, look_at, parse_resolution
from aquasim.scene.description import FLOOR_KINDS, SceneDescription, Water
from aquasim.scene.seabed import floor_of

VIEWS = {"below": ((0.0, 0.0, -2.0), (0.0, 5.0, -4.0)), "above": ((0.0, -6.0, 3.0), (0.0, 4.0, -2.0))}


def description(kind: str, view: str, size) -> SceneDescription:
    intrinsics = Intrinsics(*size, np.radians(75.0))
    cam0 = look_at(*VIEWS[view])
    cam1 = cam0 @ np.linalg.inv(StereoRig(intrinsics, 0.12).T_cam1_cam0)
    poses = np.stack([np.stack([cam0] * 3), np.stack([cam1] * 3)])
    water = Water(size_m=60.0, bottom_m=-6.0, grid_step_m=0.2)
    return SceneDescription(kind, 1, 30.0, intrinsics, poses, water=water, floor=floor_of(kind, 5.0, 1))


def timed(desc, settings, log: Path) -> tuple[float, float, float]:
    """Seconds to build the scene, to render frame 0 and then frame 1."""
    marks = [time.perf_counter()]
    built = build_scene(desc, settings)
    marks.append(time.perf_counter())
    for frame in (0, 1):
        render_stereo(built, frame, seed=0, log_path=log)
        marks.append(time.perf_counter())
    return tuple(np.diff(marks))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=parse_resolution, default=(128, 72))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    settings = preset("tiny", width=args.size[0], height=args.size[1])
    runs = {(k, v): [] for v in VIEWS for k in FLOOR_KINDS}
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for kind, view in runs:
            timed(description(kind, view, args.size), settings, log)
        for _ in range(args.repeats):
            for kind, view in runs:
                runs[kind, view].append(timed(description(kind, view, args.size), settings, log))
    print("| view | floor | build (s) | first frame (s) | x flat | later frame (s) | x flat |")
    print("|---|---|---|---|---|---|---|")
    for view in VIEWS:
        flat = np.median(runs["flat", view], axis=0)
        for kind in FLOOR_KINDS:
            build, first, later = np.median(runs[kind, view], axis=0)
            print(
                f"| {view} | {kind} | {build:.2f} | {first:.2f} | {first / flat[1]:.2f} | {later:.2f} | "
                f"{later / flat[2]:.2f} |"
            )


if __name__ == "__main__":
    main()
