"""Time of one 960x540 Local Motion Entropy map (k = 7) on one CPU thread, and its speed-up over the naive loop.

Run: .venv/bin/python bench/lme.py  (about 5 s on one core). The naive reference is the numpy
double loop the tests check the layer against; it is timed on a crop and scaled per pixel,
since the full frame would take many seconds. Times are CPU time of this (the only working)
thread, so other jobs on a shared machine do not inflate them.
"""

import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the reference lives with the tests

from marvis.nn.lme import LocalMotionEntropy  # noqa: E402
from tests.marvis.lme_reference import reference_lme  # noqa: E402

HEIGHT, WIDTH, WINDOW = 540, 960, 7
CROP_HEIGHT, CROP_WIDTH = 54, 96


def random_flow(height: int, width: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 3, (height, width, 2)).astype(np.float32)


def main() -> None:
    torch.set_num_threads(1)
    layer = LocalMotionEntropy(windows=(WINDOW,))
    flow = torch.from_numpy(random_flow(HEIGHT, WIDTH)).permute(2, 0, 1)[None]
    layer(flow)  # warm-up
    samples = []
    for _ in range(10):
        start = time.thread_time()
        layer(flow)
        samples.append(time.thread_time() - start)
    vectorised = statistics.median(samples)

    crop = random_flow(CROP_HEIGHT, CROP_WIDTH, seed=1)
    start = time.thread_time()
    expected = reference_lme(crop, WINDOW, layer.bins)
    naive = (time.thread_time() - start) * (HEIGHT * WIDTH) / (CROP_HEIGHT * CROP_WIDTH)
    ours = layer(torch.from_numpy(crop).permute(2, 0, 1)[None])[0, 0].numpy()
    agreement = np.abs(ours - expected).max()

    print(f"LME {WIDTH}x{HEIGHT}, k={WINDOW}, {layer.bins} bins, one thread (torch {torch.__version__}):")
    print(f"  vectorised layer: {1000 * vectorised:8.1f} ms CPU (median of 10; min {1000 * min(samples):.1f} ms)")
    print(f"  naive numpy loop: {naive:8.1f} s CPU  (timed on {CROP_WIDTH}x{CROP_HEIGHT}, scaled per pixel)")
    print(f"  speed-up: {naive / vectorised:,.0f}x; max difference on the crop {agreement:.1e}")


if __name__ == "__main__":
    main()
