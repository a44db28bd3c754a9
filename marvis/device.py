"""Where MARVIS runs: `--device cpu|cuda|auto`, and what CUDA adds (mixed precision, pinned memory, channels-last).

On the CPU nothing changes: no autocast, no scaler, default memory format, so CPU results are the
float32 results of before. On CUDA, forward passes run under bfloat16 autocast, or float16 with a
GradScaler for training on GPUs without bfloat16; DataLoaders pin host memory so batches copy
asynchronously, and the network and its inputs are channels-last, the layout cuDNN's convolutions prefer.
"""

import contextlib

import torch

from marvis.errors import MarvisError

DEVICE_CHOICES = ("cpu", "cuda", "auto")


def resolve_device(kind: str) -> torch.device:
    """torch.device for a --device value; auto is CUDA when torch sees a device, else the CPU."""
    if kind not in DEVICE_CHOICES:
        raise MarvisError(f"--device {kind!r}: allowed are {', '.join(DEVICE_CHOICES)}")
    if kind == "cuda" and not torch.cuda.is_available():
        raise MarvisError("--device cuda: no CUDA device is visible to torch here; use --device cpu or auto")
    if kind == "auto":
        kind = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(kind)


def describe_choice(kind: str, device: torch.device) -> str | None:
    """The line the CLI prints on stderr saying which device a run uses; None for a plain --device cpu."""
    if device.type == "cuda":
        return f"marvis: using CUDA device {torch.cuda.get_device_name(device)} ({precision_name(device)} autocast)"
    if kind == "auto":
        return "marvis: --device auto: no CUDA device visible to torch, using the CPU (float32)"
    return None


def mixed_precision_dtype(device: torch.device) -> torch.dtype | None:
    """bfloat16 on CUDA where supported, float16 on older CUDA GPUs, None (float32) on the CPU."""
    if device.type != "cuda":
        return None
    return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16


def precision_name(device: torch.device) -> str:
    dtype = mixed_precision_dtype(device)
    return "float32" if dtype is None else str(dtype).removeprefix("torch.")


def autocast(device: torch.device):
    """The mixed-precision context of a forward pass on `device` (a no-op on the CPU)."""
    dtype = mixed_precision_dtype(device)
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=dtype)


def grad_scaler(device: torch.device) -> torch.amp.GradScaler:
    """A GradScaler that scales only under float16 autocast (bfloat16 and float32 need none)."""
    return torch.amp.GradScaler(device.type, enabled=mixed_precision_dtype(device) == torch.float16)


def uses_pinned_memory(device: torch.device) -> bool:
    return device.type == "cuda"


def prepare_network(network: torch.nn.Module, device: torch.device) -> torch.nn.Module:
    """The network on `device`, channels-last on CUDA."""
    network = network.to(device)
    return network.to(memory_format=torch.channels_last) if device.type == "cuda" else network


def to_device(tensor: torch.Tensor, device: torch.device) -> torch.Tensor:
    """A batch tensor on `device` (asynchronous from pinned memory), 4-D ones channels-last on CUDA."""
    if device.type != "cuda":
        return tensor.to(device)
    tensor = tensor.to(device, non_blocking=True)
    return tensor.contiguous(memory_format=torch.channels_last) if tensor.dim() == 4 else tensor
