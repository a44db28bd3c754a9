"""The `marvis` command line on the synthetic dataset: eval against sklearn, bench, one-line errors
(predict has its own tests in test_predict.py)."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
from sklearn.metrics import f1_score, jaccard_score, precision_score, recall_score

from marvis.cli import main
from marvis.data.manifest import read_manifest
from marvis.data.samples import MarvisSamples
from marvis.training.checkpoint import load_model
from tests.marvis.synthetic_dataset import write_dataset


def run_marvis(*args, timeout=120):
    return subprocess.run(
        [sys.executable, "-m", "marvis.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout
    )


def test_eval_reports_sklearn_metrics_overall_and_per_camera(trained_run, synthetic_dataset, tmp_path, capsys):
    config, result = trained_run
    report_path = tmp_path / "eval.json"
    # The val split of the synthetic dataset is one 'above' sequence, test one 'below': eval both together.
    assert (
        main(
            [
                "eval",
                "--checkpoint",
                str(result.last_checkpoint),
                "--data",
                str(synthetic_dataset),
                "--split",
                "train",
                "--json",
                str(report_path),
                "--cache-dir",
                config.cache_dir,
                "--workers",
                "0",
            ]
        )
        == 0
    )
    table = capsys.readouterr().out
    report = json.loads(report_path.read_text())
    # Independent truth: the network run on each sample here, scored by scikit-learn per group.
    model, settings, _ = load_model(result.last_checkpoint)
    samples = MarvisSamples([read_manifest(synthetic_dataset)], "train", settings, config.cache_dir)
    groups = {}
    with torch.no_grad():
        for index in range(len(samples)):
            sample = samples[index]
            predicted = (model(sample["input"][None]) > 0).numpy().ravel()
            target = sample["mask"].numpy().ravel() > 0.5
            for group in ("overall", samples.sequence_of(index).camera):
                groups.setdefault(group, []).append((predicted, target))
    for group, pairs in groups.items():
        predicted = np.concatenate([p for p, _ in pairs])
        target = np.concatenate([t for _, t in pairs])
        metrics = report["overall"] if group == "overall" else report["per_camera"][group]
        assert metrics["iou"] == pytest.approx(jaccard_score(target, predicted))
        assert metrics["f1"] == pytest.approx(f1_score(target, predicted))
        assert metrics["precision"] == pytest.approx(precision_score(target, predicted))
        assert metrics["recall"] == pytest.approx(recall_score(target, predicted))
    assert set(report["per_camera"]) == {"above", "below"} and set(report["per_scene"]) == {"synthetic"}
    assert f"{100 * report['overall']['iou']:.2f}" in table.splitlines()[2]


def test_eval_sheet_draws_each_sequences_middle_frame_truth_and_outcome(trained_run, synthetic_dataset, tmp_path):
    config, result = trained_run
    sheet = tmp_path / "sheet.png"
    argv = [
        "eval", "--checkpoint", result.last_checkpoint, "--data", synthetic_dataset, "--split", "train",
        "--cache-dir", config.cache_dir, "--workers", "0", "--sheet", sheet,
    ]  # fmt: skip
    assert main([str(a) for a in argv]) == 0
    image = cv2.imread(str(sheet))
    label, height, width = 18, 36, 64  # two train sequences of 64x36 frames, three tiles of width + 4 each
    assert image.shape == (2 * (label + height), 3 * (width + 4), 3)
    model, settings, _ = load_model(result.last_checkpoint)
    samples = MarvisSamples([read_manifest(synthetic_dataset)], "train", settings, config.cache_dir)
    middle = next(i for i, (_, sequence, t) in enumerate(samples.items) if sequence == 0 and t == 2)
    with torch.no_grad():
        predicted = (model(samples[middle]["input"][None]) > 0)[0, 0].numpy()
    truth = samples[middle]["mask"][0].numpy() > 0.5
    row = image[label : label + height]
    np.testing.assert_array_equal(row[:, width + 4 : 2 * width + 4, 0] > 127, truth)
    outcome = row[:, 2 * (width + 4) : 3 * width + 8]
    expected = np.zeros_like(outcome)
    expected[truth & predicted] = 255
    expected[~truth & predicted] = (0, 0, 255)
    expected[truth & ~predicted] = (255, 0, 0)
    np.testing.assert_array_equal(outcome, expected)


def test_bench_prints_parameters_and_fps_per_stage(trained_run, capsys):
    # Every runtime at once: tests/marvis/deploy/test_bench.py.
    _, result = trained_run
    argv = ["bench", "--checkpoint", str(result.last_checkpoint), "--resolution", "96x54", "--frames", "3"]
    assert main([*argv, "--no-compile", "--runtime", "torch"]) == 0
    printed = capsys.readouterr().out
    assert "1,492,074 parameters" in printed
    line = next(line for line in printed.splitlines() if line.startswith("torch eager"))
    for stage in ("flow", "LME", "network", "total"):
        assert stage in line
    assert float(line.split("FPS")[0].split("=")[-1]) > 0


def one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    return lines[0]


def test_bad_input_gets_one_line_and_exit_code_2(tmp_path, capsys, trained_run):
    _, result = trained_run
    unknown_version = write_dataset(tmp_path / "v9", splits=("train", "val"), n_frames=2, version=9)
    assert "version 9" in one_line_error(
        capsys, ["train", "--data", str(unknown_version), "--out", str(tmp_path / "r")]
    )
    no_val = write_dataset(tmp_path / "noval", splits=("train", "test"), n_frames=2)
    message = one_line_error(
        capsys,
        [
            "train",
            "--data",
            str(no_val),
            "--out",
            str(tmp_path / "r"),
            "--cache-dir",
            str(tmp_path / "c"),
            "--workers",
            "0",
        ],
    )
    assert "no val samples" in message
    broken_video = tmp_path / "broken.mp4"
    broken_video.write_bytes(b"\x00" * 1000)
    message = one_line_error(
        capsys,
        [
            "predict",
            "--checkpoint",
            str(result.last_checkpoint),
            "--input",
            str(broken_video),
            "--out",
            str(tmp_path / "p"),
        ],
    )
    assert "cannot read video" in message
    assert "resolution" in one_line_error(
        capsys, ["bench", "--checkpoint", str(result.last_checkpoint), "--resolution", "wide"]
    )
    assert "unknown training settings" in one_line_error(
        capsys, ["train", "--config", str(_toml(tmp_path, "lr_max = 1"))]
    )
    assert "train_share must be in (0, 1]" in one_line_error(
        capsys, ["train", "--data", str(no_val), "--train-share", "1.5"]
    )
    assert "not a marvis checkpoint" in one_line_error(
        capsys, ["eval", "--checkpoint", str(_state_dict(tmp_path)), "--data", str(no_val)]
    )


def test_usage_errors_are_one_line_with_exit_code_2():
    # As users meet it: `python -m marvis.cli`, a process of its own.
    completed = run_marvis("train", "--epochs", "many")
    assert completed.returncode == 2
    assert len(completed.stderr.strip().splitlines()) == 1 and "--epochs" in completed.stderr


def test_a_config_file_sets_training_and_the_command_line_wins(tmp_path, synthetic_dataset):
    from marvis.training.train import config_with_overrides, read_config_file

    config_file = _toml(tmp_path, f'data = ["{synthetic_dataset}"]\nepochs = 5\nbatch_size = 3\nresolution = [32, 18]')
    config = config_with_overrides(read_config_file(config_file), epochs=2)
    assert (config.epochs, config.batch_size, config.resolution, config.data) == (
        2,
        3,
        (32, 18),
        (str(synthetic_dataset),),
    )


def _toml(tmp_path, text):
    path = tmp_path / "train.toml"
    path.write_text(text)
    return path


def _state_dict(tmp_path):
    path = tmp_path / "weights.pt"
    torch.save({"w": torch.zeros(2)}, path)
    return path
