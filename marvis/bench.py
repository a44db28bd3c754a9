"""`marvis bench`: frames per second of the inference pipeline (flow, LME, network), on the CPU or CUDA.

The fast path is torch.compile with inductor freezing (BatchNorm folded into the convolutions,
weights made constants) and bfloat16 autocast, which runs on AMX units where the CPU has them.
Freezing must be on while torch.compile compiles, i.e. around the first call;
torch.compile(options={"freezing": True}) did not apply it (docs/marvis.md, Speed).
"""

import statistics
import time

import cv2
import numpy as np
import torch
import torch._inductor.config as inductor_config

from marvis.flow import DISFlow
from marvis.lme import LocalMotionEntropy

CPU = torch.device("cpu")


def synthetic_sequence(frames: int, width: int, height: int, seed: int = 0) -> list[np.ndarray]:
    """A textured scene panning right by 2 px a frame whose lower half (the 'water') changes at random."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur((rng.random((height, width + 2 * frames)) * 255).astype(np.uint8), (0, 0), 2)
    sequence = []
    for index in range(frames):
        frame = texture[:, 2 * index : 2 * index + width].copy()
        water_rows = height - height // 2
        frame[height // 2 :] = cv2.GaussianBlur((rng.random((water_rows, width)) * 255).astype(np.uint8), (0, 0), 3)
        sequence.append(frame)
    return sequence


def time_pipeline(
    flow_front_end,
    lme: LocalMotionEntropy | None,
    network,
    frames: list[np.ndarray],
    use_bf16: bool,
    device: torch.device = CPU,
    batch: int = 1,
    image_channels: int = 1,
) -> dict[str, float]:
    """Median milliseconds per frame of each stage over batches of `batch` consecutive pairs.

    Without an LME layer (the baselines) no flow is computed; with image_channels 3 the gray
    frame is repeated into three channels, which costs the network what an RGB frame does.

    On the CPU stages are timed in CPU time of the calling thread, so other jobs on a shared
    machine do not inflate them (exact with one torch thread; with more, work on other threads is
    not counted). On CUDA they are wall time with the device synchronised after each stage, since
    its work is asynchronous; flow runs on the CPU (OpenCV), the LME and network on the device, and
    the probabilities come back to the host. "wall" is the wall-clock time of the whole batch.
    Every time is divided by the batch size.
    """
    on_cuda = device.type == "cuda"
    clock = time.perf_counter if on_cuda else time.thread_time

    def now() -> float:
        if on_cuda:
            torch.cuda.synchronize(device)
        return clock()

    pairs = list(zip(frames, frames[1:], strict=False))
    if len(pairs) < batch:
        raise ValueError(f"{len(frames)} frames give {len(pairs)} pairs, fewer than a batch of {batch}")
    stages = {"flow": [], "lme": [], "network": [], "total": [], "wall": []}
    for first in range(0, len(pairs) - batch + 1, batch):
        group = pairs[first : first + batch]
        wall_start, start = time.perf_counter(), now()
        if lme is not None:
            flows = np.stack([flow_front_end(gray_prev, gray_curr) for gray_prev, gray_curr in group])
        after_flow = now()
        with torch.inference_mode():
            gray = torch.from_numpy(np.stack([gray_curr for _, gray_curr in group]))[:, None].to(device)
            if lme is None:
                lme_maps = gray.new_zeros((len(group), 0, *gray.shape[-2:]), dtype=torch.float32)
            else:
                lme_maps = lme(torch.from_numpy(flows).permute(0, 3, 1, 2).to(device))
            after_lme = now()
            image = gray.float().div_(255).expand(-1, image_channels, -1, -1)
            x = torch.cat([image, lme_maps], dim=1).contiguous(memory_format=torch.channels_last)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_bf16):
                probability = torch.sigmoid(network(x).float()).cpu()
        end, wall_end = now(), time.perf_counter()
        if probability.shape[0] != len(group) or probability.shape[-2:] != group[0][1].shape:
            shape = tuple(probability.shape)
            raise RuntimeError(f"network returned {shape} for {len(group)} frames of {group[0][1].shape}")
        stages["flow"].append((after_flow - start) / batch)
        stages["lme"].append((after_lme - after_flow) / batch)
        stages["network"].append((end - after_lme) / batch)
        stages["total"].append((end - start) / batch)
        stages["wall"].append((wall_end - wall_start) / batch)
    times = {name: 1000 * statistics.median(samples) for name, samples in stages.items()}
    times["best"] = 1000 * min(stages["total"])
    return times


def compile_frozen(
    network,
    flow_front_end,
    lme: LocalMotionEntropy | None,
    frames: list[np.ndarray],
    use_bf16: bool,
    device: torch.device = CPU,
    batch: int = 1,
    image_channels: int = 1,
):
    """torch.compile(network), compiled with freezing on by running it once on the first pair.

    Returns the compiled network and the seconds the compilation took.
    """
    compiled = torch.compile(network)
    start = time.perf_counter()
    with inductor_config.patch(freezing=True):
        time_pipeline(flow_front_end, lme, compiled, frames[: batch + 1], use_bf16, device, batch, image_channels)
    return compiled, time.perf_counter() - start


def format_times(name: str, times: dict[str, float], clock: str = "CPU") -> str:
    return (
        f"{name:<34} flow {times['flow']:5.1f}  LME {times['lme']:5.1f}  network {times['network']:6.1f}"
        f"  total {times['total']:6.1f} ms {clock} = {1000 / times['total']:5.2f} FPS"
        f"  (best frame {times['best']:6.1f} ms; wall {times['wall']:6.1f} ms = {1000 / times['wall']:5.2f} FPS)"
    )


def bench(
    network,
    lme_windows: tuple[int, ...],
    width: int,
    height: int,
    frames: int = 21,
    threads: int = 1,
    compile_network: bool = True,
    dis_preset: str = "fast",
    device: torch.device = CPU,
    batch: int = 1,
    image_channels: int = 1,
) -> list[str]:
    """Report lines: the eager float32 pipeline, then (compile_network) compiled float32 and bfloat16."""
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    sequence = synthetic_sequence(frames, width, height)
    network = network.eval().to(device=device, memory_format=torch.channels_last)
    lme, flow = (LocalMotionEntropy(windows=lme_windows) if lme_windows else None), DISFlow(dis_preset)
    where = torch.cuda.get_device_name(device) if device.type == "cuda" else "the CPU"
    clock = "wall" if device.type == "cuda" else "CPU"
    lines = [
        f"torch {torch.__version__}, OpenCV {cv2.__version__}, {threads} thread(s); DIS preset {dis_preset}; "
        f"LME windows {lme_windows}{f', {lme.bins} bins' if lme else ' (no flow)'}; "
        f"{image_channels} image channel(s); network on {where}, batch {batch}; "
        f"median ms per {width}x{height} frame over {frames - 1} pairs",
        format_times(
            "eager, float32, channels-last",
            time_pipeline(flow, lme, network, sequence, False, device, batch, image_channels),
            clock,
        ),
    ]
    if compile_network:
        for use_bf16, name in ((False, "torch.compile, float32"), (True, "torch.compile, bfloat16 autocast")):
            compiled, seconds = compile_frozen(network, flow, lme, sequence, use_bf16, device, batch, image_channels)
            lines.append(f"  ({name}: compiled in {seconds:.0f} s)")
            times = time_pipeline(flow, lme, compiled, sequence, use_bf16, device, batch, image_channels)
            lines.append(format_times(name, times, clock))
    return lines
