"""Real training runs on the synthetic dataset: outputs, checkpoints, resume, NaN stop, refused settings."""

import csv
import hashlib
import json
import math
from dataclasses import replace

import cv2
import pytest
import torch

from marvis.checkpoint import read_checkpoint
from marvis.errors import MarvisError
from marvis.networks import MARVIS_ARCHITECTURE
from marvis.train import METRIC_COLUMNS, TrainConfig, train
from tests.marvis.conftest import tiny_train_config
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


def test_training_lowers_the_loss_and_the_model_beats_chance_on_val(trained_run):
    _, result = trained_run
    first, last = result.history[0], result.history[-1]
    assert last["train_loss"] < first["train_loss"]
    # Half of each synthetic frame is virtual: a model that learned something finds part of it.
    assert last["val_iou"] > 0.1


def test_a_resumed_run_matches_an_uninterrupted_one(synthetic_dataset, tmp_path):
    whole = train(tiny_train_config(synthetic_dataset, tmp_path / "whole", epochs=2))
    interrupted = tiny_train_config(synthetic_dataset, tmp_path / "parts", epochs=1)
    train(interrupted)
    # Workers differ on purpose: augmentation is seeded per (seed, epoch, sample), not per process.
    resumed = train(replace(interrupted, epochs=2, resume=True, workers=2))
    whole_state, resumed_state = whole.model.state_dict(), resumed.model.state_dict()
    for name in whole_state:
        assert torch.equal(whole_state[name], resumed_state[name]), name
    timing = {"step_s", "data_wait_share", "epoch_s"}
    for a, b in zip(whole.history, resumed.history, strict=True):
        same = {k: v for k, v in a.items() if k not in timing}
        assert {k: v for k, v in b.items() if k not in timing} == pytest.approx(same, rel=0, abs=0, nan_ok=True)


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
