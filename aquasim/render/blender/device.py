"""Which device Cycles renders on, and keeping Blender's own console output out of ours."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path

import bpy

from aquasim.errors import AquaSimError


@contextlib.contextmanager
def blender_output_to(log_path: Path):
    """Send Blender's chatter (render statistics, EGL warnings) to a log file, so our progress bar stays readable."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(log_path, "ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            for fd, original in zip((1, 2), saved):
                os.dup2(original, fd)
                os.close(original)


GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")  # in order of preference


def select_device(kind: str) -> str:
    """Point Cycles at a device for kind 'cpu', 'gpu' or 'auto'; returns 'CPU' or the GPU backend it uses.

    'gpu' without a device Blender can see is an error; 'auto' then falls back to the CPU.
    """
    if kind == "cpu":
        return "CPU"
    prefs = bpy.context.preferences.addons["cycles"].preferences
    with blender_output_to(Path(tempfile.gettempdir()) / "aquasim_device_probe.log"):  # library probing noise
        for backend in GPU_BACKENDS:
            try:
                prefs.compute_device_type = backend
            except TypeError:  # not built into this Blender
                continue
            prefs.refresh_devices()
            gpus = [d for d in prefs.devices if d.type == backend]
            if gpus:
                for device in prefs.devices:
                    device.use = device.type == backend
                return backend
    if kind == "gpu":
        raise AquaSimError(
            f"--device gpu: Blender sees no {'/'.join(GPU_BACKENDS)} device here; use --device cpu or --device auto"
        )
    return "CPU"
