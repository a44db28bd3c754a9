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
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from marvis.data.features import FeatureExtractor, FeatureSettings, features_input
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.auto import RuntimeChoice, choose_runtime, cpu_features, installed_packages
from marvis.deploy.export import onnx_bytes
from marvis.deploy.quantize import synthetic_calibration
from marvis.deploy.runtimes import CPU, OnnxRuntime, OpenVinoRuntime, TorchRuntime, installed_runtimes
from marvis.nn.lme import LocalMotionEntropy

STAGES = ("flow", "lme", "network", "post")
BENCH_CALIBRATION = 8  # synthetic pairs that calibrate the INT8 row: its speed does not depend on its ranges


def logits_to_mask(logits: torch.Tensor, size: tuple[int, int]) -> np.ndarray:
    """B x 1 x h x w logits -> B x H x W uint8 masks (255 = virtual) at size (H, W): the post-processing stage."""
    if logits.shape[-2:] != size:
        logits = torch.nn.functional.interpolate(logits, size=size, mode="bilinear", align_corners=False)
    return (logits[:, 0] > 0).numpy().astype(np.uint8) * 255


def _prepared(frame: np.ndarray, resize: Callable[[np.ndarray], np.ndarray] | None) -> np.ndarray:
    """A frame at the network's resolution, in gray: BGR (a camera's) is converted after the resize, as
    pair_features does."""
    frame = frame if resize is None else resize(frame)
    return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame


def stage_samples(
    flow_front_end,
    lme: LocalMotionEntropy | None,
    network: Callable[[torch.Tensor], torch.Tensor],
    frames: list[np.ndarray],
    device: torch.device = CPU,
    batch: int = 1,
    image_channels: int = 1,
    resize: Callable[[np.ndarray], np.ndarray] | None = None,
    cues: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, list[float]]:
    """Seconds per frame of each stage, one sample per batch of `batch` consecutive pairs.

    `network` is a runtime: a float32 CPU input tensor in, float32 CPU logits out. Without an LME
    layer or `cues` (the baselines) no flow is computed; `cues` (a FeatureExtractor's motion_cues) is timed with
    the LME; with image_channels 3 the gray frame is repeated into three channels, which costs the network what
    an RGB frame does.

    On the CPU stages are timed in CPU time of this process (all its threads), so other jobs on
    a shared machine do not inflate them and a runtime's helper threads are not hidden. `frames` are gray, or BGR
    as a camera gives them (`marvis bench`), whose conversion to gray is timed with the flow; `resize` (a
    FeatureExtractor's) takes the frames to the network's resolution, timed with the flow too, once per frame.
    On CUDA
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
    size = frames[0].shape[:2]  # post-processing gives masks at the frames' own size

    for first in range(0, len(pairs) - batch + 1, batch):
        group = pairs[first : first + batch]
        # Frame t-1 of the batch's first pair was prepared as frame t of the pair before it, and kept, as
        # `marvis predict` keeps it (MaskPredictor.prepare): each frame is prepared once, in the time of its pair.
        previous = _prepared(group[0][0], resize)
        wall_start, start = time.perf_counter(), now()
        currents = [_prepared(current, resize) for _, current in group]
        group = list(zip([previous, *currents[:-1]], currents, strict=True))
        if lme is not None or cues is not None:
            flows = np.stack([flow_front_end(gray_prev, gray_curr) for gray_prev, gray_curr in group])
        after_flow = now()
        with torch.inference_mode():
            gray = torch.from_numpy(np.stack([gray_curr for _, gray_curr in group]))[:, None]
            if lme is None:
                lme_maps = gray.new_zeros((len(group), 0, *gray.shape[-2:]), dtype=torch.float32)
            else:
                lme_maps = lme(torch.from_numpy(flows).permute(0, 3, 1, 2).to(device)).cpu()
            if cues is not None:
                lme_maps = torch.cat([lme_maps, torch.from_numpy(np.stack([cues(flow) for flow in flows]))], dim=1)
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
    cues: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, float]:
    """Median milliseconds per frame of each stage over batches of `batch` consecutive pairs (see stage_samples)."""
    return medians(stage_samples(flow_front_end, lme, network, frames, device, batch, image_channels, resize, cues))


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


def _probe_input(extractor: FeatureExtractor, bgr_prev: np.ndarray, bgr_curr: np.ndarray) -> torch.Tensor:
    """The network input of one frame pair as `marvis predict` builds it, to compare each runtime's probabilities
    with eager float32's."""
    return features_input(extractor.pair_features(bgr_prev, bgr_curr))[None]


def runtime_variants(
    network: nn.Module, in_channels: int, runtimes: Sequence[str], compile_network: bool, device: torch.device,
    threads: int, native_bfloat16: bool = True, int8_calibration: Sequence[torch.Tensor] | None = None,
    int8_cache: str | Path | None = None,
) -> dict[tuple[str, str], tuple[str, Callable]]:  # fmt: skip
    """The network in each requested runtime, eager float32 first: (runtime, precision) -> (label, runtime).

    Precisions are make_runtime's, and "compiled" and "compiled bf16" for torch.compile. INT8 comes with
    `int8_calibration` and `int8_cache`.
    """
    variants = {}
    if "torch" in runtimes:
        variants["torch", "default"] = ("torch eager, float32", TorchRuntime(network, device))
        if compile_network:
            emulated = "" if native_bfloat16 or device.type != "cpu" else " (emulated: no bfloat16 units)"
            variants["torch", "compiled"] = ("torch.compile, float32", TorchRuntime(network, device, compiled=True))
            variants["torch", "compiled bf16"] = (
                f"torch.compile, bfloat16 autocast{emulated}", TorchRuntime(network, device, True, torch.bfloat16),
            )  # fmt: skip
    if device.type == "cpu" and any(name in runtimes for name in ("onnxruntime", "openvino")):
        model = onnx_bytes(network, in_channels)
        if "onnxruntime" in runtimes:
            variants["onnxruntime", "default"] = ("onnxruntime, float32", OnnxRuntime(model, threads))
        if "openvino" in runtimes:
            default = OpenVinoRuntime(model, threads)
            variants["openvino", "default"] = (f"openvino, {default.precision} (its default)", default)
            if default.precision != "float32":
                variants["openvino", "f32"] = ("openvino, float32", OpenVinoRuntime(model, threads, "f32"))
            elif not native_bfloat16:  # what a bfloat16 setting copied from another CPU costs here
                emulated = OpenVinoRuntime(model, threads, "bf16")
                variants["openvino", "bf16"] = ("openvino, bfloat16 (emulated: no bfloat16 units)", emulated)
            if int8_calibration is not None:
                int8 = OpenVinoRuntime(model, threads, "int8", int8_calibration, int8_cache)
                variants["openvino", "int8"] = ("openvino, int8", int8)
    return variants


def chosen_row(choice: RuntimeChoice, variants: dict[tuple[str, str], tuple[str, Callable]]) -> str | None:
    """The label of the row that runs what --runtime auto chose; OpenVINO's default row is its own precision's."""
    key = (choice.runtime, choice.precision)
    default = variants.get(("openvino", "default"))
    if key not in variants and choice.runtime == "openvino" and default is not None:
        if {"float32": "f32", "bfloat16": "bf16"}.get(default[1].precision) == choice.precision:
            key = ("openvino", "default")
    return variants[key][0] if key in variants else None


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
    int8_cache: str | Path | None = None,
    int8_origin: str | None = None,
    int8_missing: str = "an untrained network has no calibration data",
) -> list[str]:
    """Report lines: one per runtime variant (default: every installed runtime), what --runtime auto chooses, and
    the fastest. "auto" in `runtimes` stands for the runtime auto chooses, given what would calibrate INT8 for
    predict (`int8_origin`, or None and why not: predict.int8_calibration). With `int8_cache` (and NNCF) OpenVINO
    INT8 is timed too, calibrated on synthetic frames: its speed does not depend on its ranges, its masks do.

    `settings` are the model's feature settings (for a checkpoint, network_settings gives those predict runs):
    they name the flow front end, the LME, the image channels and the resolution the width x height frames are
    resized to (None: the network runs at width x height, as for bench/marvis_speed.py's untrained network).
    """
    features, installed = cpu_features(), installed_packages()
    int8 = int8_cache is not None and "nncf" in installed and device.type == "cpu"
    choice = choose_runtime(features, installed, int8_origin, device.type, int8_missing)
    runtimes = installed_runtimes() if runtimes is None else list(runtimes)
    runtimes = list(dict.fromkeys(choice.runtime if name == "auto" else name for name in runtimes))
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    extractor = FeatureExtractor(settings)  # the flow, LME and resize of `marvis predict`
    lme = extractor.lme
    network_size = "" if settings.resolution is None else f", network at {'x'.join(map(str, settings.resolution))}"
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else "the CPU"
    lines = [
        f"torch {torch.__version__}, OpenCV {cv2.__version__}, {threads} thread(s); flow {describe_flow(settings)}; "
        f"LME windows {settings.lme_windows}{f', cues {list(settings.cues)}' if settings.cues else ''}"
        f"{f', {lme.bins} bins, magnitude scale {lme.magnitude_scale}' if lme else ' (no flow)'}; "
        f"{settings.image_channels} image channel(s); network on {where}, batch {batch}; "
        f"median ms per {width}x{height} frame{network_size} over {frames - 1} pairs; runtimes: {', '.join(runtimes)}"
        f"; CPU: {features.name} ({features.units()})"
    ]
    calibration = synthetic_calibration(settings, BENCH_CALIBRATION) if int8 and "openvino" in runtimes else None
    variants = runtime_variants(
        network, settings.in_channels, runtimes, compile_network, device, threads, features.native_bfloat16,
        calibration, int8_cache,
    )  # fmt: skip
    if any("emulated" in label for label, _ in variants.values()):
        lines.append(
            f"warning: {features.units()}: the bfloat16 rows are emulated, as a bfloat16 setting copied from a CPU "
            f"with AMX or AVX512-BF16 would run here (refused by marvis predict)"
        )
    rows, results = _timed_rows(extractor, list(variants.values()), width, height, frames, device, batch)
    lines += rows
    chosen = chosen_row(choice, variants)
    timed = f"; its row: {chosen}, {1000 / results[chosen]:.2f} FPS" if chosen in results else "; not timed here"
    lines.append(choice.line() + timed)
    label = min(results, key=results.get)
    lines.append(f"fastest here: {label}, {1000 / results[label]:.2f} FPS")
    return lines


def _timed_rows(extractor, variants, width, height, frames, device, batch) -> tuple[list[str], dict[str, float]]:
    """One line per (label, runtime), all timed on the same synthetic frames, and each label's total ms."""
    lme, flow, resize = extractor.lme, extractor.flow_front_end, extractor.resize
    image_channels = extractor.settings.image_channels
    cues = extractor.motion_cues if extractor.settings.cues else None
    # Colour frames, as `marvis predict` gets them from a camera or a video: their resize and conversion to gray
    # are timed with the flow.
    sequence = [cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR) for gray in synthetic_sequence(frames, width, height)]
    probe = _probe_input(extractor, sequence[0], sequence[1])
    clock = "wall" if device.type == "cuda" else "CPU"
    warm_ups = {}
    for label, runtime in variants:
        start = time.perf_counter()  # the first batch compiles (torch.compile, OpenVINO) or warms up
        stage_samples(flow, lme, runtime, sequence[: batch + 1], device, batch, image_channels, resize, cues)
        warm_ups[label] = time.perf_counter() - start
    # Variants take turns batch by batch, so a change in the machine's load hits them all alike.
    samples = {label: {} for label, _ in variants}
    for first in range(0, frames - batch, batch):
        for label, runtime in variants:
            batch_samples = stage_samples(
                flow, lme, runtime, sequence[first : first + batch + 1], device, batch, image_channels, resize, cues
            )
            for name, values in batch_samples.items():
                samples[label].setdefault(name, []).extend(values)
    lines, totals, eager_total, eager_probability = [], {}, None, None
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
        totals[label] = times["total"]
    return lines, totals
