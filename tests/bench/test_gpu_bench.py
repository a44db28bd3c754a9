"""bench/gpu.py on a machine without a GPU: every section prints its header and either a figure
or a line saying why it was skipped, and the script exits 0."""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "gpu.py"
SECTIONS = ("== Cycles", "== MARVIS end to end", "== MARVIS training steps per second")


def run_script(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--quick", *args], capture_output=True, text=True, timeout=240)


def figures(pattern: str, text: str) -> list[float]:
    return [float(value) for value in re.findall(pattern, text)]


@pytest.mark.render
@pytest.mark.slow  # Cycles, then MARVIS end to end and training on the CPU: 24 s (2-core Intel Xeon, 2026-12-22)
def test_quick_run_on_the_cpu_measures_every_section():
    completed = run_script("--marvis-device", "cpu")
    assert completed.returncode == 0, completed.stderr
    out = completed.stdout
    assert all(header in out for header in SECTIONS), out
    assert "batch 1;" in out and "batch 8;" in out
    fps = figures(r"= *([\d.]+) FPS", out)
    assert len(fps) >= 4 and all(value > 0 for value in fps), out  # eager CPU and wall FPS, batch 1 and 8
    assert figures(r"([\d.]+) steps/s", out)[0] > 0
    assert figures(r"cpu: ([\d.]+) s per stereo pair", out)[0] > 0, out
    gpu_line = next(line for line in out.splitlines() if line.startswith("gpu:"))
    if not torch.cuda.is_available():
        assert "skipped: Blender sees no CUDA/OptiX device" in gpu_line


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the messages of a machine without CUDA")
def test_without_cuda_the_marvis_sections_say_they_are_skipped():
    completed = run_script("--skip-render")
    assert completed.returncode == 0, completed.stderr
    assert all(header in completed.stdout for header in SECTIONS)
    assert completed.stdout.count("skipped: no CUDA device visible to torch") == 2
    assert "steps/s" not in completed.stdout and "FPS" not in completed.stdout
