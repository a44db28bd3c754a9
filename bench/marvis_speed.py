"""End-to-end MARVIS frames per second at 960x540 on one CPU thread, per stage and per network runtime.

Run: .venv/bin/python bench/marvis_speed.py  (about 3 minutes on one core, most of it torch.compile;
--no-compile skips the compiled variants). Every installed runtime (torch eager and compiled,
ONNX Runtime, OpenVINO) times the same synthetic frames in this one run, each line with its ratio
to the eager float32 pipeline. The paper reports 8.06 FPS on one i9 core and 43.48 FPS on an
RTX 4070, with 1.56M parameters (2.56M with RAFT-S). An untrained network times the same as a
trained one; for a checkpoint use `marvis bench --checkpoint C`. "max |p - p_eager|" is each
runtime's largest probability difference from eager float32 on the first frame pair. The timing code is marvis/bench.py.
"""

import argparse
import statistics
import time
import warnings

import torch
from torchvision.models.optical_flow import raft_small

from marvis.bench import bench, synthetic_sequence
from marvis.data import FeatureSettings
from marvis.flow import FarnebackFlow, RAFTSmallFlow
from marvis.model import Marvis, MarvisConfig, count_parameters

HEIGHT, WIDTH = 540, 960
PAPER_FPS_CPU, PAPER_FPS_GPU = 8.06, 43.48


def time_flow_only(name: str, front_end, frames) -> None:
    samples = []
    for gray_prev, gray_curr in zip(frames, frames[1:], strict=False):
        start = time.perf_counter()
        front_end(gray_prev, gray_curr)
        samples.append(time.perf_counter() - start)
    print(f"flow front end {name:<20} {1000 * statistics.median(samples):7.1f} ms per 960x540 pair")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=21, help="frames to time (pairs = frames - 1)")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile variants")
    parser.add_argument("--flow-front-ends", action="store_true", help="also time Farneback and RAFT-small")
    args = parser.parse_args()

    torch.manual_seed(0)
    network = Marvis(MarvisConfig(in_channels=2)).eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raft_parameters = count_parameters(raft_small(weights=None))
    parameters = count_parameters(network)
    print(
        f"MARVIS network: {parameters:,} parameters (paper 1.56M); "
        f"with RAFT-small {parameters + raft_parameters:,} (paper 2.56M); "
        f"paper: {PAPER_FPS_CPU} FPS on one i9 core, {PAPER_FPS_GPU} FPS on an RTX 4070"
    )
    settings = FeatureSettings()
    for line in bench(network, settings, WIDTH, HEIGHT, args.frames, threads=1, compile_network=not args.no_compile):
        print(line, flush=True)
    if args.flow_front_ends:
        frames = synthetic_sequence(3, WIDTH, HEIGHT)
        time_flow_only("Farneback", FarnebackFlow(), frames)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # untrained weights time the same as trained ones
            time_flow_only("RAFT-small (12 it.)", RAFTSmallFlow(flow_updates=12), frames)


if __name__ == "__main__":
    main()
