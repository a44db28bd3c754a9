"""Real training runs on the synthetic dataset: outputs, checkpoints, resume, NaN stop, refused settings."""

import csv
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, replace

import cv2
import numpy as np
import pytest
import torch
from sklearn.metrics import jaccard_score

from marvis.data.manifest import read_manifest
from marvis.errors import MarvisError
from marvis.nn.networks import MARVIS_ARCHITECTURE
from marvis.training.checkpoint import read_checkpoint
from marvis.training.train import METRIC_COLUMNS, TrainConfig, train
from tests.marvis.helpers import tiny_train_config
from tests.marvis.synthetic_dataset import write_dataset


def test_a_run_writes_metrics_curves_and_checkpoints_that_carry_their_provenance(trained_run, synthetic_dataset):
    config, result = trained_run
    out = result.last_checkpoint.parent
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [int(r["epoch"]) for r in rows] == [1, 2] and list(rows[0]) == METRIC_COLUMNS
    assert float(rows[1]["lr"]) == pytest.approx(0.9 * float(rows[0]["lr"])) and float(rows[0]["lr"]) == 1e-3
    for row in rows:
        assert 0 <= float(row["data_wait_share"]) <= 1 and float(row["step_s"]) > 0
    curves = cv2.imread(str(out / "curves.png"))
    assert curves is not None and curves.shape[0] > 100
    payload = torch.load(result.last_checkpoint, map_location="cpu", weights_only=True)
    assert payload["architecture"] == MARVIS_ARCHITECTURE and payload["epoch"] == 2
    assert payload["dataset_manifest_sha256"] == [
        hashlib.sha256((synthetic_dataset / "manifest.json").read_bytes()).hexdigest()
    ]
    assert payload["train_config"]["lr"] == 1e-3 and payload["model_config"]["in_channels"] == 2
    assert payload["feature_settings"]["lme_windows"] == (7,) and payload["code_version"]
    best = read_checkpoint(result.best_checkpoint)
    assert best["best_val_iou"] == max(r["val_iou"] for r in result.history)


def test_training_lowers_the_loss(trained_run):
    _, result = trained_run
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]


def _trivial_val_ious(dataset) -> dict[str, float]:
    """IoU of the virtual class of predictors that ignore the input, on the val targets read from disk (sklearn)."""
    index = read_manifest(dataset)
    masks = [
        cv2.imread(str(dataset / frame["cam0"]["mask"]), cv2.IMREAD_UNCHANGED).ravel() == 255
        for sequence in index.sequences
        if sequence.split == "val"
        for frame in sequence.frames[1:]
    ]
    truth = np.concatenate(masks)
    coin = np.random.default_rng(0).random(truth.shape) < truth.mean()
    return {
        name: jaccard_score(truth, prediction, zero_division=0.0)
        for name, prediction in (
            ("always virtual", np.ones_like(truth)),
            ("always real", np.zeros_like(truth)),
            ("coin", coin),
        )
    }


def test_the_trained_model_beats_every_trivial_predictor_on_val(synthetic_dataset, tmp_path):
    trivial = _trivial_val_ious(synthetic_dataset)
    assert trivial["always virtual"] == pytest.approx(0.5)  # half of each synthetic frame is virtual
    result = train(tiny_train_config(synthetic_dataset, tmp_path / "run", epochs=4))
    # Measured: val IoU 0.0, 0.15, 0.71, 0.79 after epochs 1 to 4 (two epochs do not yet beat "always virtual").
    assert result.history[-1]["val_iou"] > max(trivial.values()) + 0.15, (result.history[-1], trivial)


def assert_same_run(whole, resumed) -> None:
    """The same weights bit for bit and the same metrics per epoch (timings aside)."""
    whole_state, resumed_state = whole.model.state_dict(), resumed.model.state_dict()
    for name in whole_state:
        assert torch.equal(whole_state[name], resumed_state[name]), name
    timing = {"step_s", "data_wait_share", "epoch_s"}
    for a, b in zip(whole.history, resumed.history, strict=True):
        same = {k: v for k, v in a.items() if k not in timing}
        assert {k: v for k, v in b.items() if k not in timing} == pytest.approx(same, rel=0, abs=0, nan_ok=True)


def test_a_resumed_run_matches_an_uninterrupted_one(synthetic_dataset, tmp_path):
    whole = train(tiny_train_config(synthetic_dataset, tmp_path / "whole", epochs=2))
    interrupted = tiny_train_config(synthetic_dataset, tmp_path / "parts", epochs=1)
    train(interrupted)
    # A worker process on purpose: augmentation is seeded per (seed, epoch, sample), not per process. One worker:
    # each loader of each epoch starts its workers anew (about 4 s apiece on a 2-core Intel Xeon, 2026-12-22).
    resumed = train(replace(interrupted, epochs=2, resume=True, workers=1))
    assert_same_run(whole, resumed)


def test_resume_with_other_settings_or_without_a_checkpoint_is_refused(trained_run, tmp_path, synthetic_dataset):
    config, _ = trained_run
    with pytest.raises(MarvisError, match="lr=0.001"):
        train(replace(config, lr=5e-4, epochs=3, resume=True))
    with pytest.raises(MarvisError, match="does not exist"):
        train(tiny_train_config(synthetic_dataset, tmp_path / "fresh", resume=True))


def test_resume_after_the_dataset_changed_is_refused(tmp_path):
    dataset = write_dataset(tmp_path / "data", splits=("train", "val"), n_frames=2)
    config = tiny_train_config(dataset, tmp_path / "run", epochs=1)
    train(config)
    # Re-rendered with the same manifest but another scene.json (another camera exposure): refused too.
    scene_json = next(dataset.rglob("scene.json"))
    original = scene_json.read_text()
    scene_json.write_text(original + "\n")
    with pytest.raises(MarvisError, match="manifests or scene.json files differ"):
        train(replace(config, epochs=2, resume=True))
    scene_json.write_text(original)
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest["generator"]["command"] = "re-rendered"
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(MarvisError, match="datasets changed"):
        train(replace(config, epochs=2, resume=True))


def test_a_non_finite_loss_stops_training_naming_epoch_and_step_and_keeps_the_last_checkpoint(
    synthetic_dataset, tmp_path
):
    # lr * gamma^(epoch - 1): a sane first epoch, then a learning rate of 1e27 that blows the weights up.
    config = tiny_train_config(synthetic_dataset, tmp_path / "run", lr_gamma=1e30)
    with pytest.raises(MarvisError, match=r"at epoch 2, step \d+; the last good checkpoint .*last.pt"):
        train(config)
    last = read_checkpoint(tmp_path / "run" / "last.pt")
    assert last["epoch"] == 1
    assert all(torch.isfinite(v).all() for v in last["model"].values() if v.is_floating_point())


def test_a_config_without_data_or_with_bad_numbers_is_refused():
    with pytest.raises(MarvisError, match="--data"):
        TrainConfig()
    with pytest.raises(MarvisError, match="epochs"):
        TrainConfig(data=("x",), epochs=0)


def test_metrics_rows_are_finite_where_defined(trained_run):
    _, result = trained_run
    for row in result.history:
        assert math.isfinite(row["train_loss"]) and math.isfinite(row["val_loss"])


KILLABLE_RUN = """
import json, sys
import torch
from marvis.training.train import TrainConfig, train
torch.set_num_threads(1)
train(TrainConfig(**json.loads(sys.argv[1])))
"""


def _settings(config) -> str:
    return json.dumps({k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()})


def test_a_run_killed_mid_epoch_resumes_to_the_uninterrupted_result(tmp_path):
    """kill -9 while epoch 2 trains (its checkpoint not yet written), then --resume: the same weights as one run."""
    dataset = write_dataset(tmp_path / "data", splits=("train", "train", "val"), n_frames=12)
    train(tiny_train_config(dataset, tmp_path / "whole", epochs=2))  # fills the feature cache
    config = tiny_train_config(dataset, tmp_path / "killed", epochs=2)
    child = subprocess.Popen([sys.executable, "-c", KILLABLE_RUN, _settings(config)], stderr=subprocess.PIPE, text=True)
    try:
        line = child.stderr.readline()
        while line and not line.startswith("epoch 1/2:"):
            line = child.stderr.readline()
        assert line, "the run ended before its first epoch"
        (epoch_1,) = csv.DictReader((tmp_path / "killed" / "metrics.csv").open())
        time.sleep(0.3 * float(epoch_1["epoch_s"]))  # well inside epoch 2, which takes as long as epoch 1
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=60)
    assert child.returncode == -signal.SIGKILL
    assert len(list(csv.DictReader((tmp_path / "killed" / "metrics.csv").open()))) == 1  # epoch 2 never finished
    assert read_checkpoint(tmp_path / "killed" / "last.pt")["epoch"] == 1
    train(replace(config, resume=True))
    whole, resumed = (read_checkpoint(tmp_path / run / "last.pt")["model"] for run in ("whole", "killed"))
    for name in whole:
        assert torch.equal(whole[name], resumed[name]), name
    timing = {"step_s", "data_wait_share", "epoch_s"}
    rows = [
        [
            {k: v for k, v in row.items() if k not in timing}
            for row in csv.DictReader((tmp_path / run / "metrics.csv").open())
        ]
        for run in ("whole", "killed")
    ]
    assert len(rows[0]) == 2 and rows[0] == rows[1]
