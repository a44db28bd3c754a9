"""bench/rescore.py end to end: two real one-epoch seeds of a plan scored on held-out sequences beside a reference,
against `marvis eval`'s own figures for each checkpoint and the statistics of `marvis results`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from marvis.studies.results import bootstrap_interval
from tests.marvis.helpers import run_marvis
from tests.marvis.synthetic_dataset import write_dataset

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "rescore.py"
PLAN = """
dataset = "{dataset}"
seen_scenes = ["harbor"]
unseen_scenes = ["pond"]
out = "{out}"
seeds = [0, 1]

[train]
epochs = 1
batch_size = 2
workers = 0
threads = 1

[[run]]
name = "MARVIS"
"""


@pytest.mark.slow  # two trainings and three scorings in subprocesses, about 40 s: make test-all
def test_rescore_gives_each_seeds_eval_figure_their_interval_and_the_difference_from_the_reference(tmp_path):
    dataset = write_dataset(
        tmp_path / "data",
        splits=("train", "train", "val", "test", "train", "test", "train"),
        scenes=("harbor", "harbor", "harbor", "harbor", "pond", "pond", "pond"),
    )
    runs, cache = tmp_path / "runs", tmp_path / "cache"
    for seed in (0, 1):
        trained = run_marvis(
            "train", "--data", dataset, "--scenes", "harbor", "--epochs", "1", "--batch-size", "2", "--workers", "0",
            "--threads", "1", "--seed", str(seed), "--cache-dir", cache, "--out", runs / "marvis" / f"seed_{seed}",
        )  # fmt: skip
        assert trained.returncode == 0, trained.stderr
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.format(dataset=dataset, out=runs))
    out = tmp_path / "rescored.json"
    reference = runs / "marvis" / "seed_0" / "best.pt"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--plan", str(plan), "--data", str(dataset), "--scenes", "pond",
         "--reference", str(reference), "--cache-dir", str(cache), "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rescored = json.loads(out.read_text())
    (run,) = rescored["runs"]
    assert run["name"] == "MARVIS" and run["seeds"] == [0, 1]
    counts, ious = [], []
    for seed in (0, 1):
        report = tmp_path / f"eval_{seed}.json"
        evaluated = run_marvis(
            "eval", "--checkpoint", runs / "marvis" / f"seed_{seed}" / "best.pt", "--data", dataset, "--split", "all",
            "--scenes", "pond", "--cache-dir", cache, "--workers", "0", "--json", report,
        )  # fmt: skip
        assert evaluated.returncode == 0, evaluated.stderr
        scored = json.loads(report.read_text())
        ious.append(scored["overall"]["iou"])
        counts.append([[row[k] for k in ("true_positive", "false_positive", "false_negative", "true_negative")]
                       for row in scored["per_sequence"]])  # fmt: skip
    assert run["all"]["per_seed"] == pytest.approx(ious)
    assert run["all"]["mean"] == pytest.approx(np.mean(ious)) and run["all"]["sequences"] == 3
    assert run["all"]["interval"] == pytest.approx(bootstrap_interval(np.asarray(counts, dtype=np.float64)))
    assert rescored["reference"]["all"]["mean"] == pytest.approx(ious[0])  # the reference is seed 0's file
    assert rescored["reference"]["all"]["vs_reference"]["difference"] == 0.0
    versus = run["all"]["vs_reference"]
    assert versus["difference"] == pytest.approx(np.mean(ious) - ious[0])
    assert set(run) >= {"scene pond", "camera above", "camera below"}
    assert "| MARVIS |" in done.stdout and rescored["data"]["manifest_sha256"]
