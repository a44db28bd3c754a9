"""`marvis results` end to end on a synthetic dataset: train, score in-domain and unseen-domain, report, resume."""

import json
import re
import subprocess
import sys

import cv2
import pytest

from marvis.errors import MarvisError
from marvis.evaluate import evaluate
from marvis.results import read_plan, slug, write_report
from tests.marvis.synthetic_dataset import write_dataset

PLAN = """
dataset = "{dataset}"
seen_scenes = ["harbor"]
unseen_scenes = ["pond"]
fps_resolution = "64x36"
fps_frames = 3

[train]
epochs = 1
batch_size = 2
workers = 0
threads = 1

[[run]]
name = "MARVIS"
group = "MARVIS"

[[run]]
name = "PSPNet gray"
group = "baseline"
model = "pspnet"
lme_windows = []
egc_weight = 0.0
"""


def marvis(*args, cwd):
    return subprocess.run([sys.executable, "-m", "marvis.cli", *args], cwd=cwd, capture_output=True, text=True)


@pytest.fixture
def plan_file(tmp_path):
    dataset = write_dataset(
        tmp_path / "data",
        splits=("train", "train", "val", "test", "train", "test"),
        scenes=("harbor", "harbor", "harbor", "harbor", "pond", "pond"),
    )
    path = tmp_path / "plan.toml"
    path.write_text(PLAN.format(dataset=dataset))
    return path


def test_results_train_score_and_report_every_run_and_a_rerun_skips_them(plan_file, tmp_path):
    out, doc = tmp_path / "runs", tmp_path / "docs" / "results.md"
    done = marvis("results", "--config", str(plan_file), "--out", str(out), "--doc", str(doc), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    results = json.loads((out / "results.json").read_text())
    assert [r["name"] for r in results] == ["MARVIS", "PSPNet gray"]
    for result in results:
        # In-domain: harbor's one test sequence (3 samples); unseen: both pond sequences, whatever their split.
        assert result["in_domain_samples"] == 3 and result["unseen_samples"] == 6
        assert set(result["unseen_per_scene"]) == {"pond"}
        assert result["cpu"]["fps"] > 0 and result["parameters"] > 0
        # The scores are those of the run's best checkpoint on the plan's scenes, as `marvis eval` gives them.
        best = out / slug(result["name"]) / "best.pt"
        in_domain = evaluate(best, [str(tmp_path / "data")], "test", cache_dir=str(tmp_path / "eval_cache"),
                             workers=0, scenes=("harbor",))
        unseen = evaluate(best, [str(tmp_path / "data")], "all", cache_dir=str(tmp_path / "eval_cache"), workers=0,
                          scenes=("pond",))
        assert result["in_domain"]["iou"] == pytest.approx(in_domain["overall"]["iou"], abs=1e-12, nan_ok=True)
        assert result["unseen"]["f1"] == pytest.approx(unseen["overall"]["f1"], abs=1e-12, nan_ok=True)
    assert results[0]["input"] == "gray + LME 7x7" and results[1]["input"] == "gray"
    text = doc.read_text()
    rows = [line for line in text.splitlines() if line.startswith(("| MARVIS |", "| PSPNet gray |"))]
    assert len(rows) == 4  # the main table, then the unseen-domain table by scene
    assert f"{100 * results[1]['unseen']['iou']:.2f}" in rows[1]
    assert f"{100 * results[1]['unseen_per_scene']['pond']['iou']:.2f}" in rows[3]
    assert cv2.imread(str(doc.parent / "images" / "results.png")) is not None

    # A rerun finds every result.json current and trains nothing.
    def stamps():
        return {name: (out / name / "result.json").stat().st_mtime_ns for name in ("marvis", "pspnet_gray")}

    before = stamps()
    again = marvis("results", "--config", str(plan_file), "--out", str(out), "--doc", str(doc), cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "epoch 1/1" not in again.stderr
    assert "| pond IoU |" in doc.read_text()
    assert stamps() == before
    # --retime measures the speed again and trains nothing.
    retimed = marvis(
        "results", "--config", str(plan_file), "--out", str(out), "--doc", str(doc), "--retime", cwd=tmp_path
    )
    assert retimed.returncode == 0 and "epoch 1/1" not in retimed.stderr, retimed.stderr
    after = json.loads((out / "results.json").read_text())
    assert [r["cpu"] for r in after] != [r["cpu"] for r in results]
    assert [r["unseen"] for r in after] == [r["unseen"] for r in results]


@pytest.mark.parametrize(
    "change, message",
    [
        ('seen_scenes = ["harbor"]', "unknown keys ['colour']"),
        ('name = "MARVIS"\ngroup = "MARVIS"', "sets ['out']"),
        ('unseen_scenes = ["pond"]', "must be non-empty and disjoint"),
        ('name = "PSPNet gray"', "distinct name"),
        ("lme_windows = []", "lme_windows must be odd"),
    ],
)
def test_a_bad_plan_is_refused_naming_what_is_wrong(plan_file, change, message):
    replacement = {
        'seen_scenes = ["harbor"]': 'seen_scenes = ["harbor"]\ncolour = "blue"',
        'name = "MARVIS"\ngroup = "MARVIS"': 'name = "MARVIS"\ngroup = "MARVIS"\nout = "elsewhere"',
        'unseen_scenes = ["pond"]': 'unseen_scenes = ["harbor"]',
        'name = "PSPNet gray"': 'name = "MARVIS"',
        "lme_windows = []": "lme_windows = [4]",
    }[change]
    plan_file.write_text(plan_file.read_text().replace(change, replacement))
    with pytest.raises(MarvisError, match=message.replace("[", r"\[").replace("]", r"\]")):
        read_plan(plan_file)
    done = marvis("results", "--config", str(plan_file), cwd=plan_file.parent)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def _result(name, seed, in_domain_iou, unseen_iou):
    scores = {"iou": in_domain_iou, "f1": in_domain_iou}
    return {"name": name, "group": "MARVIS", "input": "gray + LME 7x7", "egc_weight": 0.1, "parameters": 1.5e6,
            "cpu": {"fps": 10.0}, "in_domain": scores, "unseen": {"iou": unseen_iou, "f1": unseen_iou},
            "unseen_per_scene": {"pond": {"iou": unseen_iou}}, "best_epoch": 1, "epochs": 1, "train_seconds": 60.0,
            "in_domain_samples": 3, "unseen_samples": 6, "train_config": {"seed": seed, "out": name, "lr": 1e-3}}


def test_an_undefined_iou_is_reported_as_undefined_not_as_zero(plan_file, tmp_path):
    """Two seeds of one run, one with no virtual pixel predicted nor present on the unseen scenes."""
    results = [_result("seed 0", 0, 0.8, 0.5), _result("seed 1", 1, 0.7, None)]
    doc = tmp_path / "docs" / "results.md"
    write_report(read_plan(plan_file), "0" * 64, results, doc)
    text = doc.read_text()
    assert ("span 70.00 to 80.00 in-domain IoU, 50.00 to 50.00 unseen IoU (mean 50.00, undefined in 1 of 2 runs) "
            "and 10.00 to 10.00 FPS") in text, text
    assert "| seed 1 | MARVIS | gray + LME 7x7 | yes | 1.50M | 10.00 | 70.00 | 70.00 | n/a | n/a |" in text
    both_undefined = [_result("seed 0", 0, 0.8, None), _result("seed 1", 1, 0.7, None)]
    write_report(read_plan(plan_file), "0" * 64, both_undefined, doc)
    assert "an undefined unseen IoU in every run" in doc.read_text()
    assert not re.search(r"(?<![\d.])0\.00 to", doc.read_text())  # no IoU counted as 0
