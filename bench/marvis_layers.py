"""Where a MARVIS network's time goes at 960x540 on one CPU thread: milliseconds per block in torch eager float32
(torch.profiler) and in OpenVINO float32 and INT8 (its PERF_COUNT per executed node), with each block's
multiply-accumulates.

Run: .venv/bin/python bench/run.py marvis_layers [--models marvis marvis-s ...]  (about a minute per model on one
core). A block is a top-level module of the network with what its forward does between it and the next one:
stage2 holds stage2, its max pool and stage2_attention; up4 holds up4, the upsampling, the skip addition and
up4_block; head holds the head and the logits' upsampling; "input" is the padding before stage1. OpenVINO nodes
without a module in their name (norms and splits it fused) and top-level ops (pool, resize, add) count with the
block that ran before them, in execution order; torch ops outside any module likewise. Each figure is the median
over --runs forward passes (default 7) of the same 960x540 input; INT8 is calibrated on 8 synthetic pairs (its
speed does not depend on its ranges). Untrained weights time the same as trained ones. OpenVINO's times are wall
time per node: on a loaded machine read the shares within a column, and compare networks with bench/marvis_speed.py.
"""

import argparse
import os
import statistics
import tempfile
from collections import defaultdict

import numpy as np
import torch
from torch import nn

from marvis.data.features import FeatureSettings
from marvis.deploy.bench import BENCH_CALIBRATION
from marvis.deploy.export import onnx_bytes
from marvis.deploy.quantize import int8_model, openvino_core, synthetic_calibration
from marvis.nn.model import count_parameters
from marvis.nn.networks import MARVIS_NETWORKS, build_network

HEIGHT, WIDTH = 540, 960
INPUT_BLOCK = "input"


def block_of(module_name: str) -> str:
    """The block a top-level module belongs to: stage2_attention to stage2, up4_block to up4."""
    return module_name.removesuffix("_attention").removesuffix("_block")


def multiply_accumulates(network: nn.Module, x: torch.Tensor) -> dict[str, float]:
    """Multiply-accumulates of each block's convolutions (the network's only learned products) for input x."""
    macs = defaultdict(float)
    handles = []
    for name, module in network.named_modules():
        if isinstance(module, nn.Conv2d):
            per_output = module.in_channels // module.groups * module.kernel_size[0] * module.kernel_size[1]

            block = block_of(name.split(".")[0])

            def count(_module, _inputs, output, block=block, per_output=per_output):
                macs[block] += output.numel() * per_output

            handles.append(module.register_forward_hook(count))
    with torch.inference_mode():
        network(x)
    for handle in handles:
        handle.remove()
    return dict(macs)


def torch_block_times(network: nn.Module, x: torch.Tensor, runs: int) -> dict[str, float]:
    """Median CPU milliseconds of each block in eager torch, from torch.profiler's ranges around top-level modules."""
    ranges = {}

    def enter(module, _inputs):
        ranges[module] = torch.profiler.record_function(f"block:{module.block_name}")
        ranges[module].__enter__()

    def leave(module, _inputs, _output):
        ranges.pop(module).__exit__(None, None, None)

    handles = []
    for name, module in network.named_children():
        module.block_name = block_of(name)
        handles += [module.register_forward_pre_hook(enter), module.register_forward_hook(leave)]
    with torch.inference_mode():
        network(x)  # warm-up
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as profile:
            for _ in range(runs):
                with torch.profiler.record_function("forward"):
                    network(x)
    for handle in handles:
        handle.remove()
    forwards = [event for event in profile.events() if event.name == "forward" and event.cpu_parent is None]
    per_run = [_torch_blocks(forward.cpu_children) for forward in forwards]
    return {block: statistics.median(run.get(block, 0.0) for run in per_run) for block in per_run[0]}


def _torch_blocks(events) -> dict[str, float]:
    """Milliseconds per block of one profiled forward from its child events in time order, an op outside any block
    counted with the block before it."""
    times, block = defaultdict(float), INPUT_BLOCK
    for event in sorted(events, key=lambda event: event.time_range.start):
        if event.name.startswith("block:"):
            block = event.name.removeprefix("block:")
        times[block] += event.cpu_time_total / 1000
    return dict(times)


def openvino_block_times(model: bytes | str, modules: set[str], runs: int, precision: str | None) -> dict[str, float]:
    """Median milliseconds of each block in OpenVINO on one thread, from PERF_COUNT's executed nodes. `model` is ONNX
    bytes or an IR file; `precision` an INFERENCE_PRECISION_HINT, or None for the plugin's own (INT8 models)."""
    core = openvino_core()
    network = core.read_model(model)
    network.reshape([1, 2, HEIGHT, WIDTH])
    config = {"INFERENCE_NUM_THREADS": 1, "NUM_STREAMS": 1, "PERFORMANCE_HINT": "LATENCY", "PERF_COUNT": "YES"}
    if precision is not None:
        config["INFERENCE_PRECISION_HINT"] = precision
    request = core.compile_model(network, "CPU", config).create_infer_request()
    x = np.random.default_rng(0).random((1, 2, HEIGHT, WIDTH), dtype=np.float32)
    request.infer({0: x})  # warm-up
    per_run = []
    for _ in range(runs):
        request.infer({0: x})
        times, block = defaultdict(float), INPUT_BLOCK
        for node in request.get_profiling_info():
            parts = node.node_name.split("/")
            if len(parts) > 2 and parts[1] in modules:  # "/stage4/block/fc1/Conv/WithoutBiases"
                block = block_of(parts[1])
            times[block] += node.real_time.total_seconds() * 1000
        per_run.append(times)
    blocks = dict.fromkeys(block for run in per_run for block in run)
    return {block: statistics.median(run.get(block, 0.0) for run in per_run) for block in blocks}


def profile_model(name: str, runs: int, int8_cache: str) -> list[str]:
    """The table of one named network: a row per block, then the totals."""
    torch.manual_seed(0)
    # Channels-last, as the pipeline's eager runtime (marvis/deploy/runtimes.py, TorchRuntime) runs it.
    network = build_network(name, 2).eval().to(memory_format=torch.channels_last)
    x = torch.rand(1, 2, HEIGHT, WIDTH).contiguous(memory_format=torch.channels_last)
    macs = multiply_accumulates(network, x)
    columns = {"torch eager f32": torch_block_times(network, x, runs)}
    model = onnx_bytes(network, 2)
    modules = {module for module, _ in network.named_children()}
    columns["openvino f32"] = openvino_block_times(model, modules, runs, "f32")
    calibration = synthetic_calibration(FeatureSettings(), BENCH_CALIBRATION)
    int8 = str(int8_model(model, calibration, int8_cache))
    columns["openvino int8"] = openvino_block_times(int8, modules, runs, None)
    blocks = list(dict.fromkeys([INPUT_BLOCK, *(block_of(m) for m, _ in network.named_children()), *macs]))
    totals = {label: sum(times.values()) for label, times in columns.items()}
    lines = [
        f"{name}: {count_parameters(network):,} parameters, {sum(macs.values()) / 1e9:.2f} GMAC at {WIDTH}x{HEIGHT}; "
        f"ms per forward pass on one thread (median of {runs}), share of the total in brackets",
        f"{'block':<10} {'GMAC':>6}" + "".join(f" {label:>22}" for label in columns),
    ]
    for block in blocks:
        cells = "".join(
            f" {times.get(block, 0.0):13.1f} ({100 * times.get(block, 0.0) / totals[label]:3.0f} %)"
            for label, times in columns.items()
        )
        lines.append(f"{block:<10} {macs.get(block, 0.0) / 1e9:6.3f}{cells}")
    lines.append(
        f"{'total':<10} {sum(macs.values()) / 1e9:6.3f}" + "".join(f" {t:13.1f}       " for t in totals.values())
    )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=list(MARVIS_NETWORKS), choices=MARVIS_NETWORKS)
    parser.add_argument("--runs", type=int, default=7, help="forward passes timed per runtime (default 7)")
    parser.add_argument("--int8-cache", help="where the INT8 networks are kept (default: a temporary folder)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(
        f"torch {torch.__version__}, one thread; input 1 x 2 x {HEIGHT} x {WIDTH} (gray + one LME map); "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start"
    )
    with tempfile.TemporaryDirectory() as folder:
        for name in args.models:
            for line in profile_model(name, args.runs, args.int8_cache or folder):
                print(line, flush=True)
            print()
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
