"""End-to-end MARVIS frames per second at 960x540 on one CPU thread, split into flow, LME and network.

Run: .venv/bin/python bench/marvis_speed.py  (about 1 minute on one core, half of it torch.compile;
add --no-compile to time only the eager network). The paper reports 8.06 FPS on one i9 core and
1.56M parameters (2.56M with RAFT-S).
"""

import argparse
import statistics
import time
import warnings

import cv2
import numpy as np
import torch
import torch._inductor.config as inductor_config
from torchvision.models.optical_flow import raft_small

from marvis.flow import DISFlow, FarnebackFlow, RAFTSmallFlow
from marvis.lme import LocalMotionEntropy
from marvis.model import Marvis, MarvisConfig, count_parameters

HEIGHT, WIDTH = 540, 960
PAPER_FPS_CPU = 8.06


def synthetic_sequence(frames: int, seed: int = 0) -> list[np.ndarray]:
    """A textured scene panning right by 2 px a frame whose lower half (the 'water') changes at random."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur((rng.random((HEIGHT, WIDTH + 2 * frames)) * 255).astype(np.uint8), (0, 0), 2)
    sequence = []
    for index in range(frames):
        frame = texture[:, 2 * index : 2 * index + WIDTH].copy()
        water = cv2.GaussianBlur((rng.random((HEIGHT // 2, WIDTH)) * 255).astype(np.uint8), (0, 0), 3)
        frame[HEIGHT // 2 :] = water
        sequence.append(frame)
    return sequence


def median_ms(samples: list[float]) -> float:
    return 1000 * statistics.median(samples)


def time_pipeline(
    flow_front_end, lme: LocalMotionEntropy, network, frames: list[np.ndarray], use_bf16: bool
) -> dict[str, float]:
    """Median milliseconds per frame of each stage over consecutive pairs.

    Stages are timed in CPU time of this (the only working) thread, so other jobs on a shared
    machine do not inflate them; "wall" is the wall-clock time of the whole frame.
    """
    stages = {"flow": [], "lme": [], "network": [], "total": [], "wall": []}
    for gray_prev, gray_curr in zip(frames, frames[1:]):
        wall_start, start = time.perf_counter(), time.thread_time()
        flow = flow_front_end(gray_prev, gray_curr)
        after_flow = time.thread_time()
        with torch.inference_mode():
            lme_maps = lme(torch.from_numpy(flow).permute(2, 0, 1)[None])
            after_lme = time.thread_time()
            gray = torch.from_numpy(gray_curr)[None, None].float().div_(255)
            x = torch.cat([gray, lme_maps], dim=1).contiguous(memory_format=torch.channels_last)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=use_bf16):
                probability = torch.sigmoid(network(x).float())
        end, wall_end = time.thread_time(), time.perf_counter()
        assert probability.shape == (1, 1, HEIGHT, WIDTH)
        stages["flow"].append(after_flow - start)
        stages["lme"].append(after_lme - after_flow)
        stages["network"].append(end - after_lme)
        stages["total"].append(end - start)
        stages["wall"].append(wall_end - wall_start)
    times = {name: median_ms(samples) for name, samples in stages.items()}
    times["best"] = 1000 * min(stages["total"])
    return times


def report(name: str, times: dict[str, float]) -> None:
    print(
        f"{name:<34} flow {times['flow']:5.1f}  LME {times['lme']:5.1f}  network {times['network']:6.1f}"
        f"  total {times['total']:6.1f} ms CPU = {1000 / times['total']:5.2f} FPS"
        f"  (best frame {times['best']:6.1f} ms; wall {times['wall']:6.1f} ms = {1000 / times['wall']:5.2f} FPS)"
    )


def time_flow_only(name: str, front_end, frames: list[np.ndarray]) -> None:
    samples = []
    for gray_prev, gray_curr in zip(frames, frames[1:]):
        start = time.perf_counter()
        front_end(gray_prev, gray_curr)
        samples.append(time.perf_counter() - start)
    print(f"flow front end {name:<20} {median_ms(samples):7.1f} ms per 960x540 pair")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=21, help="frames to time (pairs = frames - 1)")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile variants")
    parser.add_argument("--flow-front-ends", action="store_true", help="also time Farneback and RAFT-small")
    args = parser.parse_args()

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    frames = synthetic_sequence(args.frames)
    torch.manual_seed(0)
    network = Marvis(MarvisConfig(in_channels=2)).eval().to(memory_format=torch.channels_last)
    lme = LocalMotionEntropy(windows=(7,))
    flow = DISFlow()
    parameters = count_parameters(network)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raft_parameters = count_parameters(raft_small(weights=None))
    print(
        f"MARVIS network: {parameters:,} parameters (paper 1.56M); "
        f"with RAFT-small {parameters + raft_parameters:,} (paper 2.56M)"
    )
    print(
        f"torch {torch.__version__}, one thread; OpenCV {cv2.__version__}, one thread; "
        f"DIS preset {flow.preset}; LME k=7, {lme.bins} bins"
    )
    print(f"median ms per 960x540 frame over {args.frames - 1} pairs; paper: {PAPER_FPS_CPU} FPS on one i9 core")

    report("eager, float32, channels-last", time_pipeline(flow, lme, network, frames, use_bf16=False))
    if not args.no_compile:
        compiled = torch.compile(network)
        for use_bf16, name in ((False, "torch.compile, float32"), (True, "torch.compile, bfloat16 autocast")):
            start = time.perf_counter()
            # Freezing folds BatchNorm into the convolutions and the weights into constants; it must
            # be on while compiling (the first call), and torch.compile(options=...) does not set it.
            with inductor_config.patch(freezing=True):
                time_pipeline(flow, lme, compiled, frames[:2], use_bf16)
            print(f"  ({name}: compiled in {time.perf_counter() - start:.0f} s)")
            report(name, time_pipeline(flow, lme, compiled, frames, use_bf16))
        x = torch.rand(1, 2, HEIGHT, WIDTH).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            reference = torch.sigmoid(network(x))
            with torch.autocast("cpu", dtype=torch.bfloat16):
                low_precision = torch.sigmoid(compiled(x).float())
        print(
            f"  bfloat16 vs float32 probabilities: max difference {(low_precision - reference).abs().max().item():.4f}"
        )
    if args.flow_front_ends:
        time_flow_only("Farneback", FarnebackFlow(), frames[:3])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # untrained weights time the same as trained ones
            time_flow_only("RAFT-small (12 it.)", RAFTSmallFlow(flow_updates=12), frames[:3])


if __name__ == "__main__":
    main()
