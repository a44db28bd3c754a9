"""`marvis bench`: frames per second of the inference pipeline, stage by stage, in every network runtime.

Stages: flow (OpenCV DIS, after the frames are resized to the network's resolution where the settings
name one, as `marvis predict` resizes them), LME (marvis/nn/lme.py), network (input assembly and the
runtime's forward pass) and post-processing (logits to an 8-bit mask at the frame's size). Runtimes
(marvis/deploy/runtimes.py): torch eager float32; torch.compile with inductor freezing, float32 and under
bfloat16 autocast (AMX units where the CPU has them); ONNX Runtime float32; OpenVINO in its default
precision (bfloat16 on AMX CPUs) and in float32. Every variant times the same frames in one run,
taking turns batch by batch, so their ratios hold even when the load of other jobs changes.
"""

import itertools
import statistics
import time
from collections.abc import Callable, Sequence

import cv2
import numpy as np
import torch
from torch import nn

from marvis.data.features import FeatureExtractor, FeatureSettings, network_input
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.export import onnx_bytes
from marvis.deploy.runtimes import CPU, OnnxRuntime, OpenVinoRuntime, TorchRuntime, installed_runtimes
from marvis.nn.lme import LocalMotionEntropy

STAGES = ("flow", "lme", "network", "post")


def logits_to_mask(logits: torch.Tensor, size: tuple[int, int]) -> np.ndarray:
    """B x 1 x h x w logits -> B x H x W uint8 masks (255 = virtual) at size (H, W): the post-processing stage."""
    if logits.shape[-2:] != size:
        logits = torch.nn.functional.interpolate(logits, size=size, mode="bilinear", align_corners=False)
    return (logits[:, 0] > 0).numpy().astype(np.uint8) * 255


def stage_samples(
    flow_front_end,
    lme: LocalMotionEntropy | None,
    network: Callable[[torch.Tensor], torch.Tensor],
    frames: list[np.ndarray],
    device: torch.device = CPU,
    batch: int = 1,
    image_channels: int = 1,
    resize: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, list[float]]:
    """Seconds per frame of each stage, one sample per batch of `batch` consecutive pairs.

    `network` is a runtime: a float32 CPU input tensor in, float32 CPU logits out. Without an LME
    layer (the baselines) no flow is computed; with image_channels 3 the gray frame is repeated
    into three channels, which costs the network what an RGB frame does.

    On the CPU stages are timed in CPU time of this process (all its threads), so other jobs on
    a shared machine do not inflate them and a runtime's helper threads are not hidden. `resize` (a
    FeatureExtractor's) takes the frames to the network's resolution, timed with the flow. On CUDA
    they are wall time with the device synchronised after each stage, since its work is
    asynchronous. "wall" is the wall-clock time of the whole batch. Every time is divided by the batch size.
    """
    on_cuda = device.type == "cuda"
    clock = time.perf_counter if on_cuda else time.process_time

    def now() -> float:
        if on_cuda:
            torch.cuda.synchronize(device)
        return clock()

    pairs = list(itertools.pairwise(frames))
    if len(pairs) < batch:
        raise ValueError(f"{len(frames)} frames give {len(pairs)} pairs, fewer than a batch of {batch}")
    samples = {name: [] for name in (*STAGES, "total", "wall")}
    size = frames[0].shape  # post-processing gives masks at the frames' own size
    for first in range(0, len(pairs) - batch + 1, batch):
        group = pairs[first : first + batch]
        wall_start, start = time.perf_counter(), now()
        if resize is not None:
            group = [(resize(gray_prev), resize(gray_curr)) for gray_prev, gray_curr in group]
        if lme is not None:
            flows = np.stack([flow_front_end(gray_prev, gray_curr) for gray_prev, gray_curr in group])
        after_flow = now()
        with torch.inference_mode():
            gray = torch.from_numpy(np.stack([gray_curr for _, gray_curr in group]))[:, None]
            if lme is None:
                lme_maps = gray.new_zeros((len(group), 0, *gray.shape[-2:]), dtype=torch.float32)
            else:
                lme_maps = lme(torch.from_numpy(flows).permute(0, 3, 1, 2).to(device)).cpu()
            after_lme = now()
            image = gray.float().div_(255).expand(-1, image_channels, -1, -1)
            logits = network(torch.cat([image, lme_maps], dim=1))
            after_network = now()
            masks = logits_to_mask(logits, size)
        end, wall_end = now(), time.perf_counter()
        if masks.shape != (len(group), *size):
            raise RuntimeError(f"network returned {tuple(logits.shape)} for {len(group)} frames of {group[0][1].shape}")
        for name, seconds in zip(
            (*STAGES, "total", "wall"),
            (after_flow - start, after_lme - after_flow, after_network - after_lme, end - after_network,
             end - start, wall_end - wall_start),
            strict=True,
        ):  # fmt: skip
            samples[name].append(seconds / batch)
    return samples


def medians(samples: dict[str, list[float]]) -> dict[str, float]:
    """Median milliseconds of each stage, and the best (smallest) total."""
    times = {name: 1000 * statistics.median(values) for name, values in samples.items()}
    times["best"] = 1000 * min(samples["total"])
    return times


def time_pipeline(
    flow_front_end,
    lme: LocalMotionEntropy | None,
    network: Callable[[torch.Tensor], torch.Tensor],
    frames: list[np.ndarray],
    device: torch.device = CPU,
    batch: int = 1,
    image_channels: int = 1,
    resize: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, float]:
    """Median milliseconds per frame of each stage over batches of `batch` consecutive pairs (see stage_samples)."""
    return medians(stage_samples(flow_front_end, lme, network, frames, device, batch, image_channels, resize))


def format_times(
    name: str, times: dict[str, float], clock: str = "CPU", eager_total: float | None = None,
    difference: float | None = None,
) -> str:  # fmt: skip
    ratio = f"  x{eager_total / times['total']:4.2f} eager" if eager_total else ""
    if difference is not None:
        ratio += f", max |p - p_eager| {difference:.4f}"
    return (
        f"{name:<38} flow {times['flow']:5.1f}  LME {times['lme']:5.1f}  network {times['network']:6.1f}"
        f"  post {times['post']:4.1f}  total {times['total']:6.1f} ms {clock} = {1000 / times['total']:5.2f} FPS"
        f"{ratio}  (best frame {times['best']:6.1f} ms; wall {times['wall']:6.1f} ms = {1000 / times['wall']:5.2f} FPS)"
    )


def _probe_input(extractor: FeatureExtractor, gray_prev: np.ndarray, gray_curr: np.ndarray) -> torch.Tensor:
    """The network input of one frame pair as `marvis predict` builds it, to compare each runtime's probabilities
    with eager float32's."""
    features = extractor.pair_features(*(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR) for gray in (gray_prev, gray_curr)))
    return network_input(features["image"], features["lme"])[None]


def runtime_variants(
    network: nn.Module, in_channels: int, runtimes: Sequence[str], compile_network: bool, device: torch.device,
    threads: int,
) -> list:  # fmt: skip
    """The network in each requested runtime: (label, runtime), eager float32 first."""
    variants = []
    if "torch" in runtimes:
        variants.append(("torch eager, float32", TorchRuntime(network, device)))
        if compile_network:
            variants.append(("torch.compile, float32", TorchRuntime(network, device, compiled=True)))
            variants.append(("torch.compile, bfloat16 autocast", TorchRuntime(network, device, True, torch.bfloat16)))
    if device.type == "cpu" and any(name in runtimes for name in ("onnxruntime", "openvino")):
        model = onnx_bytes(network, in_channels)
        if "onnxruntime" in runtimes:
            variants.append(("onnxruntime, float32", OnnxRuntime(model, threads)))
        if "openvino" in runtimes:
            default = OpenVinoRuntime(model, threads)
            variants.append((f"openvino, {default.precision} (its default)", default))
            if default.precision != "float32":
                variants.append(("openvino, float32", OpenVinoRuntime(model, threads, "f32")))
    return variants


def describe_flow(settings: FeatureSettings) -> str:
    """The flow front end that a pipeline with these settings runs, in a few words."""
    if settings.flow == "raft_small":
        return f"RAFT-small ({settings.flow_weights})"
    if settings.flow == "farneback":
        return "Farneback"
    return f"DIS {settings.dis_preset}"


def bench(
    network: nn.Module,
    settings: FeatureSettings,
    width: int,
    height: int,
    frames: int = 21,
    threads: int = 1,
    compile_network: bool = True,
    device: torch.device = CPU,
    batch: int = 1,
    runtimes: Sequence[str] | None = None,
) -> list[str]:
    """Report lines: one per runtime variant (default: every installed runtime), then the fastest.

    `settings` are the model's feature settings (for a checkpoint, network_settings gives those predict runs):
    they name the flow front end, the LME, the image channels and the resolution the width x height frames are
    resized to (None: the network runs at width x height, as for bench/marvis_speed.py's untrained network).
    """
    runtimes = installed_runtimes() if runtimes is None else list(runtimes)
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    sequence = synthetic_sequence(frames, width, height)
    extractor = FeatureExtractor(settings)  # the flow, LME and resize of `marvis predict`
    lme, flow, resize = extractor.lme, extractor.flow_front_end, extractor.resize
    image_channels = settings.image_channels
    network_size = "" if settings.resolution is None else f", network at {'x'.join(map(str, settings.resolution))}"
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else "the CPU"
    clock = "wall" if device.type == "cuda" else "CPU"
    header = (
        f"torch {torch.__version__}, OpenCV {cv2.__version__}, {threads} thread(s); flow {describe_flow(settings)}; "
        f"LME windows {settings.lme_windows}"
        f"{f', {lme.bins} bins, magnitude scale {lme.magnitude_scale}' if lme else ' (no flow)'}; "
        f"{image_channels} image channel(s); network on {where}, batch {batch}; "
        f"median ms per {width}x{height} frame{network_size} over {frames - 1} pairs; runtimes: {', '.join(runtimes)}"
    )
    lines = [header]
    in_channels = settings.in_channels
    probe = _probe_input(extractor, sequence[0], sequence[1])
    variants = runtime_variants(network, in_channels, runtimes, compile_network, device, threads)
    warm_ups = {}
    for label, runtime in variants:
        start = time.perf_counter()  # the first batch compiles (torch.compile, OpenVINO) or warms up
        stage_samples(flow, lme, runtime, sequence[: batch + 1], device, batch, image_channels, resize)
        warm_ups[label] = time.perf_counter() - start
    # Variants take turns batch by batch, so a change in the machine's load hits them all alike.
    samples = {label: {} for label, _ in variants}
    for first in range(0, frames - batch, batch):
        for label, runtime in variants:
            batch_samples = stage_samples(
                flow, lme, runtime, sequence[first : first + batch + 1], device, batch, image_channels, resize
            )
            for name, values in batch_samples.items():
                samples[label].setdefault(name, []).extend(values)
    results, eager_total, eager_probability = [], None, None
    for label, runtime in variants:
        times = medians(samples[label])
        probability = torch.sigmoid(runtime(probe))
        difference = None
        if label.startswith("torch eager"):
            eager_total, eager_probability = times["total"], probability
        elif eager_probability is not None:
            difference = (probability - eager_probability).abs().max().item()
        lines.append(format_times(label, times, clock, eager_total, difference))
        if warm_ups[label] > 1:
            lines.append(f"  ({label}: first batch, with compilation, took {warm_ups[label]:.0f} s)")
        results.append((times["total"], label))
    total, label = min(results)
    lines.append(f"fastest here: {label}, {1000 / total:.2f} FPS")
    return lines
