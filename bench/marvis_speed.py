"""End-to-end MARVIS frames per second at 960x540 on one CPU thread, split into flow, LME and network.

Run: .venv/bin/python bench/marvis_speed.py  (about 1 minute on one core, half of it torch.compile;
add --no-compile to time only the eager network). The paper reports 8.06 FPS on one i9 core and
1.56M parameters (2.56M with RAFT-S). An untrained network times the same as a trained one; for a
checkpoint use `marvis bench --checkpoint C`. The timing code is marvis/bench.py.
"""

import argparse
import statistics
import time
import warnings

import torch
from torchvision.models.optical_flow import raft_small

from marvis.bench import bench, compile_frozen, synthetic_sequence
from marvis.flow import DISFlow, FarnebackFlow, RAFTSmallFlow
from marvis.lme import LocalMotionEntropy
from marvis.model import Marvis, MarvisConfig, count_parameters

HEIGHT, WIDTH = 540, 960
PAPER_FPS_CPU = 8.06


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
    network = Marvis(MarvisConfig(in_channels=2)).eval().to(memory_format=torch.channels_last)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raft_parameters = count_parameters(raft_small(weights=None))
    parameters = count_parameters(network)
    print(
        f"MARVIS network: {parameters:,} parameters (paper 1.56M); "
        f"with RAFT-small {parameters + raft_parameters:,} (paper 2.56M); paper: {PAPER_FPS_CPU} FPS on one i9 core"
    )
    for line in bench(network, (7,), WIDTH, HEIGHT, args.frames, threads=1, compile_network=not args.no_compile):
        print(line)
    if not args.no_compile:
        frames = synthetic_sequence(2, WIDTH, HEIGHT)
        lme, flow = LocalMotionEntropy(windows=(7,)), DISFlow()
        compiled, _ = compile_frozen(network, flow, lme, frames, use_bf16=True)
        x = torch.rand(1, 2, HEIGHT, WIDTH).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            reference = torch.sigmoid(network(x))
            with torch.autocast("cpu", dtype=torch.bfloat16):
                low_precision = torch.sigmoid(compiled(x).float())
        print(
            f"  bfloat16 vs float32 probabilities: max difference {(low_precision - reference).abs().max().item():.4f}"
        )
    if args.flow_front_ends:
        frames = synthetic_sequence(3, WIDTH, HEIGHT)
        time_flow_only("Farneback", FarnebackFlow(), frames)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # untrained weights time the same as trained ones
            time_flow_only("RAFT-small (12 it.)", RAFTSmallFlow(flow_updates=12), frames)


if __name__ == "__main__":
    main()
