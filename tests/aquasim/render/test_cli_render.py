"""`aquasim render` end to end through real subprocesses: contract, determinism, kill -9 and resume, bad input."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from aquasim.contract.files import read_exr, read_png
from aquasim.contract.layout import read_manifest
from tests.aquasim.dataset_helpers import aquasim_here

pytestmark = pytest.mark.render

ARGS = ["--scene", "harbor", "--n", "2", "--resolution", "64x36", "--samples", "2", "--preset", "tiny", "--seed", "5"]


def aquasim(*args, check=True, timeout=600):
    result = subprocess.run(
        [sys.executable, "-m", "aquasim.cli", *args], capture_output=True, text=True, timeout=timeout
    )
    if check and result.returncode != 0:
        raise AssertionError(f"aquasim {' '.join(args)} failed ({result.returncode}):\n{result.stderr}")
    return result


def dataset_files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in ("blender.log", "manifest.json")
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("reference")
    aquasim("render", *ARGS, "--out", str(root))
    return root


def test_render_writes_the_dataset_contract(reference):
    manifest = read_manifest(reference)
    (seq,) = manifest["sequences"]
    assert seq["id"] == "harbor/seq_0000" and seq["resolution"] == [64, 36] and len(seq["frames"]) == 2
    assert [f["index"] for f in seq["frames"]] == [0, 1]
    for key in ("scene", "calib", "imu", "imu_gt", "groundtruth", "imu_calib"):
        assert (reference / seq["files"][key]).is_file(), key
    scene = json.loads((reference / seq["files"]["scene"]).read_text())
    assert scene["blender"].startswith("5.0") and scene["seed"] == seq["seed"]
    assert {o["category"] for o in scene["objects"]} >= {"dock", "buoy"}
    for frame in seq["frames"]:
        for cam in ("cam0", "cam1"):
            files = frame[cam]
            rgb, mask, labels = (read_png(reference / files[k]) for k in ("rgb", "mask", "labels"))
            depth = read_exr(reference / files["depth"])["Z"]
            flow = read_exr(reference / files["flow"])
            assert rgb.shape == (36, 64, 3) and rgb.dtype == np.uint8
            assert mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 255}
            assert labels.dtype == np.uint16 and depth.dtype == np.float32 and depth.shape == (36, 64)
            assert set(flow) == {"u", "v"}
            np.testing.assert_array_equal(mask == 255, labels == 1)
            assert 0.05 < (mask == 255).mean() < 0.95  # harbor from above: water and not-water both in view
            assert set(np.unique(labels)) - {0, 1} <= {o["id"] for o in scene["objects"]}
    moved = read_exr(reference / seq["frames"][0]["cam0"]["flow"])["u"]
    assert np.abs(moved).max() > 0.01  # the rig moves, so the flow is not zero


@pytest.mark.slow  # the kill -9 test below compares the frames of two other processes with the reference's too
def test_same_command_and_seed_give_identical_bytes(reference, tmp_path):
    aquasim("render", *ARGS, "--out", str(tmp_path))
    assert dataset_files(tmp_path) == dataset_files(reference)


def test_kill_9_then_rerun_completes_and_equals_an_uninterrupted_run(reference, tmp_path):
    command = [sys.executable, "-m", "aquasim.cli", "render", *ARGS, "--out", str(tmp_path)]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    first_frame = tmp_path / "harbor/seq_0000/cam1/rgb/000000.png"
    deadline = time.monotonic() + 300
    while not first_frame.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first_frame.exists(), "the render never got to its first frame"
    assert not (tmp_path / "manifest.json").exists()  # killed before the end: no manifest yet
    for path in tmp_path.rglob("*"):  # whatever exists under a final name is complete
        if path.suffix == ".png" and not path.name.startswith("."):
            read_png(path)
        elif path.suffix == ".exr" and not path.name.startswith("."):
            read_exr(path)
    rerun = aquasim("render", *ARGS, "--out", str(tmp_path))
    assert "already done" in rerun.stderr
    assert not list(tmp_path.rglob(".*.tmp*"))  # the rerun cleared the killed run's partial files
    assert dataset_files(tmp_path) == dataset_files(reference)


def _one_line_error(result, *needles):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_bad_input_gives_one_line_errors(tmp_path):
    out = str(tmp_path / "out")
    _one_line_error(aquasim("render", "--scene", "atlantis", "--out", out, check=False), "atlantis", "harbor")
    _one_line_error(
        aquasim_here("render", "--scene", "harbor", "--resolution", "64by36", "--out", out),
        "--resolution",
        "WIDTHxHEIGHT",
    )
    _one_line_error(aquasim_here("render", "--scene", "harbor", "--n", "0", "--out", out), "--n")
    _one_line_error(aquasim("render", "--scene", "harbor", "--n", "x", "--out", out, check=False), "--n")  # argparse's
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    _one_line_error(aquasim_here("render", "--scene", "harbor", "--out", str(blocker / "sub")), "--out")
    _one_line_error(
        aquasim_here("render", "--scene", "harbor", "--engine", "povray", "--out", out), "--engine", "cycles"
    )
    _one_line_error(aquasim_here("render", "--scene", "harbor", "--fov", "200", "--out", out), "--fov", "180")
    _one_line_error(aquasim_here("render", "--scene", "harbor", "--baseline", "-1", "--out", out), "--baseline")
    assert not Path(out).exists()  # nothing was started


def test_existing_output_of_other_parameters_is_refused_unless_overwrite(tmp_path):
    small = ["--scene", "harbor", "--n", "1", "--resolution", "16x16", "--samples", "1", "--preset", "tiny"]
    assert aquasim_here("render", *small, "--out", str(tmp_path)).returncode == 0
    before = dataset_files(tmp_path)
    _one_line_error(
        aquasim_here("render", *small, "--seed", "9", "--out", str(tmp_path)), "other parameters", "seed", "--overwrite"
    )
    assert dataset_files(tmp_path) == before  # refused: nothing touched
    assert aquasim_here("render", *small, "--seed", "9", "--out", str(tmp_path), "--overwrite").returncode == 0
    assert dataset_files(tmp_path) != before
    assert json.loads((tmp_path / "job.json").read_text())["seed"] == 9


@pytest.mark.slow  # EEVEE compiles its shaders on software OpenGL: 26 s (2-core Intel Xeon, 2026-12-22)
def test_eevee_renders_a_valid_dataset_with_the_same_masks_as_cycles(tmp_path):
    one = ["--scene", "harbor", "--n", "1", "--resolution", "48x27", "--samples", "2", "--preset", "tiny"]
    aquasim("render", *one, "--engine", "eevee", "--out", str(tmp_path / "eevee"))
    aquasim("render", *one, "--engine", "cycles", "--out", str(tmp_path / "cycles"))
    eevee, cycles = read_manifest(tmp_path / "eevee"), read_manifest(tmp_path / "cycles")
    frame_e, frame_c = eevee["sequences"][0]["frames"][0], cycles["sequences"][0]["frames"][0]
    for cam in ("cam0", "cam1"):
        rgb = read_png(tmp_path / "eevee" / frame_e[cam]["rgb"])
        assert rgb.shape == (27, 48, 3) and rgb.std() > 1.0  # a real picture, not a blank
        for layer in ("mask", "labels"):  # ground truth does not depend on the colour engine
            np.testing.assert_array_equal(
                read_png(tmp_path / "eevee" / frame_e[cam][layer]), read_png(tmp_path / "cycles" / frame_c[cam][layer])
            )


def test_device_gpu_without_a_gpu_fails_in_one_line_and_auto_falls_back(tmp_path):
    from aquasim.render.blender import select_device

    if select_device("auto") != "CPU":
        pytest.skip("this machine has a GPU that Blender sees")
    small = ["--scene", "harbor", "--n", "1", "--resolution", "16x16", "--samples", "1", "--preset", "tiny"]
    _one_line_error(
        aquasim_here("render", *small, "--device", "gpu", "--out", str(tmp_path / "gpu")),
        "--device gpu",
        "--device cpu",
    )
    assert not (tmp_path / "gpu").exists()
    auto = aquasim_here("render", *small, "--device", "auto", "--out", str(tmp_path / "auto"))
    assert auto.returncode == 0, auto.stderr
    assert "renders on CPU (no GPU visible to Blender)" in auto.stderr


def test_rig_options_reach_calibration_timestamps_and_imu(tmp_path):
    rendered = aquasim_here(
        "render",
        "--scene",
        "harbor",
        "--n",
        "2",
        "--resolution",
        "32x18",
        "--samples",
        "1",
        "--preset",
        "tiny",
        "--baseline",
        "0.3",
        "--fov",
        "60",
        "--fps",
        "20",
        "--camera-offset",
        "0.2,0,0.1",
        "--out",
        str(tmp_path),
    )
    assert rendered.returncode == 0, rendered.stderr
    (seq,) = read_manifest(tmp_path)["sequences"]
    assert seq["fps"] == 20.0 and seq["frames"][1]["timestamp_ns"] == 50_000_000
    assert seq["calibration"]["baseline_m"] == pytest.approx(0.3)
    assert seq["calibration"]["K0"][0][0] == pytest.approx(32 / (2 * np.tan(np.radians(30))))
    imu_times = np.loadtxt(tmp_path / seq["files"]["imu"], delimiter=",", comments="#")[:, 0]
    assert np.diff(imu_times).max() == pytest.approx(1e9 / 200)  # 200 Hz is a multiple of 20 fps
    calib = yaml.safe_load((tmp_path / seq["files"]["calib"]).read_text())
    T_imu_cam0 = np.linalg.inv(np.array(calib["cam0"]["T_cam_imu"]))
    np.testing.assert_allclose(T_imu_cam0[:3, 3], [0.2, 0.15, 0.1], atol=1e-9)  # offset + half the baseline left
