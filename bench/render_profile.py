"""Where the time of one stereo frame goes: a table of seconds and shares per stage, per preset.

Run: .venv/bin/python bench/render_profile.py [--presets tiny preview final] [--frames 2] [--scene harbor]

`tiny` is what `make dataset` renders (192x108, 4 samples); preview and final are the presets. For each
preset the harbor scene is built once (timed), one frame is rendered to warm up, and then `frames` stereo
frames go through what a render job does to each: render_stereo (colour, ground truth) and, per camera,
the recorded image (sensor noise) and write_frame (PNG and EXR files). Inside every Blender render the
stages come from Cycles' own status messages (bpy.app.handlers.render_stats): the interval from one message
to the next is charged to the stage of the first. `sampling` holds the denoiser too (Cycles reports no
message of its own for it), so the colour render is timed once more without denoising: the difference is
the `denoise` row. Worker start-up is a fresh `python -c 'import bpy, aquasim...'`, as a dataset worker pays it.
Times are wall-clock seconds per stereo frame (CPU seconds, all threads, in the last column of the total).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import bpy

from aquasim.contract.layout import CAMERAS, frame_files
from aquasim.dataset.config import CONFIGS_DIR, load_dataset_config
from aquasim.render import passes
from aquasim.render.blender import build_scene, render_stereo
from aquasim.render.image_noise import recorded_image
from aquasim.render.jobs import write_frame
from aquasim.render.settings import PRESETS
from aquasim.scene.spec import load_scene, sample_scene

#: `make dataset`'s render settings, read from its config, for the `tiny` row.
DATASET_TINY = load_dataset_config(CONFIGS_DIR / "default.toml").settings

#: Cycles status message -> stage, first match wins.
STAGES = (
    ("Synchroniz", "sync"),
    ("BVH", "BVH build"),
    ("Loading render kernels", "start"),
    ("Initializing", "start"),
    ("Waiting for render", "start"),
    ("Loading denoising", "start"),
    ("Updating Images", "images"),
    ("Updating Lights", "lights"),
    ("Updating Volume", "volume"),
    ("Sample", "sampling"),
    ("Updating", "scene update"),
    ("Finished", "finish"),
)


def stage_of(message: str) -> str:
    return next((stage for key, stage in STAGES if key in message), "other")


class Timeline:
    """Cycles' status messages with their times, from render_pre to render_post of every render."""

    def __init__(self):
        self.events: list[tuple[float, str]] = []
        self.handlers = {
            "render_pre": lambda *a: self.events.append((time.perf_counter(), "start")),
            "render_stats": lambda stats, *a: self.events.append((time.perf_counter(), stage_of(str(stats)))),
            "render_post": lambda *a: self.events.append((time.perf_counter(), "write")),
            "render_write": lambda *a: self.events.append((time.perf_counter(), "python")),
            "render_complete": lambda *a: self.events.append((time.perf_counter(), "python")),
        }

    def __enter__(self):
        for name, handler in self.handlers.items():
            getattr(bpy.app.handlers, name).append(handler)
        return self

    def __exit__(self, *exc):
        for name, handler in self.handlers.items():
            getattr(bpy.app.handlers, name).remove(handler)

    def stages(self, start: float, end: float) -> dict[str, float]:
        """Seconds per stage between start and end; time outside a render is charged to `python`."""
        totals: dict[str, float] = defaultdict(float)
        marks = [(start, "python")] + [e for e in self.events if start <= e[0] <= end] + [(end, "python")]
        for (t0, stage), (t1, _) in zip(marks, marks[1:]):
            totals[stage] += t1 - t0
        return totals


def worker_start_seconds() -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import bpy, aquasim.render.jobs, aquasim.render.blender"], check=True)
    return time.perf_counter() - start


def profile(preset: str, scene: str, frames: int, scratch: Path) -> tuple[dict[str, float], float]:
    settings = DATASET_TINY if preset == "tiny" else PRESETS[preset]
    desc = sample_scene(load_scene(scene), seed=0, n_frames=frames + 1, width=settings.width, height=settings.height)
    rows: dict[str, float] = defaultdict(float)
    start = time.perf_counter()
    built = build_scene(desc, settings)
    rows["scene build (once per sequence)"] = time.perf_counter() - start
    log = scratch / "blender.log"
    render_stereo(built, 0, seed=0, log_path=log)  # warm-up: kernels, caches
    cpu_start = time.process_time()
    with Timeline() as timeline:
        for frame in range(1, frames + 1):
            start = time.perf_counter()
            views = render_stereo(built, frame, seed=desc.seed, log_path=log)
            for stage, seconds in timeline.stages(start, time.perf_counter()).items():
                rows[stage] += seconds / frames
            files = frame_files("seq", frame, ())
            start = time.perf_counter()
            images = [recorded_image(v["rgb"], desc.noise, desc.seed, frame, c) for c, v in enumerate(views)]
            rows["sensor noise"] += (time.perf_counter() - start) / frames
            start = time.perf_counter()
            for c, (cam, view, image) in enumerate(zip(CAMERAS, views, images)):
                poses = built.cam_poses[c, frame : frame + 2]
                flow = passes.camera_flow(view["vector"], view["depth"], desc.intrinsics.K, *poses)
                write_frame(scratch, files[cam], view | {"rgb": image, "flow": flow})
            rows["write_frame (PNG, EXR)"] += (time.perf_counter() - start) / frames
    cpu = (time.process_time() - cpu_start) / frames
    no_denoise = replace(built, settings=replace(settings, denoise=False))
    start = time.perf_counter()
    for frame in range(1, frames + 1):
        render_stereo(no_denoise, frame, seed=desc.seed, log_path=log, ground_truth=False)
    colour_without = (time.perf_counter() - start) / frames
    start = time.perf_counter()
    for frame in range(1, frames + 1):
        render_stereo(built, frame, seed=desc.seed, log_path=log, ground_truth=False)
    colour_with = (time.perf_counter() - start) / frames
    denoise = max(colour_with - colour_without, 0.0)
    rows["sampling"] -= min(denoise, rows["sampling"])
    rows["denoise"] = denoise
    return rows, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["tiny", "preview", "final"], choices=list(PRESETS))
    parser.add_argument("--frames", type=int, default=2)
    parser.add_argument("--scene", default="harbor")
    args = parser.parse_args()
    start_up = worker_start_seconds()
    with tempfile.TemporaryDirectory() as scratch:
        for preset in args.presets:
            rows, cpu = profile(preset, args.scene, args.frames, Path(scratch))
            once = rows.pop("scene build (once per sequence)")
            total = sum(rows.values())
            settings = DATASET_TINY if preset == "tiny" else PRESETS[preset]
            print(f"\n{preset}: {settings.width}x{settings.height}, {settings.samples} samples, {args.scene}")
            print(f"  {'stage':34s} {'s/stereo frame':>14s} {'share':>6s}")
            for stage, seconds in sorted(rows.items(), key=lambda item: -item[1]):
                print(f"  {stage:34s} {seconds:14.3f} {100 * seconds / total:5.1f}%")
            print(f"  {'total per stereo frame':34s} {total:14.3f} {'':6s} ({cpu:.2f} CPU s)")
            print(f"  {'scene build (once per sequence)':34s} {once:14.3f}")
            print(f"  {'worker start-up (once per worker)':34s} {start_up:14.3f}", flush=True)


if __name__ == "__main__":
    main()
