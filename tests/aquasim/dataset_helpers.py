"""Helpers for the `aquasim dataset`, `validate` and `merge` tests: a tiny config, the CLI, and byte comparisons."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

from aquasim.cli import main

#: Three harbor sequences (above, below, above) of two 32x18 frames with one sample: one per split.
TINY_CONFIG = """\
name = "tiny"
seed = {seed}
scenes = ["harbor"]
sequences_per_scene = 3
frames_per_sequence = 2
camera = "alternate"

[render]
preset = "tiny"
resolution = "32x18"
samples = 1
"""


#: One harbor sequence of 3 frames at 32x18, one sample: the `aquasim render` and `aquasim export blend` options of
#: the sequence that the tests of the verbs reading a rendered sequence share (conftest.py's harbor_render).
HARBOR = ["--scene", "harbor", "--n", "3", "--preset", "tiny", "--resolution", "32x18", "--samples", "1", "--seed", "5"]


def write_tiny_config(directory: Path, seed: int = 3) -> Path:
    path = Path(directory) / f"tiny_seed{seed}.toml"
    path.write_text(TINY_CONFIG.format(seed=seed))
    return path


def aquasim(*args, check: bool = True, timeout: float = 600) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, "-m", "aquasim.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout
    )
    if check and result.returncode != 0:
        raise AssertionError(f"aquasim {' '.join(map(str, args))} failed ({result.returncode}):\n{result.stderr}")
    return result


def aquasim_here(*args) -> subprocess.CompletedProcess:
    """`aquasim ARGS` through the same main() inside this process, for a verb's further refusals once one of them
    has run in a process of its own: a fresh interpreter's imports cost seconds per refusal. An exception main()
    lets through is raised here, where a process would print its traceback."""
    argv = [str(a) for a in args]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code
    return subprocess.CompletedProcess(["aquasim", *argv], code, stdout.getvalue(), stderr.getvalue())


def dataset_files(root: Path) -> dict[str, bytes]:
    """Every file's bytes but Blender's own log and the manifest (whose command line differs by design)."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(Path(root).rglob("*"))
        if p.is_file() and p.name not in ("blender.log", "manifest.json")
    }


def manifest_without_command(root: Path) -> dict:
    manifest = json.loads((Path(root) / "manifest.json").read_text())
    del manifest["generator"]["command"]
    return manifest


def one_line_error(result: subprocess.CompletedProcess, *needles: str) -> str:
    """The single stderr line of a refused command (exit 2, no traceback), checked to contain every needle."""
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]
