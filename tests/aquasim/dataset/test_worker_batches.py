"""Workers that render several sequences each: how the parent packs them, the worker's reports, and that a
dataset rendered so has the bytes of one rendered one sequence (here: one frame) per worker."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import asdict

import pytest

from aquasim.contract.layout import frame_files
from aquasim.dataset.build import plan_dataset
from aquasim.dataset.config import load_dataset_config
from aquasim.dataset.workers import REPORT_PREFIX, Chunk, SequencePlan, pending_chunks, worker_batches
from tests.aquasim.dataset_helpers import aquasim, aquasim_here, dataset_files, manifest_without_command

#: Two scenes of two sequences of two frames each: a worker that renders them all builds four scenes in turn.
TWO_SCENES = """\
name = "two_scenes"
seed = 5
scenes = ["harbor", "pond"]
sequences_per_scene = 2
frames_per_sequence = 2
camera = "alternate"

[render]
preset = "tiny"
resolution = "64x36"
samples = 1
"""


def _plan(seq_id: str, n_frames: int) -> SequencePlan:
    return SequencePlan(index=0, scene="harbor", seq_id=seq_id, seed=1, n_frames=n_frames, camera=None, split="train")


def _spans(batches: list[list[Chunk]]) -> list[list[tuple[str, int, int]]]:
    return [[(c.plan.seq_id, c.frames.start, c.frames.stop) for c in batch] for batch in batches]


def test_consecutive_chunks_are_packed_into_shares_of_at_most_frames_per_worker(tmp_path):
    plans = [_plan("a", 3), _plan("b", 7), _plan("c", 2), _plan("d", 1)]
    for files in frame_files("c", 0).values():  # frame 0 of c is on disk already
        for rel in files.values():
            if rel is not None:
                (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
                (tmp_path / rel).touch()
    reports = []
    chunks = pending_chunks(plans, tmp_path, 4, lambda *report: reports.append(report))
    assert reports == [("c", 1, True)]
    assert [(c.plan.seq_id, c.frames) for c in chunks] == [
        ("a", range(0, 3)),
        ("b", range(0, 4)),
        ("b", range(4, 7)),
        ("c", range(1, 2)),
        ("d", range(0, 1)),
    ]
    assert _spans(worker_batches(chunks, 4)) == [
        [("a", 0, 3)],
        [("b", 0, 4)],
        [("b", 4, 7), ("c", 1, 2)],
        [("d", 0, 1)],
    ]
    assert _spans(worker_batches(chunks, 1000)) == [_spans([chunks])[0]]  # one worker for the whole job
    assert worker_batches([], 4) == []


@pytest.mark.render
def test_a_worker_renders_its_chunks_in_order_and_names_each_frames_sequence(tiny_dataset, tmp_path):
    config, batched, _ = tiny_dataset
    first, _, last = plan_dataset(load_dataset_config(config))
    task = {  # the last sequence's frame 1 first, then the first sequence's frame 0
        "settings": asdict(load_dataset_config(config).settings),
        "root": str(tmp_path),
        "chunks": [{"plan": asdict(last), "frames": [1, 2]}, {"plan": asdict(first), "frames": [0, 1]}],
    }
    worker = subprocess.run(
        [sys.executable, "-m", "aquasim.dataset.workers"],
        input=json.dumps(task),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert worker.returncode == 0, worker.stderr
    reports = [
        json.loads(line[len(REPORT_PREFIX) :]) for line in worker.stdout.splitlines() if line.startswith(REPORT_PREFIX)
    ]
    assert reports == [
        {"seq_id": "harbor/seq_0002", "frames": 1, "skipped": False},
        {"seq_id": "harbor/seq_0000", "frames": 1, "skipped": False},
    ]
    reference = dataset_files(batched)  # where one worker rendered the three sequences in order
    rendered = dataset_files(tmp_path)
    assert rendered and all(rendered[name] == reference[name] for name in rendered)


@pytest.fixture(scope="module")
def two_scene_builds(tmp_path_factory):
    """(config, root, result) of the two-scene job built with the default --frames-per-worker: one worker that
    renders two scenes in turn (harbor, then pond)."""
    base = tmp_path_factory.mktemp("two_scenes")
    config = base / "two_scenes.toml"
    config.write_text(TWO_SCENES)
    return config, base / "batched", aquasim("dataset", "build", "--config", config, "--out", base / "batched")


@pytest.mark.render
@pytest.mark.slow  # eight Blender start-ups
def test_one_worker_for_several_scenes_renders_the_bytes_of_one_worker_per_frame(two_scene_builds, tmp_path):
    config, batched_root, batched = two_scene_builds
    assert "8 stereo frames (8 rendered now, 0 already done)" in batched.stdout
    assert "1 worker processes" in batched.stdout
    assert "sequences 4/4" in batched.stderr and "frames 8/8" in batched.stderr
    root = tmp_path / "one_frame_per_worker"
    one_per_worker = aquasim("dataset", "build", "--config", config, "--out", root, "--frames-per-worker", "1")
    assert "8 worker processes" in one_per_worker.stdout
    assert dataset_files(batched_root) == dataset_files(root)  # PNG, EXR, CSV, YAML, scene.json, job.json
    assert manifest_without_command(batched_root) == manifest_without_command(root)


@pytest.mark.render
def test_a_failure_inside_a_share_names_its_sequence_and_a_rerun_completes_it(tiny_dataset, tmp_path):
    config, reference, _ = tiny_dataset
    root = tmp_path / "out"
    shutil.copytree(reference, root)
    for cam in ("cam0", "cam1"):  # harbor/seq_0001 lost its frame 1, harbor/seq_0002 everything: one worker's share
        (root / "harbor/seq_0001" / cam / "rgb/000001.png").unlink()
    shutil.rmtree(root / "harbor/seq_0002")
    (root / "manifest.json").unlink()
    (root / "harbor/seq_0002/scene.json").mkdir(parents=True)  # in the way of the file a worker writes first
    failed = aquasim("dataset", "build", "--config", config, "--out", root, check=False)
    assert failed.returncode == 2 and "Traceback" not in failed.stderr, failed.stderr
    message = failed.stderr.strip().splitlines()[-1]  # after the progress lines
    assert message.startswith("aquasim: error: stopped: worker for harbor/seq_0002 frames 0..1 failed: "), message
    assert "harbor/seq_0002/scene.json: could not write" in message and "4 of 6 frames are complete" in message
    assert (root / "harbor/seq_0001/cam1/rgb/000001.png").is_file()  # the share's first sequence was done
    (root / "harbor/seq_0002/scene.json").rmdir()
    rerun = aquasim_here("dataset", "build", "--config", config, "--out", root)
    assert "(2 rendered now, 4 already done)" in rerun.stdout and "1 worker processes" in rerun.stdout
    assert dataset_files(root) == dataset_files(reference)
    assert manifest_without_command(root) == manifest_without_command(reference)
