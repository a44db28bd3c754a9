"""Memory of `aquasim dataset build` over a long sequence: each worker process's peak RSS, and the parent's.

Run: .venv/bin/python bench/dataset_memory.py [--frames 40] [--frames-per-worker 10] [--resolution 64x36]
Builds one harbor sequence with workers recycled every --frames-per-worker
frames, sampling the RSS of the build and each of its worker processes every
0.2 s. Flat memory means the last worker peaks where the first one did.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

CONFIG = """\
seed = 1
scenes = ["harbor"]
sequences_per_scene = 1
frames_per_sequence = {frames}
camera = "above"
[render]
preset = "tiny"
resolution = "{resolution}"
samples = 1
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--frames-per-worker", type=int, default=10)
    parser.add_argument("--resolution", default="64x36")
    args = parser.parse_args()
    mib = 2**-20
    with tempfile.TemporaryDirectory() as scratch:
        config = Path(scratch) / "memory.toml"
        config.write_text(CONFIG.format(frames=args.frames, resolution=args.resolution))
        start = time.monotonic()
        build = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "aquasim.cli",
                "dataset",
                "build",
                "--config",
                str(config),
                "--out",
                str(Path(scratch) / "out"),
                "--frames-per-worker",
                str(args.frames_per_worker),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        parent = psutil.Process(build.pid)
        worker_peaks: dict[int, int] = {}  # pid -> peak RSS, in the order workers appeared
        parent_peak = 0
        while build.poll() is None:
            try:
                parent_peak = max(parent_peak, parent.memory_info().rss)
                for child in parent.children(recursive=True):
                    if "aquasim.dataset.workers" in child.cmdline():  # not a child between fork and exec
                        worker_peaks[child.pid] = max(worker_peaks.get(child.pid, 0), child.memory_info().rss)
            except psutil.NoSuchProcess:
                pass
            time.sleep(0.2)
        elapsed = time.monotonic() - start
    if build.returncode != 0:
        sys.exit(f"the build failed with exit code {build.returncode}")
    peaks = [peak * mib for peak in worker_peaks.values()]
    print(
        f"{args.frames} stereo frames at {args.resolution}, a fresh worker every {args.frames_per_worker} frames, "
        f"in {elapsed:.0f} s"
    )
    print(
        f"parent peak RSS {parent_peak * mib:.0f} MiB; worker peaks (MiB, in order): "
        + ", ".join(f"{p:.0f}" for p in peaks)
    )


if __name__ == "__main__":
    main()
