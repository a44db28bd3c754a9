"""`aquasim dataset build` and `aquasim merge` end to end on tiny renders: the serial build, resume, shards and
their merge, kill -9 and rerun, a full disk, an unwritable output."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import psutil
import pytest

from aquasim.contract.files import read_exr, read_png
from aquasim.dataset.merge import merge_shards
from aquasim.dataset.validate import validate_dataset
from aquasim.errors import AquaSimError
from tests.aquasim.dataset_helpers import (
    aquasim,
    aquasim_here,
    dataset_files,
    manifest_without_command,
    one_line_error,
    write_tiny_config,
)

pytestmark = pytest.mark.render


def test_build_writes_a_valid_dataset_with_every_split_and_both_cameras(tiny_dataset):
    _, root, result = tiny_dataset
    assert validate_dataset(root).ok
    manifest = json.loads((root / "manifest.json").read_text())
    assert [s["id"] for s in manifest["sequences"]] == [f"harbor/seq_{k:04d}" for k in range(3)]
    assert sorted(s["split"] for s in manifest["sequences"]) == ["test", "train", "val"]
    cameras = [
        json.loads((root / s["files"]["scene"]).read_text())["parameters"]["drawn"]["rig"]["camera"]
        for s in manifest["sequences"]
    ]
    assert cameras == ["above", "below", "above"]
    assert all(s["resolution"] == [32, 18] and len(s["frames"]) == 2 for s in manifest["sequences"])
    assert manifest["generator"]["command"].startswith("aquasim dataset build --config")
    assert "sequences 3/3" in result.stderr and "frames 6/6" in result.stderr  # the workers' progress reached us
    summary = result.stdout
    assert "3 sequences (train 1, val 1, test 1), 6 stereo frames (6 rendered now, 0 already done)" in summary
    assert "1 worker processes" in summary  # the three 2-frame sequences fit one worker's 50 frames
    assert "2 above, 1 below" in summary and "disk used" in summary
    virtual = float(summary.split("harbor")[1].split("%")[0].split()[-1])
    masks = [
        read_png(root / frame[cam]["mask"])
        for seq in manifest["sequences"]
        for frame in seq["frames"]
        for cam in ("cam0", "cam1")
    ]
    assert virtual == pytest.approx(100 * sum((m == 255).sum() for m in masks) / sum(m.size for m in masks), abs=0.05)


def test_a_rerun_resumes_without_rendering_and_another_config_is_refused(tiny_dataset, tmp_path):
    config, reference, _ = tiny_dataset
    root = tmp_path / "copy"
    shutil.copytree(reference, root)
    before = dataset_files(root)
    rerun = aquasim_here("dataset", "build", "--config", config, "--out", root)
    assert "0 rendered now, 6 already done" in rerun.stdout and "0 worker processes" in rerun.stdout
    assert dataset_files(root) == before
    other = write_tiny_config(tmp_path, seed=4)
    one_line_error(
        aquasim_here("dataset", "build", "--config", other, "--out", root), "other parameters", "config", "--overwrite"
    )
    assert dataset_files(root) == before


@pytest.fixture(scope="module")
def shard_outputs(tiny_dataset, tmp_path_factory):
    """The tiny job as two shards; shard 1 recycles its worker after every frame."""
    config = tiny_dataset[0]
    base = tmp_path_factory.mktemp("shards")
    first = aquasim_here("dataset", "build", "--config", config, "--out", base / "s0", "--shard", "0/2")
    second = aquasim_here(
        "dataset", "build", "--config", config, "--out", base / "s1", "--shard", "1/2", "--frames-per-worker", "1"
    )
    return base / "s0", base / "s1", first, second


def test_shards_merge_into_exactly_the_serial_dataset(tiny_dataset, shard_outputs, tmp_path):
    reference = tiny_dataset[1]
    s0, s1, first, second = shard_outputs
    assert "1 worker processes" in first.stdout  # harbor/seq_0000 and seq_0002 in one
    assert "2 worker processes" in second.stdout  # harbor/seq_0001, a fresh Blender per frame
    assert [s["id"] for s in json.loads((s1 / "manifest.json").read_text())["sequences"]] == ["harbor/seq_0001"]
    merged = tmp_path / "merged"
    result = aquasim_here("merge", "--out", merged, s1, s0)  # any order
    assert f"wrote {merged / 'manifest.json'}" in result.stdout
    assert dataset_files(merged) == dataset_files(reference)  # job.json too: the merge is the whole job
    assert manifest_without_command(merged) == manifest_without_command(reference)
    assert validate_dataset(merged).ok
    assert os.stat(merged / "harbor/seq_0001/cam0/rgb/000000.png").st_nlink == 2  # hard-linked, not copied


def _copy(source, target):
    shutil.copytree(source, target)
    return target


def test_merge_refuses_overlapping_missing_unfinished_and_foreign_shards(shard_outputs, tmp_path):
    s0, s1, _, _ = shard_outputs
    out = tmp_path / "out"
    with pytest.raises(AquaSimError, match="overlapping shards: .* are both shard 0/2"):
        merge_shards([s0, _copy(s0, tmp_path / "again")], out)
    with pytest.raises(AquaSimError, match="shard 1/2 missing"):
        merge_shards([s0], out)
    unfinished = _copy(s1, tmp_path / "unfinished")
    (unfinished / "manifest.json").unlink()
    with pytest.raises(AquaSimError, match="not finished; rerun"):
        merge_shards([s0, unfinished], out)
    foreign = _copy(s1, tmp_path / "foreign")
    job = json.loads((foreign / "job.json").read_text())
    job["config"]["seed"] = 4
    (foreign / "job.json").write_text(json.dumps(job))
    with pytest.raises(AquaSimError, match=r"shards of different jobs \(their job.json differ in: config\)"):
        merge_shards([s0, foreign], out)
    smuggled = _copy(s1, tmp_path / "smuggled")  # shard 1 claims a sequence of shard 0
    manifest = json.loads((smuggled / "manifest.json").read_text())
    manifest["sequences"].insert(0, json.loads((s0 / "manifest.json").read_text())["sequences"][0])
    (smuggled / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(AquaSimError, match="overlapping shards: harbor/seq_0000 is in both"):
        merge_shards([s0, smuggled], out)
    assert not out.exists()  # every refusal came before anything was written
    one_line_error(aquasim("merge", "--out", out, s0, check=False), "shard 1/2 missing")


def _workers_of(pid: int) -> list[psutil.Process]:
    with contextlib.suppress(psutil.NoSuchProcess):
        return [
            p
            for p in psutil.Process(pid).children(recursive=True)
            if "aquasim.dataset.workers" in " ".join(p.cmdline())
        ]
    return []


def test_kill_9_mid_build_then_rerun_completes_with_the_same_bytes(tiny_dataset, shard_outputs, tmp_path):
    """Shard 1/2 (harbor/seq_0001) killed between its frames, against the same shard built in one go."""
    config = tiny_dataset[0]
    reference = shard_outputs[1]
    root = tmp_path / "out"
    shard = ["--shard", "1/2"]
    command = [sys.executable, "-m", "aquasim.cli", "dataset", "build", "--config", str(config), "--out", str(root)]
    command += shard
    build = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    midway = root / "harbor/seq_0001/cam1/rgb/000000.png"
    deadline = time.monotonic() + 300
    workers: list[psutil.Process] = []
    while not (midway.exists() and (workers := _workers_of(build.pid))) and time.monotonic() < deadline:
        assert build.poll() is None, "the build ended before it could be killed"
        time.sleep(0.05)
    assert workers, "the build never got past harbor/seq_0001 frame 0"
    os.kill(build.pid, signal.SIGKILL)  # the parent only: its worker must not render on as an orphan
    build.wait()
    gone, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive, f"orphaned workers: {alive}"
    assert not (root / "manifest.json").exists()
    for path in root.rglob("*"):  # whatever exists under a final name is complete
        if path.suffix == ".png" and not path.name.startswith("."):
            read_png(path)
        elif path.suffix == ".exr" and not path.name.startswith("."):
            read_exr(path)
    rerun = aquasim_here("dataset", "build", "--config", config, "--out", root, *shard)  # its worker: a process
    assert rerun.returncode == 0 and "already done" in rerun.stdout, rerun.stderr
    assert not list(root.rglob(".*.tmp*"))
    assert dataset_files(root) == dataset_files(reference)  # no file missing, extra, duplicated or different
    assert manifest_without_command(root) == manifest_without_command(reference)
    assert validate_dataset(root).ok


@contextlib.contextmanager
def _small_file_system(path, size: str, read_only: bool = False):
    """A tmpfs of the given size mounted at path (root only); skips the test where mounting is not allowed."""
    path.mkdir(parents=True, exist_ok=True)
    options = f"size={size}" + (",ro" if read_only else "")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here to fill it up ({mounted.stderr.strip()}); needs root")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=True)


@pytest.mark.slow  # two builds on a tmpfs mounted for it (root only): 12 s (2-core Intel Xeon, 2026-12-22)
def test_a_full_disk_stops_with_a_clear_message_and_keeps_complete_frames(tiny_dataset, tmp_path):
    config, reference, _ = tiny_dataset
    with _small_file_system(tmp_path / "disk", "120k") as disk:
        root = disk / "out"
        shard = ("--shard", "0/3")  # harbor/seq_0000 alone
        full = aquasim("dataset", "build", "--config", config, "--out", root, *shard, check=False)
        assert full.returncode == 2 and "Traceback" not in full.stderr, full.stderr
        message = full.stderr.strip().splitlines()[-1]
        assert message.startswith("aquasim: error: stopped: worker for harbor/seq_0000"), message
        assert "MiB free on" in message and "rerun the same command to resume" in message, message
        assert not (root / "manifest.json").exists()
        kept = [p for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")]
        for path in kept:
            if path.suffix == ".png":
                read_png(path)
            elif path.suffix == ".exr":
                read_exr(path)
        assert (root / "job.json").is_file() and len(kept) > 3
        subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)  # the user frees space
        assert aquasim_here("dataset", "build", "--config", config, "--out", root, *shard).returncode == 0
        sequence = {k: v for k, v in dataset_files(root).items() if k.startswith("harbor/")}
        assert sequence == {k: v for k, v in dataset_files(reference).items() if k.startswith("harbor/seq_0000/")}
        assert validate_dataset(root).ok


def test_an_unwritable_output_directory_is_refused_in_one_line(tiny_dataset, tmp_path):
    config = tiny_dataset[0]
    if os.geteuid() == 0:  # root writes through permission bits: use a read-only file system instead
        context = _small_file_system(tmp_path / "readonly", "1m", read_only=True)
    else:
        (tmp_path / "readonly").mkdir()
        (tmp_path / "readonly").chmod(0o555)
        context = contextlib.nullcontext(tmp_path / "readonly")
    with context as readonly:
        one_line_error(
            aquasim("dataset", "build", "--config", config, "--out", readonly / "out", check=False),
            f"--out {readonly / 'out'}: cannot write there",
        )
        line = one_line_error(aquasim_here("dataset", "build", "--config", config, "--out", readonly), str(readonly))
        assert "cannot write there" in line or "could not write" in line, line
        assert not any(readonly.iterdir())
