"""What a GPU buys: Cycles seconds per stereo pair (GPU and CPU), MARVIS frames per second and
training steps per second on CUDA.

Run: .venv/bin/python bench/gpu.py  (meant to finish in under 8 minutes: the Cycles renders come
last and one still running at 8 minutes is stopped and reported; --quick: tiny sizes, eager
only, for checking the script on any machine). It installs nothing and needs only the
project's .venv (torch with CUDA, bpy 5.0, OpenCV). Each section runs on its own and is skipped
with a line saying why when its device is missing: no CUDA device visible to torch, or no
CUDA/OptiX device seen by Blender (or an `aquasim render` without --device).
--marvis-device cpu runs the MARVIS sections on the CPU, to check them where no GPU is lent.
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from marvis.data.features import FeatureSettings
from marvis.deploy.bench import bench
from marvis.device import grad_scaler, prepare_network, to_device
from marvis.nn.losses import MarvisLoss
from marvis.nn.model import Marvis, MarvisConfig
from marvis.training.train import train_step

# render_frames: the two sequence lengths whose time difference is the per-pair figure. At --quick's tiny size a pair
# takes about 0.6 s, as much as the render process's start-up varies, so the two lengths lie further apart there.
FULL = {
    "resolution": (960, 540),
    "preset": "final",
    "frames": 21,
    "train_batch": 8,
    "train_steps": 10,
    "compile": True,
    "render_frames": (1, 2),
}
QUICK = {
    "resolution": (96, 54),
    "preset": "tiny",
    "frames": 9,
    "train_batch": 2,
    "train_steps": 2,
    "compile": False,
    "render_frames": (1, 5),
}
NO_CUDA = "skipped: no CUDA device visible to torch"
BUDGET_S = 480  # the whole script; the renders, last, get what is left of it


def section(title: str) -> None:
    print(f"\n== {title} ==", flush=True)


def render_seconds(device: str, preset: str, resolution: str, frames: int, scratch: Path, timeout: float) -> float:
    """Wall seconds of `aquasim render --device DEVICE` for one sequence of `frames` stereo frames."""
    command = [
        sys.executable, "-m", "aquasim.cli", "render", "--scene", "harbor", "--n", str(frames), "--preset", preset,
        "--resolution", resolution, "--seed", "0", "--device", device, "--out", str(scratch / f"{device}_{frames}"),
    ]  # fmt: skip
    start = time.perf_counter()
    completed = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    if completed.returncode != 0:
        raise RuntimeError((completed.stderr.strip().splitlines() or ["no message"])[-1])
    return time.perf_counter() - start


def cycles_section(settings: dict, deadline: float) -> None:
    """Seconds per stereo pair: render two sequence lengths; their difference leaves out start-up and scene build.

    A render still running at the deadline is stopped and reported as such.
    """
    width, height = settings["resolution"]
    section(f"Cycles, preset {settings['preset']} at {width}x{height}: seconds per stereo pair")
    resolution = f"{width}x{height}"
    with tempfile.TemporaryDirectory(prefix="gpu_bench_") as scratch:
        for device in ("gpu", "cpu"):
            try:
                seconds = []
                shorter, longer = settings["render_frames"]
                for frames in (shorter, longer):
                    left = max(deadline - time.perf_counter(), 1.0)
                    seconds.append(render_seconds(device, settings["preset"], resolution, frames, Path(scratch), left))
            except subprocess.TimeoutExpired:
                print(f"{device}: skipped: still rendering at the end of the script's {BUDGET_S} s budget")
                continue
            except RuntimeError as exc:
                if device == "gpu":
                    print(f"gpu: skipped: Blender sees no CUDA/OptiX device ({exc})")
                else:
                    print(f"cpu: failed: {exc}")
                continue
            per_pair = (seconds[1] - seconds[0]) / (longer - shorter)
            print(f"{device}: {per_pair:.2f} s per stereo pair (colour and ground truth)", flush=True)


def marvis_device(kind: str) -> torch.device | None:
    if kind == "cuda" and not torch.cuda.is_available():
        return None
    return torch.device(kind)


def inference_section(settings: dict, device: torch.device | None) -> None:
    width, height = settings["resolution"]
    section(f"MARVIS end to end at {width}x{height}, per stage, batch 1 and 8")
    if device is None:
        print(NO_CUDA)
        return
    torch.manual_seed(0)
    network = Marvis(MarvisConfig(in_channels=2))
    for batch in (1, 8):
        frames = max(settings["frames"], 2 * batch + 1)
        lines = bench(
            network, FeatureSettings(), width, height, frames, 1, settings["compile"], device=device, batch=batch
        )
        for line in lines:
            print(line, flush=True)


def training_section(settings: dict, device: torch.device | None) -> None:
    """Steps per second of marvis train's own step on a synthetic batch (the data loading is not timed)."""
    width, height = settings["resolution"]
    batch, steps = settings["train_batch"], settings["train_steps"]
    section(f"MARVIS training steps per second at {width}x{height}, batch {batch}")
    if device is None:
        print(NO_CUDA)
        return
    torch.manual_seed(0)
    network = prepare_network(Marvis(MarvisConfig(in_channels=2)), device).train()
    optimizer = torch.optim.AdamW(network.parameters(), lr=1e-3)
    scaler, loss_function = grad_scaler(device), MarvisLoss(0.8, 0.1, 0.1)
    x = to_device(torch.rand(batch, 2, height, width), device)
    mask = to_device((torch.rand(batch, 1, height, width) > 0.5).float(), device)
    egc = to_device(torch.rand(batch, 1, height, width), device)
    train_step(network, optimizer, scaler, loss_function, x, mask, egc)  # warm-up: cuDNN autotuning, allocator
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    start = time.perf_counter()
    for _ in range(steps):
        _, terms = train_step(network, optimizer, scaler, loss_function, x, mask, egc)
    loss = terms.total.item()  # waits for the device
    seconds = time.perf_counter() - start
    print(f"{steps / seconds:.2f} steps/s ({1000 * seconds / steps:.0f} ms per step of {batch}; loss {loss:.4f})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes, eager only: checks the script")
    parser.add_argument("--marvis-device", choices=["cuda", "cpu"], default="cuda", help="default cuda")
    parser.add_argument("--skip-render", action="store_true", help="leave out the Cycles section")
    args = parser.parse_args()
    settings = QUICK if args.quick else FULL
    started = time.perf_counter()
    print(f"torch {torch.__version__}; CUDA visible to torch: {torch.cuda.is_available()}")
    device = marvis_device(args.marvis_device)
    inference_section(settings, device)
    training_section(settings, device)
    if args.skip_render:
        section("Cycles: seconds per stereo pair")
        print("skipped: --skip-render")
    else:
        cycles_section(settings, started + BUDGET_S)
    print(f"\ndone in {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
