"""End-to-end MARVIS frames per second at 960x540 on one CPU thread, per stage and per network runtime.

Run: .venv/bin/python bench/marvis_speed.py  (about 3 minutes on one core, most of it torch.compile;
--no-compile skips the compiled variants). Every installed runtime (torch eager and compiled,
ONNX Runtime, OpenVINO) times the same synthetic frames in this one run, each line with its ratio
to the eager float32 pipeline. Then a table of the named MARVIS networks (marvis/nn/networks.py; --candidates),
each in torch eager float32 and OpenVINO float32 and INT8, all rows taking turns pair by pair, with the flow and
LME at half and a quarter of the frame's size beside them (--candidates-only: only that table, about 2 minutes).
The paper reports 8.06 FPS on one i9 core and 43.48 FPS on an
RTX 4070, with 1.56M parameters (2.56M with RAFT-S). An untrained network times the same as a
trained one; for a checkpoint use `marvis bench --checkpoint C`. "max |p - p_eager|" is each
runtime's largest probability difference from eager float32 on the first frame pair. The timing code is
marvis/deploy/bench.py. OpenVINO INT8 (marvis/deploy/quantize.py) is calibrated on 8 pairs of a second synthetic
sequence and cached under --int8-cache; a line says what `--runtime auto` chooses on this CPU and why, and the
header names the CPU's bfloat16 and INT8 units. --predict adds the shipped model's rows as `marvis bench` gives
them and `marvis predict` without flags on a 960x540 video, with its FPS's ratio to the fastest row.
"""

import argparse
import os
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import cv2
import torch
from torchvision.models.optical_flow import raft_small

from marvis.data.features import FeatureExtractor, FeatureSettings
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.bench import BENCH_CALIBRATION, bench, stage_samples
from marvis.deploy.export import onnx_bytes
from marvis.deploy.predict import int8_calibration, predict
from marvis.deploy.quantize import synthetic_calibration
from marvis.deploy.runtimes import OpenVinoRuntime, TorchRuntime
from marvis.files import write_bytes
from marvis.nn.flow import FarnebackFlow, RAFTSmallFlow
from marvis.nn.model import Marvis, MarvisConfig, count_parameters
from marvis.nn.networks import MARVIS_NETWORKS, build_network
from marvis.training.checkpoint import checkpoint_or_shipped, load_model
from marvis.training.evaluate import network_settings

HEIGHT, WIDTH = 540, 960
PAPER_FPS_CPU, PAPER_FPS_GPU = 8.06, 43.48
FRONT_END_SCALES = (2, 4)  # flow and LME at 1/2 and 1/4 of the frame's size, for the candidates' table


def time_flow_only(name: str, front_end, frames) -> None:
    samples = []
    for gray_prev, gray_curr in zip(frames, frames[1:], strict=False):
        start = time.perf_counter()
        front_end(gray_prev, gray_curr)
        samples.append(time.perf_counter() - start)
    print(f"flow front end {name:<20} {1000 * statistics.median(samples):7.1f} ms per 960x540 pair")


def candidate_runtimes(names, calibration, int8_cache: str) -> dict[tuple[str, str], object]:
    """Each named MARVIS network (untrained, seed 0) in torch eager float32 and OpenVINO float32 and INT8."""
    runtimes = {}
    for name in names:
        torch.manual_seed(0)
        network = build_network(name, 2).eval()
        model = onnx_bytes(network, 2)
        runtimes[name, "torch eager f32"] = TorchRuntime(network)
        runtimes[name, "openvino f32"] = OpenVinoRuntime(model, 1, "f32")
        runtimes[name, "openvino int8"] = OpenVinoRuntime(model, 1, "int8", calibration, int8_cache)
    return runtimes


def front_end_sample(extractor: FeatureExtractor, gray_prev, gray_curr, scale: int) -> float:
    """CPU seconds of the flow and LME computed at 1/scale of the frames' size, the LME map resized back to it: what
    the network's input costs when the front end runs at the network's working resolution."""
    start = time.process_time()
    size = (WIDTH // scale, HEIGHT // scale)
    small = [cv2.resize(gray, size, interpolation=cv2.INTER_AREA) for gray in (gray_prev, gray_curr)]
    lme = extractor.motion_entropy(extractor.estimate_flow(*small))
    cv2.resize(lme[0], (WIDTH, HEIGHT), interpolation=cv2.INTER_LINEAR)
    return time.process_time() - start


def candidate_rows(names, frames: int, int8_cache: str) -> list[str]:
    """A row per candidate and runtime: the stages of the 960x540 pipeline (flow and LME at full size), timed in
    rounds that visit every row once per frame pair so that a change of the machine's load hits all alike; then
    the flow and LME at half and a quarter of the size, and each row's FPS with them."""
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    settings = FeatureSettings()
    extractor = FeatureExtractor(settings)
    runtimes = candidate_runtimes(names, synthetic_calibration(settings, BENCH_CALIBRATION), int8_cache)
    sequence = synthetic_sequence(frames, WIDTH, HEIGHT)
    flow, lme = extractor.flow_front_end, extractor.lme
    samples = {key: {} for key in runtimes}
    front_end = {scale: [] for scale in FRONT_END_SCALES}
    start_load = os.getloadavg()[0]
    for runtime in runtimes.values():  # warm-up: OpenVINO compiles for the shape
        stage_samples(flow, lme, runtime, sequence[:2])
    for first in range(frames - 1):
        pair = sequence[first : first + 2]
        for key, runtime in runtimes.items():
            for stage, values in stage_samples(flow, lme, runtime, pair).items():
                samples[key].setdefault(stage, []).extend(values)
        for scale in FRONT_END_SCALES:
            front_end[scale].append(front_end_sample(extractor, *pair, scale))
    load = f"load average {start_load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end on {os.cpu_count()} cores"
    front_ms = {scale: 1000 * statistics.median(values) for scale, values in front_end.items()}
    sizes = ", ".join(f"{WIDTH // scale}x{HEIGHT // scale} {ms:.1f} ms" for scale, ms in front_ms.items())
    lines = [
        f"Candidates, one thread, median ms CPU per 960x540 frame over {frames - 1} pairs, all rows in one run taking "
        f"turns pair by pair ({load}); flow + LME at 1/2 and 1/4 of the size (the LME map resized back to 960x540): "
        f"{sizes}",
        f"{'network':<11} {'runtime':<16} {'params':>9} {'flow':>5} {'LME':>5} {'network':>7} {'post':>5} "
        f"{'total':>6}  {'FPS':>5} {'vs eager':>8}  " + "  ".join(f"FPS, front end 1/{s}" for s in FRONT_END_SCALES),
    ]
    eager_total = 1000 * statistics.median(samples[names[0], "torch eager f32"]["total"])
    for (name, label), stages in samples.items():
        ms = {stage: 1000 * statistics.median(values) for stage, values in stages.items()}
        parameters = count_parameters(runtimes[name, "torch eager f32"].network)
        projected = "  ".join(
            f"{1000 / (ms['network'] + ms['post'] + front_ms[scale]):17.2f}" for scale in FRONT_END_SCALES
        )
        lines.append(
            f"{name:<11} {label:<16} {parameters:>9,} {ms['flow']:5.1f} {ms['lme']:5.1f} {ms['network']:7.1f} "
            f"{ms['post']:5.1f} {ms['total']:6.1f}  {1000 / ms['total']:5.2f} {eager_total / ms['total']:7.2f}x  "
            f"{projected}"
        )
    return lines


def write_video(path: Path, frames: int) -> Path:
    """A 960x540 video of marvis/data/synthetic.py's scene, as OpenCV writes it (mp4v)."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (WIDTH, HEIGHT))
    for gray in synthetic_sequence(frames, WIDTH, HEIGHT):
        writer.write(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def io_milliseconds(video: Path, masks: Path) -> tuple[float, float]:
    """CPU milliseconds per frame that predict spends outside the pipeline the rows time: decoding a frame of the
    video, and encoding a mask as PNG and writing it (write_bytes, as predict does)."""
    capture, count, start = cv2.VideoCapture(str(video)), 0, time.process_time()
    while capture.read()[0]:
        count += 1
    decode = (time.process_time() - start) / count
    capture.release()
    written = [cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) for path in sorted(masks.glob("*.png"))]
    start = time.process_time()
    for index, mask in enumerate(written):
        write_bytes(masks.parent / "rewritten" / f"{index:06d}.png", cv2.imencode(".png", mask)[1].tobytes())
    return 1000 * decode, 1000 * (time.process_time() - start) / len(written)


def shipped_model_and_predict(args, fastest_full_size: float) -> list[str]:
    """The shipped model as `marvis bench` times it (960x540 frames, the network at its training size), and
    `marvis predict` without flags (--runtime auto) on a 960x540 video of the same synthetic scene: before and after
    the rows, so a change of the machine's load shows, and with --resolution 960x540 against `fastest_full_size`,
    the FPS of the fastest row at 960x540. With --calibration-data one predict run calibrates INT8 on it, as a user
    would once, and a run without flags follows, which finds that model in the INT8 cache. predict also decodes
    the video and writes each mask, which no row does: those are timed apart."""
    checkpoint = checkpoint_or_shipped(None)
    model, settings, payload = load_model(checkpoint)
    settings = network_settings(checkpoint, settings, payload)
    lines = [f"The shipped model ({checkpoint.name}) as `marvis bench` and `marvis predict` run it:"]
    with tempfile.TemporaryDirectory() as folder:
        video = write_video(Path(folder) / "synthetic.mp4", args.video_frames)

        def no_flags(name: str, **options):
            return predict(None, video, Path(folder) / name, runtime="auto", progress=False, log=lines.append,
                           int8_cache=args.int8_cache, **options)  # fmt: skip

        runs = [("first", no_flags("first"))]
        if args.calibration_data:
            lines.append(f"one run with --calibration-data {' '.join(args.calibration_data)}:")
            no_flags("calibrating", calibration_data=args.calibration_data)
            runs.append(("after that run", no_flags("calibrated")))
        calibration = int8_calibration(checkpoint, model, settings.in_channels, payload, (), args.int8_cache)
        rows = bench(
            model, settings, WIDTH, HEIGHT, args.frames, threads=1, compile_network=False, int8_cache=args.int8_cache,
            int8_origin=calibration.origin, int8_missing=calibration.missing,
        )  # fmt: skip
        runs.append(("after the rows", no_flags("last")))
        decode, write = io_milliseconds(video, Path(folder) / "last" / "masks")
        full_size = no_flags("full", resolution=(WIDTH, HEIGHT))
    lines += rows
    lines += compared(runs, rows, decode, write)
    lines.append(
        f"marvis predict --resolution 960x540 ({full_size.runtime}): {full_size.cpu_fps:.2f} FPS in CPU time, "
        f"{full_size.cpu_fps / fastest_full_size:.2f}x the fastest 960x540 row above, {full_size.fps:.2f} wall"
    )
    return lines


def compared(runs, rows: list[str], decode: float, write: float) -> list[str]:
    """Each predict run's CPU-time FPS against the fastest row and the row of the runtime it ran, each with the
    `decode` and `write` milliseconds that predict spends beyond them."""
    row_fps = {row[:38].strip().replace(",", ""): float(row.split(" FPS")[0].split("=")[-1]) for row in rows[1:-2]
               if " ms CPU" in row}  # fmt: skip
    fastest = fps_of(rows[-1])
    lines = [f"predict decodes a 960x540 frame in {decode:.1f} ms and writes its mask in {write:.1f} ms (CPU)"]
    for when, run in runs:
        own = next(fps for label, fps in row_fps.items() if label.startswith(run.runtime))
        with_io = [1000 / (1000 / fps + decode + write) for fps in (fastest, own)]
        wall = run.steady_fps or run.fps  # what predict prints: it reads, resizes and writes on threads of their own
        lines.append(
            f"marvis predict, no flags, {when} ({run.runtime}), {run.frames} frames: {run.cpu_fps:.2f} FPS in CPU "
            f"time = {run.cpu_fps / fastest:.2f}x the fastest row ({run.cpu_fps / with_io[0]:.2f}x it with decoding "
            f"and writing), {run.cpu_fps / own:.2f}x its own row ({run.cpu_fps / with_io[1]:.2f}x); "
            f"{run.fps:.2f} wall, {wall:.2f} after the first frames = {wall / fastest:.2f}x the fastest row"
        )
    return lines


def fps_of(line: str) -> float:
    """The FPS that a `fastest here: LABEL, N FPS` line names."""
    return float(line.rsplit(", ", 1)[1].split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=21, help="frames to time (pairs = frames - 1)")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile variants")
    parser.add_argument("--flow-front-ends", action="store_true", help="also time Farneback and RAFT-small")
    parser.add_argument("--int8-cache", default="runs/int8_cache", help="where the INT8 network is kept")
    parser.add_argument("--predict", action="store_true", help="also the shipped model and `marvis predict` on a video")
    parser.add_argument(
        "--candidates", nargs="*", default=list(MARVIS_NETWORKS), choices=MARVIS_NETWORKS,
        help="the named MARVIS networks of the candidates' table (default all; none: no table)",
    )  # fmt: skip
    parser.add_argument("--candidates-only", action="store_true", help="only the candidates' table")
    parser.add_argument("--video-frames", type=int, default=200, help="frames of the video predicted (default 200)")
    parser.add_argument(
        "--calibration-data", action="append", default=[], help="--predict: a dataset whose train split calibrates INT8"
    )
    args = parser.parse_args()
    if not args.candidates_only:
        runtime_rows(args)
    if args.candidates:
        for line in candidate_rows(args.candidates, args.frames, args.int8_cache):
            print(line, flush=True)


def runtime_rows(args) -> None:
    """The MARVIS network in every installed runtime, the shipped model and predict (--predict), the flow front
    ends (--flow-front-ends)."""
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
    rows = bench(
        network, settings, WIDTH, HEIGHT, args.frames, threads=1, compile_network=not args.no_compile,
        int8_cache=args.int8_cache,
    )  # fmt: skip
    for line in rows:
        print(line, flush=True)
    if args.predict:
        for line in shipped_model_and_predict(args, fps_of(rows[-1])):
            print(line, flush=True)
    if args.flow_front_ends:
        frames = synthetic_sequence(3, WIDTH, HEIGHT)
        time_flow_only("Farneback", FarnebackFlow(), frames)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # untrained weights time the same as trained ones
            time_flow_only("RAFT-small (12 it.)", RAFTSmallFlow(flow_updates=12), frames)


if __name__ == "__main__":
    main()
