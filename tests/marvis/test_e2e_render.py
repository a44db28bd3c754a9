"""End to end through the command lines only: aquasim render, marvis train, eval and predict.

A tiny harbor dataset (3 sequences: train, val and test) is rendered by the real renderer in a
subprocess; every marvis step is a subprocess too, and the test reads only what they write.
"""

import csv
import json
import subprocess
import sys

import cv2
import pytest

# make test-all only (about a minute and a half): training is tested in the test process (training/test_train.py),
# eval and predict through main() (test_cli.py, deploy/test_predict.py), the renderer in tests/aquasim.
pytestmark = [pytest.mark.render, pytest.mark.slow]


def run(*command, timeout=600):
    completed = subprocess.run([str(c) for c in command], capture_output=True, text=True, timeout=timeout)
    assert completed.returncode == 0, f"{command[:4]} failed ({completed.returncode}):\n{completed.stderr[-3000:]}"
    return completed


def test_render_train_eval_predict(tmp_path):
    data, run_dir, cache = tmp_path / "harbor", tmp_path / "run", tmp_path / "cache"
    run(
        sys.executable,
        "-m",
        "aquasim.cli",
        "render",
        "--scene",
        "harbor",
        "--n",
        "4",
        "--sequences",
        "3",
        "--resolution",
        "64x36",
        "--samples",
        "1",
        "--preset",
        "tiny",
        "--out",
        data,
    )
    marvis = (sys.executable, "-m", "marvis.cli")
    run(
        *marvis,
        "train",
        "--data",
        data,
        "--epochs",
        "2",
        "--batch-size",
        "1",
        "--threads",
        "1",
        "--workers",
        "1",
        "--cache-dir",
        cache,
        "--out",
        run_dir,
    )
    for name in ("last.pt", "best.pt", "metrics.csv", "curves.png"):
        assert (run_dir / name).is_file(), name
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    assert len(rows) == 2 and float(rows[1]["train_loss"]) < float(rows[0]["train_loss"])

    evaluated = run(
        *marvis,
        "eval",
        "--checkpoint",
        run_dir / "best.pt",
        "--data",
        data,
        "--split",
        "test",
        "--cache-dir",
        cache,
        "--json",
        tmp_path / "eval.json",
    )
    report = json.loads((tmp_path / "eval.json").read_text())
    assert report["split"] == "test" and report["samples"] == 3 and set(report["per_scene"]) == {"harbor"}
    for name in ("iou", "f1", "precision", "recall"):
        value = report["overall"][name]
        assert value is None or 0 <= value <= 1
    assert report["overall"]["pixels"] == 3 * 64 * 36
    assert "overall" in evaluated.stdout and "camera" in evaluated.stdout

    manifest = json.loads((data / "manifest.json").read_text())
    test_sequence = next(s for s in manifest["sequences"] if s["split"] == "test")
    frames_dir = data / test_sequence["id"] / "cam0" / "rgb"
    run(
        *marvis,
        "predict",
        "--checkpoint",
        run_dir / "best.pt",
        "--input",
        frames_dir,
        "--out",
        tmp_path / "pred",
        "--overlay",
        tmp_path / "pred" / "overlay.mp4",
    )
    masks = sorted((tmp_path / "pred" / "masks").glob("*.png"))
    assert len(masks) == len(test_sequence["frames"])
    assert all(cv2.imread(str(m), cv2.IMREAD_UNCHANGED).shape == (36, 64) for m in masks)
    overlay = cv2.VideoCapture(str(tmp_path / "pred" / "overlay.mp4"))
    assert int(overlay.get(cv2.CAP_PROP_FRAME_COUNT)) == len(masks)
