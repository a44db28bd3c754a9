"""Speed and quality of the render presets on the harbor scene, against Blender's factory Cycles settings.

Run: .venv/bin/python bench/render_quality.py [--repeats 3] [--cache DIR] [--sweep 256 512 ...] [--quick]

Time: seconds per stereo pair (colour only: both cameras of frame 1), each config warmed up first with a
one-sample render of frame 0. Configs alternate within each round and the table holds the median over
rounds, because the machine may be shared (training runs) and its load drifts.

Quality: PSNR of the 8-bit RGB images against a reference of the same frame and cameras: 1024 samples,
no adaptive sampling, no denoising, Blender's factory bounce limits and caustics, and another seed, so
its noise is independent of every row's. That noise adds to every row's error, so a second reference of a
third seed measures it and the `unbiased` column takes it out: PSNR against the noise-free image.
On 2 CPU cores the reference and the 960x540 rows would take minutes to hours per full frame (Blender's
defaults: hours), so those are rendered only in a fixed crop (REGION, 1/25 of the frame), and PSNR is
taken there for every row, leaving out a margin (MARGIN) where a cropped render's denoiser lacks context;
rows timed on full frames use the same pixels of them. The speed-up is the ratio of crop times (the same
pixels, rendered by each row). A crop-only row's full-frame time is extrapolated by the full/crop time
ratio of the old `final` preset, which is timed both ways. Blender's defaults take 7 to 35 minutes for one
crop pair (idle or loaded machine), so they are rendered once, in the first round, and (like the
references) kept in --cache for later runs.

Ground truth: what render_view(ground_truth=True) adds to a view (the one-sample pass render), measured
with a one-sample colour render so the difference is not lost in the colour render's noise, as a share
of a `final` view's colour time.

--sweep adds rows of the `final` preset at other sample counts (crop only): how its PSNR grows with time.

--quick renders everything at 64x36 with a few samples, for the test: its numbers mean nothing.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import pickle
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from aquasim.contract.files import write_bytes
from aquasim.render.blender import build_scene
from aquasim.render.blender.render import factory_settings, render_view
from aquasim.render.settings import PRESETS, RenderSettings
from aquasim.scene.spec import load_scene, sample_scene

REGION = (0.475, 0.5, 0.675, 0.7)  # x0, y0, x1, y1 as fractions of the frame: water, a boat's bow, reflections
MARGIN = 1 / 120  # of the frame width, left out of PSNR at the crop's edges
FRAME, WARM_UP_FRAME = 1, 0
SEED, REFERENCE_SEED, SECOND_REFERENCE_SEED = 0, 1, 2
REFERENCE_SAMPLES = 1024
#: The `final` preset before it was tuned for speed (bench rows compare against it).
FINAL_BEFORE = RenderSettings(width=960, height=540, samples=64, adaptive_threshold=0.02)


def region_pixels(width: int, height: int) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = REGION
    return round(x0 * width), round(y0 * height), round(x1 * width), round(y1 * height)


def inner(crop: np.ndarray, width: int) -> np.ndarray:
    m = max(1, round(MARGIN * width))
    return crop[m:-m, m:-m]


def mse(images: list[np.ndarray], references: list[np.ndarray]) -> float:
    errors = np.concatenate([(a.astype(np.float64) - b.astype(np.float64)).ravel() for a, b in zip(images, references)])
    return float(np.mean(errors**2))


def psnr_of(mean_squared_error: float) -> float:
    return float("inf") if mean_squared_error <= 0 else 10 * np.log10(255.0**2 / mean_squared_error)


def scene_fingerprint(settings: RenderSettings) -> str:
    """What the cached renders depend on besides their settings: the sampled scene and the code that builds and
    renders it in Blender, so a change to either renders the cache again instead of comparing with a stale one."""
    desc = sample_scene(load_scene("harbor"), seed=0, n_frames=FRAME + 1, width=settings.width, height=settings.height)
    blender_code = sorted(Path(build_scene.__code__.co_filename).parent.glob("*.py"))
    digest = hashlib.sha256(pickle.dumps(desc, protocol=4))
    for path in blender_code:
        digest.update(path.read_bytes())
    return digest.hexdigest()


class Bench:
    """The built harbor scene, rebuilt when the resolution changes (a build replaces Blender's whole state);
    configs of one resolution swap in as `built.settings` between renders."""

    def __init__(self, log: Path, cache: Path | None, reference_samples: int = REFERENCE_SAMPLES):
        self.log, self.cache, self.reference_samples = log, cache, reference_samples
        self.spec, self.built, self.warm = load_scene("harbor"), None, set()

    def scene(self, settings: RenderSettings):
        if self.built is None or (self.built.settings.width, self.built.settings.height) != (
            settings.width,
            settings.height,
        ):
            desc = sample_scene(self.spec, seed=0, n_frames=FRAME + 1, width=settings.width, height=settings.height)
            self.built, self.warm = build_scene(desc, settings), set()
        self.built.settings = settings
        return self.built

    def pair(self, settings: RenderSettings, crop: bool, seed: int = SEED, ground_truth: bool = False):
        """(seconds, [cam0 rgb, cam1 rgb]) of frame FRAME, the crop or the full frame, after a warm-up."""
        built = self.scene(settings)
        region = region_pixels(settings.width, settings.height)
        if (settings, seed) not in self.warm:
            built.settings = replace(settings, samples=1)  # kernels, caches and BVH for this config
            render_view(built, 0, WARM_UP_FRAME, seed, self.log, ground_truth=False, region=region)
            built.settings = settings
            self.warm.add((settings, seed))
        start = time.perf_counter()
        images = [
            render_view(
                built, camera, FRAME, seed, self.log, ground_truth=ground_truth, region=region if crop else None
            )["rgb"]
            for camera in (0, 1)
        ]
        return time.perf_counter() - start, images

    def cached_pair(self, settings: RenderSettings, seed: int) -> tuple[float, list[np.ndarray], bool]:
        """(seconds, crops, whether from --cache) of a crop pair too costly to render on every run."""
        path = None
        if self.cache is not None:
            key = hashlib.sha256(
                json.dumps([asdict(settings), REGION, FRAME, seed, scene_fingerprint(settings)]).encode()
            ).hexdigest()[:16]
            path = self.cache / f"crop_pair_{settings.width}x{settings.height}_{key}.npz"
            if path.is_file():
                stored = np.load(path)
                return float(stored["seconds"]), list(stored["images"]), True
        seconds, images = self.pair(settings, crop=True, seed=seed)
        if path is not None:  # atomically: a run killed mid-write must not leave a cache the next run trusts
            buffer = io.BytesIO()
            np.savez(buffer, seconds=seconds, images=np.stack(images))
            write_bytes(path, buffer.getvalue())
        return seconds, images, False

    def reference(self, settings: RenderSettings, seed: int = REFERENCE_SEED) -> list[np.ndarray]:
        """The reference crops of both cameras at this row's resolution."""
        ref = replace(factory_settings(settings), samples=self.reference_samples, adaptive_threshold=0.0, denoise=False)
        return self.cached_pair(ref, seed)[1]


def rows(quick: bool, sweep: list[int]) -> list[tuple[str, RenderSettings, str]]:
    """(name, settings, where its time is measured: 'crop', 'full', 'both', or 'once': the crop in the first
    round alone, kept in --cache, as Blender's defaults take 7 to 35 minutes for one crop pair)."""
    final = PRESETS["final"]
    table = [
        ("Blender defaults", factory_settings(final), "once"),
        ("final (before tuning)", FINAL_BEFORE, "both"),
        ("final", final, "crop"),
        ("preview", PRESETS["preview"], "full"),
        ("tiny", PRESETS["tiny"], "full"),
    ]
    if quick:
        table = [(name, replace(s, width=64, height=36, samples=min(s.samples, 4)), where) for name, s, where in table]
    final = table[2][1]
    return table + [(f"final, {n} samples", replace(final, samples=n), "crop") for n in sweep]


class Measurements:
    """Every round's seconds per row (crop and full pairs) and of the ground-truth probe (colour alone, and with
    ground truth), and each row's crops of both cameras."""

    def __init__(self) -> None:
        self.crop_s: dict[str, list[float]] = {}
        self.full_s: dict[str, list[float]] = {}
        self.images: dict[str, list[np.ndarray]] = {}
        self.gt_colour: list[float] = []
        self.gt_total: list[float] = []
        self.factory_cached = False  # Blender's defaults read from --cache rather than rendered


def main() -> None:
    args = _arguments()
    table = rows(args.quick, args.sweep)
    reference_samples = 16 if args.quick else REFERENCE_SAMPLES
    with tempfile.TemporaryDirectory() as scratch:
        bench = Bench(Path(scratch) / "blender.log", args.cache, reference_samples)
        measured = measure(bench, table, args.repeats)
        quality, unbiased, reference_noise = score(bench, table, measured.images)
    crop, full = median_times(table, measured)
    _print_table(table, args.repeats, reference_samples, crop, full, measured, quality, unbiased)
    _print_notes(table, full, reference_noise, measured)


def _arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3, help="rounds of alternating measurements (median)")
    parser.add_argument("--cache", type=Path, help="directory that keeps the reference crops between runs")
    parser.add_argument(
        "--sweep",
        type=int,
        nargs="*",
        default=[],
        metavar="SAMPLES",
        help="also time the final preset's crop at these sample counts",
    )
    parser.add_argument("--quick", action="store_true", help="64x36, a few samples: checks the bench runs")
    args = parser.parse_args()
    if any(n < 1 for n in args.sweep):
        parser.error(f"--sweep {args.sweep}: sample counts must be at least 1")
    return args


def measure(bench: Bench, table: list[tuple[str, RenderSettings, str]], repeats: int) -> Measurements:
    """`repeats` rounds over the rows, each round starting one row further on, then the ground-truth probe."""
    measured = Measurements()
    crop_s, full_s, images = measured.crop_s, measured.full_s, measured.images
    gt_probe = replace(table[2][1], samples=1, denoise=False)
    for round_ in range(repeats):
        for name, settings, where in table[round_ % len(table) :] + table[: round_ % len(table)]:
            if where == "once" and round_ == 0:
                seconds, images[name], measured.factory_cached = bench.cached_pair(settings, SEED)
                crop_s[name] = [seconds]
            if where in ("crop", "both"):
                seconds, crops = bench.pair(settings, crop=True)
                crop_s.setdefault(name, []).append(seconds)
                images.setdefault(name, crops)
                print(f"round {round_ + 1}: {name}, crop pair {seconds:.2f} s", file=sys.stderr, flush=True)
            if where in ("full", "both"):
                seconds, frames = bench.pair(settings, crop=False)
                full_s.setdefault(name, []).append(seconds)
                x0, y0, x1, y1 = region_pixels(settings.width, settings.height)
                images[name] = [f[y0:y1, x0:x1] for f in frames]
                print(f"round {round_ + 1}: {name}, full pair {seconds:.2f} s", file=sys.stderr, flush=True)
        measured.gt_colour.append(bench.pair(gt_probe, crop=False)[0])
        measured.gt_total.append(bench.pair(gt_probe, crop=False, ground_truth=True)[0])
    return measured


def score(bench: Bench, table, images: dict[str, list[np.ndarray]]) -> tuple[dict, dict, dict]:
    """Each row's PSNR against the reference, plain and unbiased, and the reference's own noise (MSE) per width."""
    quality, unbiased, reference_noise = {}, {}, {}
    for name, settings, _ in table:
        width = settings.width
        refs = [inner(r, width) for r in bench.reference(settings)]
        if width not in reference_noise:  # two references of independent seeds: each holds half their difference
            twins = [inner(r, width) for r in bench.reference(settings, SECOND_REFERENCE_SEED)]
            reference_noise[width] = mse(refs, twins) / 2
        error = mse([inner(i, width) for i in images[name]], refs)
        quality[name], unbiased[name] = psnr_of(error), psnr_of(error - reference_noise[width])
    return quality, unbiased, reference_noise


def median_times(table, measured: Measurements) -> tuple[dict[str, float], dict[str, float]]:
    """Median crop and full-pair seconds per row; rows timed on the crop alone get an extrapolated full time."""
    crop = {name: statistics.median(v) for name, v in measured.crop_s.items()}
    full = {name: statistics.median(v) for name, v in measured.full_s.items()}
    before = table[1][0]
    for name, _, where in table:
        if where in ("once", "crop"):
            full[name] = crop[name] * full[before] / crop[before]
    return crop, full


def _print_table(table, repeats, reference_samples, crop, full, measured: Measurements, quality, unbiased) -> None:
    factory = table[0][0]
    x0, y0, x1, y1 = region_pixels(table[0][1].width, table[0][1].height)
    print(
        f"harbor scene, frame {FRAME}, both cameras; median of {repeats} alternating rounds "
        f"(the machine may be shared: other jobs skew absolute times)"
    )
    print(
        f"PSNR: 8-bit RGB in the crop x {x0}..{x1}, y {y0}..{y1} of {table[0][1].width}x{table[0][1].height} "
        f"(same fractions at other sizes, "
        f"less a {MARGIN * 100:.2g}%-of-width margin), against {reference_samples} samples, no adaptive "
        f"sampling, no denoising, factory bounces and caustics"
    )
    print(
        f"{'row':22s} {'resolution':>10s} {'samples':>7s} {'adaptive':>8s} {'s/pair':>8s} {'crop s/pair':>11s} "
        f"{'speed-up':>8s} {'PSNR dB':>7s} {'unbiased':>8s}"
    )
    for name, settings, _ in table:
        seconds = ("" if name in measured.full_s else "~") + f"{full[name]:.2f}"
        ratio = f"{crop[factory] / crop[name]:8.1f}" if name in crop else f"{'-':>8s}"
        crop_text = f"{crop[name]:11.2f}" if name in crop else f"{'-':>11s}"
        print(
            f"{name:22s} {settings.width:>5d}x{settings.height:<4d} {settings.samples:>7d} "
            f"{settings.adaptive_threshold:>8.3g} {seconds:>8s} {crop_text} {ratio} {quality[name]:7.2f} "
            f"{unbiased[name]:8.2f}"
        )


def _print_notes(table, full, reference_noise, measured: Measurements) -> None:
    """What the table's marks and columns mean, and the ground-truth pass's added time."""
    factory, before = table[0][0], table[1][0]
    print(
        f"~ extrapolated: crop time x the full/crop time ratio of {before!r}; speed-up: ratio of crop times; "
        f"{factory!r}: one crop pair, "
        f"{'read from --cache (an earlier run)' if measured.factory_cached else 'this run'}"
    )
    final_settings = table[2][1]
    print(
        f"unbiased: PSNR against the noise-free image, estimated by taking the reference's own noise (half the "
        f"mean squared difference of two references with independent seeds) out of the error; the reference "
        f"itself is {psnr_of(reference_noise[final_settings.width]):.2f} dB at "
        f"{final_settings.width}x{final_settings.height}, so plain PSNR saturates near that"
    )
    gt_added = statistics.median(t - c for t, c in zip(measured.gt_total, measured.gt_colour)) / 2
    final = table[2][0]
    print(
        f"ground-truth pass at {table[2][1].width}x{table[2][1].height}: +{gt_added:.2f} s per view = "
        f"{100 * gt_added / (full[final] / 2):.1f}% of a {final!r} view's colour render"
    )


if __name__ == "__main__":
    main()
