"""The training recipe's options on real runs: the cosine schedule and the EMA of the weights, checked against
the schedule's formula, against the average computed by hand from plain runs' weights, and the recounted BatchNorm
statistics against the batch's own."""

import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from marvis.data.manifest import read_manifest
from marvis.data.samples import Augmentation, MarvisSamples
from marvis.errors import MarvisError
from marvis.nn.model import DOWNSAMPLING
from marvis.training.checkpoint import load_model, read_checkpoint
from marvis.training.evaluate import evaluate
from marvis.training.train import TrainConfig, train
from tests.marvis.helpers import tiny_train_config

# The synthetic dataset's train split holds 6 samples (two sequences of 4 frames): a batch of 6 is one step per
# epoch, so a run's weights after each step are the checkpoints of plain runs of 1, 2, ... epochs.
ONE_STEP = 6


def test_the_cosine_schedule_anneals_from_lr_to_zero_over_every_step_of_the_run(synthetic_dataset, tmp_path):
    result = train(tiny_train_config(synthetic_dataset, tmp_path / "run", epochs=2, lr_schedule="cosine"))
    steps = 3  # 6 samples in batches of 2, per epoch
    # Epoch 2 starts after `steps` of 2 * steps: lr * (1 + cos(pi / 2)) / 2.
    assert [row["lr"] for row in result.history] == pytest.approx([1e-3, 1e-3 * (1 + math.cos(math.pi / 2)) / 2])
    scheduler = read_checkpoint(result.last_checkpoint)["scheduler"]
    assert scheduler["last_epoch"] == 2 * steps and scheduler["_last_lr"][0] == pytest.approx(0.0, abs=1e-18)


def test_a_cosine_run_resumed_with_other_epochs_is_refused(synthetic_dataset, tmp_path):
    config = tiny_train_config(synthetic_dataset, tmp_path / "run", epochs=1, lr_schedule="cosine")
    train(config)
    with pytest.raises(MarvisError, match="cosine schedule over 1 epochs; resume with --epochs 1"):
        train(replace(config, epochs=2, resume=True))


def test_the_ema_is_the_hand_computed_average_of_the_raw_weights_with_batchnorm_recounted_for_it(
    synthetic_dataset, tmp_path
):
    decay = 0.75
    plain = [
        read_checkpoint(train(tiny_train_config(
            synthetic_dataset, tmp_path / f"plain_{epochs}", epochs=epochs, batch_size=ONE_STEP)).last_checkpoint)
        for epochs in (1, 2, 3)
    ]  # fmt: skip
    config = tiny_train_config(synthetic_dataset, tmp_path / "ema", epochs=3, batch_size=ONE_STEP, ema_decay=decay)
    averaged = train(config)
    saved = read_checkpoint(averaged.last_checkpoint)
    assert saved["ema_updates"] == 3
    # The raw weights follow the plain run's path bit for bit: averaging takes nothing from training.
    for name, value in plain[2]["model"].items():
        assert torch.equal(saved["training_model"][name], value), name
    # torch's EMA copies the first step's weights, then ema = decay * ema + (1 - decay) * w after each step.
    w1, w2, w3 = (checkpoint["model"] for checkpoint in plain)
    network, _, _ = load_model(averaged.last_checkpoint)
    for name, _ in network.named_parameters():
        expected = decay * (decay * w1[name] + (1 - decay) * w2[name]) + (1 - decay) * w3[name]
        torch.testing.assert_close(saved["model"][name], expected, rtol=1e-5, atol=1e-6, msg=name)
    # BatchNorm statistics are counted for the averaged weights over the last epoch's train samples (one batch of
    # all six, padded as the network pads): the stem's are the batch mean and unbiased variance of its convolution's
    # output.
    samples = MarvisSamples([read_manifest(synthetic_dataset)], "train", config.features(), Path(config.cache_dir),
                            Augmentation(), config.seed)  # fmt: skip
    samples.epoch = 3
    batch = torch.stack([samples[i]["input"] for i in range(len(samples))])
    height, width = batch.shape[-2:]  # padded as the network pads its input
    batch = F.pad(batch, (0, -width % DOWNSAMPLING, 0, -height % DOWNSAMPLING), mode="replicate")
    with torch.no_grad():
        stem = network.stage1[0](batch)
    torch.testing.assert_close(saved["model"]["stage1.1.running_mean"], stem.mean(dim=(0, 2, 3)))
    torch.testing.assert_close(saved["model"]["stage1.1.running_var"], stem.var(dim=(0, 2, 3), unbiased=True))
    # What is validated is the average: its val IoU is what `marvis eval` gives the saved weights.
    report = evaluate(averaged.last_checkpoint, [str(synthetic_dataset)], "val",
                      cache_dir=str(tmp_path / "eval_cache"), workers=0)  # fmt: skip
    assert averaged.history[-1]["val_iou"] == pytest.approx(report["overall"]["iou"], abs=1e-12, nan_ok=True)


def test_an_ema_run_resumed_matches_an_uninterrupted_one(synthetic_dataset, tmp_path):
    whole = read_checkpoint(train(tiny_train_config(synthetic_dataset, tmp_path / "whole", epochs=2,
                                                    ema_decay=0.9)).last_checkpoint)  # fmt: skip
    first = tiny_train_config(synthetic_dataset, tmp_path / "parts", epochs=1, ema_decay=0.9)
    train(first)
    resumed = read_checkpoint(train(replace(first, epochs=2, resume=True)).last_checkpoint)
    assert resumed["ema_updates"] == whole["ema_updates"] == 6
    for key in ("model", "training_model"):
        for name, value in whole[key].items():
            assert torch.equal(resumed[key][name], value), (key, name)


@pytest.mark.parametrize(
    "change, message",
    [({"lr_schedule": "step"}, "lr_schedule 'step': allowed are exponential, cosine"),
     ({"ema_decay": 1.0}, r"ema_decay must be in \[0, 1\)"), ({"ema_decay": -0.1}, "ema_decay"),
     ({"train_share": 0.0}, r"train_share must be in \(0, 1\]"), ({"train_share": 1.5}, "train_share")],
)  # fmt: skip
def test_unknown_schedules_decays_and_shares_outside_their_ranges_are_refused(change, message):
    with pytest.raises(MarvisError, match=message):
        TrainConfig(data=("x",), **change)
