"""Blender in worker processes: each renders at most a fixed number of frames, of one or more sequences, then exits.

Blender keeps memory it never returns (images, caches, Python objects of the
scene); a worker process that exits gives all of it back, so a job of
thousands of frames runs at the memory of its largest share. A worker renders
several short sequences in turn (each from a fresh factory state, as
build_scene starts), so its start-up (Python, bpy, Blender) is paid once per
share, not once per sequence. The parent plans, starts workers one after
another, turns their report lines into progress, and writes the manifest; it
never imports Blender.

Run by the parent as `python -m aquasim.dataset.workers` with the task as JSON on stdin (a
share of many sequences outgrows a command line); the worker prints one report line per
frame on stdout, naming the frame's sequence, everything else it prints is passed on.
"""

from __future__ import annotations

import contextlib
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


@dataclass(frozen=True)
class Chunk:
    """Consecutive frames of one sequence, rendered in one go by one worker."""

    plan: SequencePlan
    frames: range


def frame_chunks(todo: list[int], frames_per_worker: int) -> list[range]:
    """Runs of consecutive frames still to render, cut to at most frames_per_worker each."""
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


def pending_chunks(
    plans: list[SequencePlan], root: Path, frames_per_worker: int, on_frames: FrameCallback
) -> list[Chunk]:
    """The frames of plans not yet on disk, as chunks in plan order; frames already there are reported skipped."""
    chunks = []
    for plan in plans:
        optional = optional_layers(plan.virtual_labels)
        todo = [i for i in range(plan.n_frames) if not frame_done(root, frame_files(plan.seq_id, i, optional))]
        if len(todo) < plan.n_frames:
            on_frames(plan.seq_id, plan.n_frames - len(todo), True)
        chunks += [Chunk(plan, frames) for frames in frame_chunks(todo, frames_per_worker)]
    return chunks


def worker_batches(chunks: list[Chunk], frames_per_worker: int) -> list[list[Chunk]]:
    """Consecutive chunks packed into shares of at most frames_per_worker frames: one worker per share."""
    batches: list[list[Chunk]] = []
    frames = 0  # in the last share
    for chunk in chunks:
        if not batches or frames + len(chunk.frames) > frames_per_worker:
            batches.append([])
            frames = 0
        batches[-1].append(chunk)
        frames += len(chunk.frames)
    return batches


def render_planned_sequences(
    plans: list[SequencePlan], settings: RenderSettings, root: Path, frames_per_worker: int, on_frames: FrameCallback
) -> int:
    """Render the frames of plans not yet on disk, in fresh worker processes; returns how many were started.

    Workers run one after another, never side by side: a worker clears a
    sequence's stale temporary files when it starts on it.
    """
    batches = worker_batches(pending_chunks(plans, root, frames_per_worker, on_frames), frames_per_worker)
    for batch in batches:
        _run_worker(batch, settings, root, on_frames)
    return len(batches)


def render_planned_sequence(
    plan: SequencePlan, settings: RenderSettings, root: Path, frames_per_worker: int, on_frames: FrameCallback
) -> int:
    """render_planned_sequences of one plan (a Ray task renders one sequence)."""
    return render_planned_sequences([plan], settings, root, frames_per_worker, on_frames)


def _run_worker(batch: list[Chunk], settings: RenderSettings, root: Path, on_frames: FrameCallback) -> None:
    task = {
        "settings": asdict(settings),
        "root": str(Path(root).resolve()),
        "chunks": [{"plan": asdict(c.plan), "frames": [c.frames.start, c.frames.stop]} for c in batch],
    }
    parent = os.getpid()
    process = subprocess.Popen(
        [sys.executable, "-m", "aquasim.dataset.workers"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        stdin=subprocess.PIPE,
        text=True,
        bufsize=1,
        preexec_fn=(lambda: _die_with_parent(parent)) if sys.platform == "linux" else None,
    )
    last_lines: deque[str] = deque(maxlen=5)
    reported = 0  # frames of the batch reported so far: the worker renders its chunks in order
    try:
        _send(process.stdin, json.dumps(task))
        for line in process.stdout:
            if line.startswith(REPORT_PREFIX):
                report = json.loads(line[len(REPORT_PREFIX) :])
                on_frames(report["seq_id"], report["frames"], report["skipped"])
                reported += report["frames"]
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
        failed = _chunk_at(batch, reported)
        where = f"{failed.plan.seq_id} frames {failed.frames.start}..{failed.frames.stop - 1}"
        if code < 0:
            why = f"killed by signal {signal.Signals(-code).name}" + (" (out of memory?)" if code == -9 else "")
        else:
            errors = [line for line in last_lines if line.startswith(ERROR_PREFIX)]
            why = (
                errors[-1].removeprefix(ERROR_PREFIX)
                if errors
                else (f"exit code {code}: {last_lines[-1] if last_lines else 'no output'}")
            )
        raise WorkerFailed(f"worker for {where} failed: {why}")


def _send(stdin, text: str) -> None:
    """Write the task and close the pipe; a worker that died at start-up is reported by its exit code and output."""
    with contextlib.suppress(BrokenPipeError):
        stdin.write(text)
    with contextlib.suppress(BrokenPipeError):
        stdin.close()


def _chunk_at(batch: list[Chunk], reported: int) -> Chunk:
    """The chunk a worker was on when it had reported that many frames (the last one if it had finished them all)."""
    for chunk in batch:
        if reported < len(chunk.frames):
            return chunk
        reported -= len(chunk.frames)
    return batch[-1]


def _die_with_parent(parent: int) -> None:
    """Linux: the kernel kills the worker when its parent dies (kill -9 too), so no orphan renders on."""
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


@dataclass(frozen=True)
class _ReportToParent:
    """Stands in for aquasim.progress.Progress in render_sequence: a report line per frame of seq_id, for the parent."""

    seq_id: str

    def advance(self, n: int = 1, skipped: bool = False, note: str = "") -> None:
        print(REPORT_PREFIX + json.dumps({"seq_id": self.seq_id, "frames": n, "skipped": skipped}), flush=True)


def worker_main(task: dict) -> int:
    """Render the task's chunks in order; build_scene resets Blender to factory state for each sequence."""
    settings = RenderSettings(**task["settings"])
    try:
        for chunk in task["chunks"]:
            plan = SequencePlan(**chunk["plan"])
            spec = with_overrides(load_scene(plan.scene), plan.scene_overrides)
            desc = sample_scene(spec, plan.seed, plan.n_frames, settings.width, settings.height, plan.camera)
            render_sequence(
                desc,
                settings,
                Path(task["root"]),
                plan.seq_id,
                plan.split,
                progress=_ReportToParent(plan.seq_id),
                frames=range(*chunk["frames"]),
                virtual_labels=plan.virtual_labels,
            )
    except AquaSimError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(worker_main(json.load(sys.stdin)))
