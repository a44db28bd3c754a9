"""Blender in worker processes: each renders at most a fixed number of frames of one sequence, then exits.

Blender keeps memory it never returns (images, caches, Python objects of the
scene); a worker process that exits gives all of it back, so a job of
thousands of frames runs at the memory of its largest share. The parent plans,
starts workers one after another, turns their report lines into progress, and
writes the manifest; it never imports Blender.

Run by the parent as `python -m aquasim.dataset.workers TASK_JSON`; the worker prints
one report line per frame on stdout, everything else it prints is passed on.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from aquasim.contract.layout import frame_files
from aquasim.errors import AquaSimError
from aquasim.render.jobs import frame_done, optional_layers, render_sequence
from aquasim.render.settings import RenderSettings
from aquasim.scene.spec import load_scene, sample_scene, with_overrides

REPORT_PREFIX = "aquasim-worker-report "
ERROR_PREFIX = "aquasim: error: "
DEFAULT_FRAMES_PER_WORKER = 50

#: on_frames(seq_id, n, skipped): n frames of seq_id are complete (skipped: they already were).
FrameCallback = Callable[[str, int, bool], None]


@dataclass(frozen=True)
class SequencePlan:
    """One sequence of a dataset job, every choice made: what a worker needs to render it."""

    index: int  # position in the whole job, which fixes its seed and split
    scene: str
    seq_id: str
    seed: int
    n_frames: int
    camera: str | None  # None: the scene file's rig.camera
    split: str
    virtual_labels: bool = False  # also write the optional virtual_labels layer
    scene_overrides: dict = field(default_factory=dict)  # the config's replacements of the scene file's keys


class WorkerFailed(AquaSimError):
    """A worker exited with an error; the message says which sequence, which frames and why."""


def frame_chunks(todo: list[int], frames_per_worker: int) -> list[range]:
    """Runs of consecutive frames still to render, cut to at most frames_per_worker each: one worker per chunk."""
    chunks: list[range] = []
    start = None
    for position, frame in enumerate(todo):
        if start is None:
            start = frame
        run_ends = position + 1 == len(todo) or todo[position + 1] != frame + 1
        if run_ends or frame + 1 - start == frames_per_worker:
            chunks.append(range(start, frame + 1))
            start = None
    return chunks


def render_planned_sequence(plan: SequencePlan, settings: RenderSettings, root: Path, frames_per_worker: int,
                            on_frames: FrameCallback) -> int:
    """Render the frames of plan not yet on disk, in fresh worker processes; returns how many were started.

    Chunks of one sequence run one after another, never side by side: a worker
    clears the sequence's stale temporary files when it starts.
    """
    optional = optional_layers(plan.virtual_labels)
    todo = [i for i in range(plan.n_frames) if not frame_done(root, frame_files(plan.seq_id, i, optional))]
    if len(todo) < plan.n_frames:
        on_frames(plan.seq_id, plan.n_frames - len(todo), True)
    chunks = frame_chunks(todo, frames_per_worker)
    for chunk in chunks:
        _run_worker(plan, settings, root, chunk, on_frames)
    return len(chunks)


def _run_worker(plan: SequencePlan, settings: RenderSettings, root: Path, frames: range,
                on_frames: FrameCallback) -> None:
    task = {"plan": asdict(plan), "settings": asdict(settings), "root": str(Path(root).resolve()),
            "frames": [frames.start, frames.stop]}
    parent = os.getpid()
    process = subprocess.Popen([sys.executable, "-m", "aquasim.dataset.workers", json.dumps(task)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                               text=True, bufsize=1,
                               preexec_fn=(lambda: _die_with_parent(parent)) if sys.platform == "linux" else None)
    last_lines: deque[str] = deque(maxlen=5)
    try:
        for line in process.stdout:
            if line.startswith(REPORT_PREFIX):
                report = json.loads(line[len(REPORT_PREFIX):])
                on_frames(plan.seq_id, report["frames"], report["skipped"])
            elif line.strip():
                last_lines.append(line.rstrip())
                if not line.startswith(ERROR_PREFIX):  # an error comes back once, in WorkerFailed's message
                    sys.stderr.write(line)
        code = process.wait()
    finally:
        if process.poll() is None:  # we are being interrupted: take the worker down with us
            process.kill()
            process.wait()
    if code != 0:
        where = f"{plan.seq_id} frames {frames.start}..{frames.stop - 1}"
        if code < 0:
            why = f"killed by signal {signal.Signals(-code).name}" + (" (out of memory?)" if code == -9 else "")
        else:
            errors = [line for line in last_lines if line.startswith(ERROR_PREFIX)]
            why = errors[-1].removeprefix(ERROR_PREFIX) if errors else (
                f"exit code {code}: {last_lines[-1] if last_lines else 'no output'}")
        raise WorkerFailed(f"worker for {where} failed: {why}")


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel kills the worker when its parent dies (kill -9 too), so no orphan renders on."""
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


class _ReportToParent:
    """Stands in for aquasim.progress.Progress in render_sequence: one report line per frame, for the parent."""

    def advance(self, n: int = 1, skipped: bool = False, note: str = "") -> None:
        print(REPORT_PREFIX + json.dumps({"frames": n, "skipped": skipped}), flush=True)


def worker_main(argv: list[str]) -> int:
    task = json.loads(argv[0])
    plan = SequencePlan(**task["plan"])
    settings = RenderSettings(**task["settings"])
    try:
        spec = with_overrides(load_scene(plan.scene), plan.scene_overrides)
        desc = sample_scene(spec, plan.seed, plan.n_frames, settings.width, settings.height, plan.camera)
        render_sequence(desc, settings, Path(task["root"]), plan.seq_id, plan.split, progress=_ReportToParent(),
                        frames=range(*task["frames"]), virtual_labels=plan.virtual_labels)
    except AquaSimError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(worker_main(sys.argv[1:]))
