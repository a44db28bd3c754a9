"""End-to-end MARVIS frames per second at 960x540 on one CPU thread, per stage and per network runtime.

Run: .venv/bin/python bench/marvis_speed.py  (about 3 minutes on one core, most of it torch.compile;
--no-compile skips the compiled variants). Every installed runtime (torch eager and compiled,
ONNX Runtime, OpenVINO) times the same synthetic frames in this one run, each line with its ratio
to the eager float32 pipeline. The paper reports 8.06 FPS on one i9 core and 43.48 FPS on an
RTX 4070, with 1.56M parameters (2.56M with RAFT-S). An untrained network times the same as a
trained one; for a checkpoint use `marvis bench --checkpoint C`. "max |p - p_eager|" is each
runtime's largest probability difference from eager float32 on the first frame pair. The timing code is marvis/deploy/bench.py.
Then OpenVINO's default precision, float32 and INT8 (marvis/deploy/quantize.py, calibrated on the pairs of a
second synthetic sequence and cached under --int8-cache) take turns on the same frames, each line with
its network time's ratio to float32's.
"""

import argparse
import importlib.util
import itertools
import statistics
import time
import warnings

import torch
from torchvision.models.optical_flow import raft_small

from marvis.data.features import FeatureExtractor, FeatureSettings, network_input
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.bench import bench, format_times, medians, stage_samples
from marvis.deploy.export import onnx_bytes
from marvis.deploy.runtimes import OpenVinoRuntime, installed_runtimes
from marvis.nn.flow import FarnebackFlow, RAFTSmallFlow
from marvis.nn.model import Marvis, MarvisConfig, count_parameters

HEIGHT, WIDTH = 540, 960
PAPER_FPS_CPU, PAPER_FPS_GPU = 8.06, 43.48
CALIBRATION_FRAMES = 9  # 8 pairs of a second synthetic sequence: INT8 speed does not depend on its ranges


def time_flow_only(name: str, front_end, frames) -> None:
    samples = []
    for gray_prev, gray_curr in zip(frames, frames[1:], strict=False):
        start = time.perf_counter()
        front_end(gray_prev, gray_curr)
        samples.append(time.perf_counter() - start)
    print(f"flow front end {name:<20} {1000 * statistics.median(samples):7.1f} ms per 960x540 pair")


def openvino_precisions(network, settings: FeatureSettings, frames: int, int8_cache: str) -> list[str]:
    """Lines for OpenVINO default, float32 and INT8, taking turns frame pair by frame pair."""
    extractor = FeatureExtractor(settings)
    calibration = [
        network_input(gray_curr, extractor.lme_of(gray_prev, gray_curr))[None]
        for gray_prev, gray_curr in itertools.pairwise(synthetic_sequence(CALIBRATION_FRAMES, WIDTH, HEIGHT, seed=1))
    ]
    model = onnx_bytes(network, settings.in_channels)
    variants = [OpenVinoRuntime(model), OpenVinoRuntime(model, precision="f32")]
    variants.append(OpenVinoRuntime(model, precision="int8", calibration=calibration, cache_dir=int8_cache))
    flow, lme, sequence = settings.make_flow_front_end(), settings.make_lme(), synthetic_sequence(frames, WIDTH, HEIGHT)
    for runtime in variants:  # the first call compiles
        stage_samples(flow, lme, runtime, sequence[:2])
    samples = [{} for _ in variants]
    for first in range(frames - 1):
        for runtime, collected in zip(variants, samples, strict=True):
            for name, values in stage_samples(flow, lme, runtime, sequence[first : first + 2]).items():
                collected.setdefault(name, []).extend(values)
    times = [medians(collected) for collected in samples]
    lines = ["OpenVINO precisions, taking turns on the same frames:"]
    for runtime, measured in zip(variants, times, strict=True):
        ratio = times[1]["network"] / measured["network"]
        lines.append(f"{format_times(f'openvino, {runtime.precision}', measured)}  network x{ratio:4.2f} float32's")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=21, help="frames to time (pairs = frames - 1)")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile variants")
    parser.add_argument("--flow-front-ends", action="store_true", help="also time Farneback and RAFT-small")
    parser.add_argument("--int8-cache", default="runs/int8_cache", help="where the INT8 network is kept")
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
    if "openvino" in installed_runtimes() and importlib.util.find_spec("nncf") is not None:
        for line in openvino_precisions(network, settings, args.frames, args.int8_cache):
            print(line, flush=True)
    else:
        print("OpenVINO INT8 not timed: it needs the openvino and nncf packages")
    if args.flow_front_ends:
        frames = synthetic_sequence(3, WIDTH, HEIGHT)
        time_flow_only("Farneback", FarnebackFlow(), frames)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # untrained weights time the same as trained ones
            time_flow_only("RAFT-small (12 it.)", RAFTSmallFlow(flow_updates=12), frames)


if __name__ == "__main__":
    main()
