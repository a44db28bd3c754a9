"""Leave-one-look-out validation in `marvis results`, and the rank correlation of each selection signal with the
unseen looks' IoU: the folds on a synthetic dataset against `marvis eval`, the statistics on hand-made figures."""

import json

import numpy as np
import pytest
from scipy.stats import spearmanr

from marvis.errors import MarvisError
from marvis.nn.metrics import PixelCounts
from marvis.studies.results import held_out_looks, read_plan
from marvis.studies.selection import (
    SELECTION_RESAMPLES,
    SELECTION_SEED,
    SIGNALS,
    fold_config,
    selection,
    selection_section,
    spearman,
    spearman_interval,
)
from marvis.training.checkpoint import read_checkpoint
from marvis.training.evaluate import evaluate
from marvis.training.train import TrainConfig
from tests.marvis.helpers import run_marvis
from tests.marvis.synthetic_dataset import write_dataset

PLAN = """
dataset = "{dataset}"
out = "{out}"
seen_scenes = ["harbor", "reef"]
unseen_scenes = ["pond"]
fps_resolution = "64x36"
fps_frames = 3
leave_one_look_out = true

[train]
epochs = 1
batch_size = 2
workers = 0
threads = 1

[[run]]
name = "MARVIS"
"""
SPLITS = ("train", "val", "test", "train", "val", "test", "test", "train")
SCENES = ("harbor", "harbor", "harbor", "reef", "reef", "reef", "pond", "pond")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("selection")
    dataset = write_dataset(root / "data", splits=SPLITS, scenes=SCENES)
    plan = root / "studies" / "lolo" / "plan.toml"
    plan.parent.mkdir(parents=True)
    plan.write_text(PLAN.format(dataset=dataset, out=root / "runs"))
    done = run_marvis("results", "--config", plan, cwd=root)
    assert done.returncode == 0, done.stderr
    return root, dataset, plan, root / "runs" / "marvis" / "seed_0"


def test_each_fold_trains_without_its_look_and_is_scored_on_that_looks_train_and_val_sequences(study):
    root, dataset, _, run_dir = study
    result = json.loads((run_dir / "result.json").read_text())
    folds = result["leave_one_look_out"]["folds"]
    assert list(folds) == ["harbor", "reef"]
    for look, other in (("harbor", "reef"), ("reef", "harbor")):
        best = run_dir / f"without_{look}" / "best.pt"
        assert list(read_checkpoint(best)["train_config"]["scenes"]) == [other]  # trained and validated without it
        # Its score is `marvis eval`'s on the held-out look's train and val sequences, counts summed.
        reports = [
            evaluate(best, [str(dataset)], split, cache_dir=str(root / "eval_cache"), workers=0, scenes=(look,))
            for split in ("train", "val")
        ]
        rows = [row for report in reports for row in report["per_sequence"]]
        assert sorted(row["id"] for row in folds[look]["per_sequence"]) == sorted(row["id"] for row in rows)
        assert all(f"{look}/" in row["id"] for row in rows) and len(rows) == 2  # never its test sequence
        counts = sum((PixelCounts(*(row[k] for k in ("true_positive", "false_positive", "false_negative",
                                                       "true_negative"))) for row in rows), PixelCounts())  # fmt: skip
        assert folds[look]["iou"] == pytest.approx(counts.iou(), abs=1e-12, nan_ok=True)
    ious = [folds[look]["iou"] for look in ("harbor", "reef")]
    assert result["leave_one_look_out"]["iou"] == pytest.approx(np.mean(ious), abs=1e-12)
    # The last epoch's val IoU is the last row of the run's own history.
    assert result["last_val_iou"] == pytest.approx(read_checkpoint(run_dir / "last.pt")["history"][-1]["val_iou"])


def test_the_report_and_results_json_give_the_new_domain_iou_and_what_each_signal_picks(study):
    _, _, plan, run_dir = study
    record = json.loads((plan.parent / "results.json").read_text())
    (summary,) = record["runs"]
    result = json.loads((run_dir / "result.json").read_text())
    assert summary["leave_one_look_out"]["per_seed"] == [result["leave_one_look_out"]["iou"]]
    assert set(record["selection"]["signals"]) == set(SIGNALS)
    assert record["selection"]["signals"]["leave-one-look-out"]["picks"]["name"] == "MARVIS"
    text = (plan.parent / "README.md").read_text()
    assert "Leave-one-look-out validation" in text and "| MARVIS | " in text and "without reef" in text
    assert "## Model selection" in text


def test_a_rerun_trains_no_fold_again(study):
    root, _, plan, run_dir = study
    stamps = {path: path.stat().st_mtime_ns for path in run_dir.glob("without_*/best.pt")}
    assert len(stamps) == 2
    again = run_marvis("results", "--config", plan, cwd=root)
    assert again.returncode == 0, again.stderr
    assert "epoch 1/1" not in again.stderr
    assert {path: path.stat().st_mtime_ns for path in stamps} == stamps


def test_looks_are_each_seen_scene_or_families_that_share_them_out(tmp_path):
    seen = ("harbor", "harbor_jerlov", "reef")
    assert held_out_looks(tmp_path, True, seen) == (("harbor",), ("harbor_jerlov",), ("reef",))
    families = [["harbor", "harbor_jerlov"], ["reef"]]
    assert held_out_looks(tmp_path, families, seen) == (("harbor", "harbor_jerlov"), ("reef",))
    assert held_out_looks(tmp_path, False, seen) == ()
    for bad in ([["harbor"], ["reef"]], [["harbor", "harbor_jerlov", "reef"]], [["harbor", "harbor"], ["reef"]], 3):
        with pytest.raises(MarvisError, match="leave_one_look_out must"):
            held_out_looks(tmp_path, bad, seen)
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace('["harbor", "reef"]', '["harbor"]').format(dataset="d", out="o"))
    with pytest.raises(MarvisError, match="into two or more looks"):
        read_plan(plan)


def test_a_family_is_held_out_whole(tmp_path):
    config = TrainConfig(data=("d",), scenes=("harbor", "harbor_jerlov", "reef"), out=str(tmp_path / "run"))
    fold = fold_config(config, ("harbor", "harbor_jerlov"))
    assert fold.scenes == ("reef",) and fold.out == str(tmp_path / "run" / "without_harbor+harbor_jerlov")


def test_spearman_is_the_correlation_of_ranks():
    rng = np.random.default_rng(0)
    signal, target = rng.random(9), rng.random(9)
    ranks = [np.argsort(np.argsort(values)) for values in (signal, target)]
    assert spearman(signal, target) == pytest.approx(np.corrcoef(*ranks)[0, 1], abs=1e-12)
    assert spearman(signal, 3 * signal + 1) == pytest.approx(1.0)
    assert spearman(signal, -signal) == pytest.approx(-1.0)
    assert spearman(signal, np.ones(9)) is None  # a constant target ranks nothing
    low, high = spearman_interval(signal, target)
    assert low <= spearman(signal, target) <= high
    # The interval is scipy's rho of each resampled set of candidates, ties included, between its percentiles.
    tied = np.round(target, 1)
    draws = np.random.default_rng(SELECTION_SEED).integers(0, 9, size=(SELECTION_RESAMPLES, 9))
    rhos = [spearmanr(signal[d], tied[d]).statistic for d in draws if np.ptp(signal[d]) and np.ptp(tied[d])]
    np.testing.assert_allclose(spearman_interval(signal, tied), np.percentile(rhos, [2.5, 97.5]), atol=1e-12)


def _candidate(name, seed, unseen, val, last, lolo):
    return {"name": name, "seed": seed, "unseen": {"iou": unseen}, "val_iou": val, "last_val_iou": last,
            "leave_one_look_out": {"iou": lolo}}  # fmt: skip


def test_each_signal_picks_its_highest_candidate_and_says_where_that_one_ranks_by_unseen_iou():
    summaries = [
        {"per_seed": [_candidate("A", 0, 0.50, 0.90, 0.80, 0.40), _candidate("A", 1, 0.70, 0.60, 0.85, 0.60)]},
        {"per_seed": [_candidate("B", 0, 0.60, 0.70, 0.90, 0.50), _candidate("B", 1, 0.40, 0.80, 0.70, 0.30)]},
    ]
    chosen = selection(summaries)
    assert chosen["best"] == {"name": "A", "seed": 1, "iou": 0.70, "rank": 1}
    signals = chosen["signals"]
    assert signals["in-look val"]["picks"] == {"name": "A", "seed": 0, "iou": 0.50, "rank": 3}
    assert signals["in-look val, last epoch"]["picks"] == {"name": "B", "seed": 0, "iou": 0.60, "rank": 2}
    assert signals["leave-one-look-out"]["picks"] == {"name": "A", "seed": 1, "iou": 0.70, "rank": 1}
    assert signals["leave-one-look-out"]["spearman"] == pytest.approx(1.0)  # the same order as the unseen IoU
    assert signals["in-look val"]["spearman"] == pytest.approx(-0.8)  # ranks (4,1,2,3) against (2,4,3,1)
    text = selection_section(chosen)
    assert "| leave-one-look-out | 4 | +1.00 |" in text and "| A seed 1 | 70.00 | 1 of 4 |" in text
