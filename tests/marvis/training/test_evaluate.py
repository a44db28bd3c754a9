"""evaluate()'s per-sequence pixel counts, from which `marvis results` draws its bootstrap over test sequences."""

import json

import numpy as np
import torch

from marvis.data.manifest import read_manifest
from marvis.data.samples import MarvisSamples
from marvis.training.checkpoint import load_model
from marvis.training.evaluate import evaluate, report_json

COUNT_KEYS = ("true_positive", "false_positive", "false_negative", "true_negative")


def test_per_sequence_counts_are_each_sequences_own_and_sum_to_the_overall_counts(trained_run, synthetic_dataset):
    config, result = trained_run
    report = evaluate(result.last_checkpoint, [str(synthetic_dataset)], "train", cache_dir=config.cache_dir, workers=0)
    # Independent truth: the network run on each sample here, its confusion counted with numpy per sequence.
    model, settings, _ = load_model(result.last_checkpoint)
    samples = MarvisSamples([read_manifest(synthetic_dataset)], "train", settings, config.cache_dir)
    expected = {}
    with torch.no_grad():
        for index in range(len(samples)):
            sample = samples[index]
            predicted = (model(sample["input"][None]) > 0).numpy().ravel()
            target = sample["mask"].numpy().ravel() > 0.5
            sequence = samples.sequence_of(index)
            counts = expected.setdefault(
                sequence.id, {"camera": sequence.camera, "samples": 0, **dict.fromkeys(COUNT_KEYS, 0)}
            )
            counts["samples"] += 1
            for key, hits in zip(
                COUNT_KEYS,
                (predicted & target, predicted & ~target, ~predicted & target, ~predicted & ~target),
                strict=True,
            ):
                counts[key] += int(hits.sum())
    rows = report["per_sequence"]
    assert [row["id"] for row in rows] == sorted(expected) and len(rows) == 2
    for row in rows:
        truth = expected[row["id"]]
        assert {key: row[key] for key in truth} == truth
        assert row["scene"] == "synthetic"
        tp, fp, fn = row["true_positive"], row["false_positive"], row["false_negative"]
        assert row["iou"] == tp / (tp + fp + fn) and row["f1"] == 2 * tp / (2 * tp + fp + fn)
    assert {row["camera"] for row in rows} == {"above", "below"}
    total = {key: sum(row[key] for row in rows) for key in COUNT_KEYS}
    overall = report["overall"]
    assert sum(total.values()) == overall["pixels"] and sum(row["samples"] for row in rows) == report["samples"]
    assert total["true_positive"] + total["false_negative"] == overall["virtual_pixels"]
    tp, fp, fn = total["true_positive"], total["false_positive"], total["false_negative"]
    assert overall["iou"] == tp / (tp + fp + fn) and overall["f1"] == 2 * tp / (2 * tp + fp + fn)
    assert json.loads(report_json(report))["per_sequence"] == rows


def test_an_undefined_per_sequence_metric_is_null_in_the_json():
    report = {"per_sequence": [{"id": "a/seq_0000", "iou": float("nan"), "f1": 0.5}], "overall": {"iou": np.nan}}
    assert json.loads(report_json(report)) == {
        "per_sequence": [{"id": "a/seq_0000", "iou": None, "f1": 0.5}],
        "overall": {"iou": None},
    }
