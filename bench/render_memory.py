"""Peak resident memory of one long in-process render, and whether it grows with the frame count.

Run: .venv/bin/python bench/render_memory.py [--frames 200] [--resolution 64x36]
A sampling thread reads this process's RSS every 0.2 s while `aquasim render`
runs the harbor scene; it prints the peak, and the RSS after the first tenth of
the frames against the RSS at the end (growth per 100 frames).
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import psutil

from aquasim.render.jobs import RenderJob, render_job
from aquasim.render.settings import preset
from aquasim.scene.camera import parse_resolution


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--resolution", default="64x36")
    args = parser.parse_args()
    width, height = parse_resolution(args.resolution)
    process = psutil.Process()
    samples: list[tuple[float, int, int]] = []  # (time, rss, frames done)
    done = threading.Event()

    with tempfile.TemporaryDirectory() as out:
        root = Path(out)

        def sample() -> None:
            while not done.is_set():
                frames = len(list((root / "harbor/seq_0000/cam1/rgb").glob("[0-9]*.png")))
                samples.append((time.monotonic(), process.memory_info().rss, frames))
                time.sleep(0.2)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        job = RenderJob(
            scene="harbor",
            n_frames=args.frames,
            sequences=1,
            seed=0,
            preset="tiny",
            settings=preset("tiny", width=width, height=height, samples=1),
        )
        start = time.monotonic()
        render_job(job, root)
        elapsed = time.monotonic() - start
        done.set()
        sampler.join()

    mib = 1 / 2**20
    peak = max(rss for _, rss, _ in samples)
    early = [rss for _, rss, frames in samples if frames >= args.frames // 10]
    growth = (samples[-1][1] - early[0]) * mib / max(args.frames - args.frames // 10, 1) * 100
    print(f"{args.frames} stereo frames at {width}x{height} in {elapsed:.0f} s")
    print(
        f"peak RSS {peak * mib:.0f} MiB; RSS at frame {args.frames // 10}: {early[0] * mib:.0f} MiB, "
        f"at the end: {samples[-1][1] * mib:.0f} MiB ({growth:+.1f} MiB per 100 frames)"
    )


if __name__ == "__main__":
    main()
