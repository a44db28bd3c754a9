"""Frames per CPU-hour of `aquasim render` here against an older checkout, and whether the outputs agree.

Run: git worktree add /tmp/aquasim_before <commit>
     .venv/bin/python bench/throughput.py --before /tmp/aquasim_before [--scenes reef pond] [--n 4]
             [--settings dataset 384x216 preview] [--rounds 2] [--no-virtual-labels]

Both trees render the same jobs with this venv's Python (the old tree first on sys.path), one after the
other in alternating rounds, so a drifting machine load falls on both alike; each round renders into new
folders (a job rerun into its finished output resumes and renders nothing). `dataset` is `make dataset`'s
settings (tiny preset at 192x108, 4 samples), `384x216` the tiny preset at 384x216 and 8 samples; `preview` and
`final` are the presets. Each job is a fresh
`aquasim render` process, so start-up, scene build and file writing count as they do for a user.
CPU-hours are the children's user + system time (every thread); wall time is printed beside them.

Then every file the two trees wrote is compared: labels, masks, depth, flow and virtual labels are counted
identical per layer (all of them, unless the geometry changed: the adaptive water surface moves the water's
pixels by its interpolation), and colour is scored by PSNR of the new image against the old. Two renders
of the same view with other seeds give the PSNR that noise alone allows (`noise floor`): a colour change
within it is a change of noise, not of the picture.

     .venv/bin/python bench/throughput.py --levers [--scenes harbor:above reef:below] [--rounds 3]

renders in this process instead, at `make dataset`'s settings: each lever (one RenderSettings field changed)
against the default, rounds alternating, CPU seconds of render_stereo per stereo frame, and the colour PSNR of
the lever's image against the default's at the same seed, beside two seeds of the default (the noise floor).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from aquasim.contract.files import read_exr

SETTINGS = {
    "dataset": ["--preset", "tiny", "--resolution", "192x108", "--samples", "4"],
    "384x216": ["--preset", "tiny", "--resolution", "384x216", "--samples", "8"],
    "preview": ["--preset", "preview"],
    "final": ["--preset", "final"],
}
HERE = Path(__file__).resolve().parents[1]
LAYERS = ("labels", "mask", "depth", "flow", "virtual_labels")
#: --levers' scenes and cameras: two views from above and two from below.
LEVER_CASES = ["harbor:above", "pond:above", "reef:below", "open_sea:below"]
#: One RenderSettings field changed from `make dataset`'s settings: the levers --levers times.
LEVERS = {
    "light tree on (the old default)": {"light_tree": True},
    "max_bounces 2": {"max_bounces": 2},
    "glossy and transmission bounces 2": {"glossy_bounces": 2, "transmission_bounces": 2},
    "adaptive sampling off": {"adaptive_threshold": 0.0},
    "denoise_quality fast": {"denoise_quality": "fast"},
    "no denoising (what it costs)": {"denoise": False},
}


def render(
    tree: Path, scene: str, n: int, settings: str, out: Path, virtual_labels: bool, seed: int = 0
) -> tuple[float, float]:
    """(CPU seconds, wall seconds) of one `aquasim render` job run from the given source tree."""
    code = f"import sys; sys.path.insert(0, {str(tree)!r}); from aquasim.cli import main; sys.exit(main())"
    command = [
        sys.executable,
        "-c",
        code,
        "render",
        "--scene",
        scene,
        "--n",
        str(n),
        "--out",
        str(out),
        "--seed",
        str(seed),
        *(["--virtual-labels"] if virtual_labels else []),
        "--overwrite",
        *SETTINGS[settings],
    ]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tree)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime, wall


def layer_arrays(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".exr":
        return read_exr(path)
    return {"": cv2.imread(str(path), cv2.IMREAD_UNCHANGED)}


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(float) - b.astype(float)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def compare(old: Path, new: Path) -> tuple[dict[str, list[int]], list[float]]:
    """Per layer [identical, files]; and the colour PSNR of every new image against the old one."""
    same: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    colour = []
    for path in sorted(old.rglob("*")):
        layer = path.parent.name
        other = new / path.relative_to(old)
        if layer == "rgb":
            colour.append(psnr(cv2.imread(str(path)), cv2.imread(str(other))))
        elif layer in LAYERS:
            a, b = layer_arrays(path), layer_arrays(other)
            same[layer][0] += int(a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a))
            same[layer][1] += 1
    return same, colour


def noise_floor(scene: str, settings: str, log: Path) -> float:
    """PSNR between two renders of one view that differ only in Cycles' sampling seed."""
    from aquasim.dataset.config import CONFIGS_DIR, load_dataset_config
    from aquasim.render.blender import build_scene, render_view
    from aquasim.render.settings import PRESETS, preset
    from aquasim.scene.spec import load_scene, sample_scene

    render_settings = {
        "dataset": lambda: load_dataset_config(CONFIGS_DIR / "default.toml").settings,
        "384x216": lambda: preset("tiny", width=384, height=216, samples=8),
    }.get(settings, lambda: PRESETS[settings])()
    desc = sample_scene(load_scene(scene), 0, 3, render_settings.width, render_settings.height)
    built = build_scene(desc, render_settings)
    return float(
        np.median(
            [
                psnr(*(render_view(built, camera, 1, seed, log, ground_truth=False)["rgb"] for seed in (0, 1)))
                for camera in (0, 1)
            ]
        )
    )


def levers(cases: list[str], rounds: int, frames: tuple[int, ...] = (1, 2)) -> None:
    """Print CPU seconds per stereo frame and colour PSNR of each of LEVERS against the default."""
    from aquasim.dataset.config import CONFIGS_DIR, load_dataset_config
    from aquasim.render.blender import build_scene, render_stereo
    from aquasim.scene.spec import load_scene, sample_scene

    default = load_dataset_config(CONFIGS_DIR / "default.toml").settings
    variants = {"default": default} | {name: replace(default, **fields) for name, fields in LEVERS.items()}
    cpu, scores, floor = defaultdict(float), defaultdict(list), []
    with tempfile.TemporaryDirectory() as scratch:
        log = Path(scratch) / "blender.log"
        for case in cases:
            scene, _, camera = case.partition(":")
            desc = sample_scene(load_scene(scene), 0, max(frames) + 1, default.width, default.height, camera or None)
            built = build_scene(desc, default)
            render_stereo(built, 0, 0, log)  # warm-up
            reference = {f: [v["rgb"] for v in render_stereo(built, f, 0, log)] for f in frames}
            for f in frames:
                floor += [psnr(a["rgb"], b) for a, b in zip(render_stereo(built, f, 1, log), reference[f])]
            for round_ in range(rounds):
                for name in variants if round_ % 2 == 0 else reversed(variants):
                    built.settings = variants[name]
                    for f in frames:
                        start = time.process_time()
                        views = render_stereo(built, f, 0, log)
                        cpu[name] += time.process_time() - start
                        if round_ == 0:
                            scores[name] += [psnr(v["rgb"], b) for v, b in zip(views, reference[f])]
    count = rounds * len(frames) * len(cases)
    print(f"levers at make dataset's settings, {' '.join(cases)}, {count} stereo frames each (colour + ground truth)")
    print(f"  noise floor (two seeds of the default): median {np.median(floor):.1f} dB, lowest {min(floor):.1f} dB")
    for name in variants:
        finite = [p for p in scores[name] if np.isfinite(p)] or [float("inf")]
        print(
            f"  {name:36s} {cpu[name] / count:6.2f} CPU s per stereo frame, {cpu['default'] / cpu[name]:5.2f}x "
            f"frames per CPU-hour; PSNR against the default: median {np.median(finite):5.1f}, lowest {min(finite):5.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--before", type=Path, help="a checkout of the older commit")
    parser.add_argument("--levers", action="store_true", help="time LEVERS in this process instead")
    parser.add_argument("--scenes", nargs="+", default=["reef", "pond"])
    parser.add_argument("--n", type=int, default=4, help="frames per job")
    parser.add_argument("--settings", nargs="+", default=["dataset", "preview"], choices=list(SETTINGS))
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument(
        "--no-virtual-labels", action="store_true", help="render without the optional layer, as `make dataset` does"
    )
    args = parser.parse_args()
    if args.levers:
        levers(args.scenes if args.scenes != parser.get_default("scenes") else LEVER_CASES, args.rounds)
        return
    if args.before is None:
        parser.error("--before is required (or --levers)")
    trees = {"before": args.before.resolve(), "after": HERE}
    labels = not args.no_virtual_labels
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        for settings in args.settings:
            cpu, wall = defaultdict(float), defaultdict(float)
            for round_ in range(args.rounds):
                for name in ("before", "after") if round_ % 2 == 0 else ("after", "before"):
                    for scene in args.scenes:
                        # A fresh folder every round: a rerun into a finished one resumes, rendering nothing.
                        out = root / settings / str(round_) / name / scene
                        c, w = render(trees[name], scene, args.n, settings, out, labels)
                        cpu[name] += c
                        wall[name] += w
            frames = args.rounds * len(args.scenes) * args.n
            print(
                f"\n{settings} ({' '.join(SETTINGS[settings])}), scenes {' '.join(args.scenes)}, "
                f"{frames} stereo frames each, {'with' if labels else 'without'} virtual labels"
            )
            for name in trees:
                print(
                    f"  {name:6s} {3600 * frames / cpu[name]:8.0f} frames per CPU-hour   "
                    f"{cpu[name] / frames:6.2f} CPU s and {wall[name] / frames:6.2f} wall s per stereo frame"
                )
            print(
                f"  ratio  {cpu['before'] / cpu['after']:8.2f}x frames per CPU-hour, "
                f"{wall['before'] / wall['after']:.2f}x per wall-clock hour"
            )
            same, colour = defaultdict(lambda: [0, 0]), []
            for scene in args.scenes:
                scene_same, scene_colour = compare(
                    root / settings / "0" / "before" / scene, root / settings / "0" / "after" / scene
                )
                for layer, (equal, total) in scene_same.items():
                    same[layer][0] += equal
                    same[layer][1] += total
                colour += scene_colour
            print("  identical: " + ", ".join(f"{layer} {e}/{t}" for layer, (e, t) in same.items()))
            floor = noise_floor(args.scenes[0], settings, root / "blender.log")
            changed = [p for p in colour if np.isfinite(p)]
            print(
                f"  colour: {len(colour) - len(changed)}/{len(colour)} images identical; the others' PSNR after vs "
                f"before: median {np.median(changed) if changed else float('inf'):.1f} dB; "
                f"noise floor ({args.scenes[0]}, one view, two sampling seeds): {floor:.1f} dB",
                flush=True,
            )


if __name__ == "__main__":
    main()
