"""`marvis results` end to end on a synthetic dataset: train every run per seed, score in-domain and unseen-domain,
write the study's report, figure and results.json (mean and std over seeds, bootstrap intervals over test sequences,
what made them), resume, share a runs directory; the statistics on hand-made counts."""

import hashlib
import json
import os
import re
import subprocess
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
from scipy.stats import bootstrap
from torchvision.models.optical_flow import raft_small

from marvis.cli import main
from marvis.errors import MarvisError
from marvis.nn.metrics import PixelCounts
from marvis.studies.results import (
    COUNT_KEYS,
    DatasetRecord,
    bootstrap_interval,
    git_commit,
    made_by,
    paired_difference,
    read_plan,
    slug,
    summarize,
    write_report,
)
from marvis.training.checkpoint import read_checkpoint
from marvis.training.evaluate import evaluate, finite
from tests.marvis.helpers import run_marvis
from tests.marvis.synthetic_dataset import write_dataset

REPOSITORY = Path(__file__).parents[3]
PLAN = """
dataset = "{dataset}"
seen_scenes = ["harbor"]
unseen_scenes = ["pond"]
fps_resolution = "64x36"
fps_frames = 3
seeds = [0, 1]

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
SPLITS = ("train", "train", "val", "test", "test", "train", "test")
SCENES = ("harbor", "harbor", "harbor", "harbor", "harbor", "pond", "pond")


def with_keys(plan_text: str, lines: str) -> str:
    """The plan with top-level keys added (before its first table)."""
    return plan_text.replace("seeds = [0, 1]", f"seeds = [0, 1]\n{lines}")


@pytest.fixture
def plan_file(tmp_path):
    dataset = write_dataset(tmp_path / "data", splits=SPLITS, scenes=SCENES)
    path = tmp_path / "plan.toml"
    path.write_text(PLAN.format(dataset=dataset))
    return path


def _head() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPOSITORY, capture_output=True, text=True).stdout.strip()


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """One study trained for this module's end-to-end tests, as `make study` runs one: studies/synthetic/plan.toml
    names its runs directory, and `marvis results --config PLAN` (no other option) writes the study's files."""
    root = tmp_path_factory.mktemp("study")
    dataset = write_dataset(root / "data", splits=SPLITS, scenes=SCENES)
    plan = root / "studies" / "synthetic" / "plan.toml"
    plan.parent.mkdir(parents=True)
    out = root / "runs" / "synthetic"
    plan.write_text(
        with_keys(PLAN.format(dataset=dataset), f'out = "{out}"\ndataset_config = "configs/dataset/x.toml"')
    )
    heads, started = [_head()], datetime.now(UTC).replace(microsecond=0)
    done = run_marvis("results", "--config", str(plan), cwd=root)
    heads, finished = [*heads, _head()], datetime.now(UTC)  # another commit may land while it runs
    assert done.returncode == 0, done.stderr
    assert "epoch 1/1" in done.stderr  # training shows progress, so the reruns' lack of it means none trained
    return SimpleNamespace(
        root=root, dataset=dataset, plan=plan, out=out, done=done, started=started, finished=finished, heads=heads,
        readme=plan.parent / "README.md", figure=plan.parent / "iou.png", results=plan.parent / "results.json",
    )  # fmt: skip


def _row_of(text: str, name: str, table: int = 0) -> str:
    """The row of run `name` in the doc's table number `table` (0 = the main table)."""
    return [line for line in text.splitlines() if line.startswith(f"| {name} |")][table]


def _cells(text: str, name: str) -> dict[str, str]:
    """The main table's row of run `name`, as {column header: cell}."""
    header = next(line for line in text.splitlines() if line.startswith("| Model | Group |"))
    return dict(zip(header.strip("| ").split(" | "), _row_of(text, name).strip("| ").split(" | "), strict=True))


TITLES = {("in_domain", "iou"): "In-domain IoU", ("in_domain", "f1"): "In-domain F1", ("unseen", "iou"): "Unseen IoU",
          ("unseen", "f1"): "Unseen F1"}  # fmt: skip


def _printed(figures: dict) -> str:
    """'mean ± std [low, high]' in percent, formatted here from results.json's values."""
    low, high = figures["interval"]
    return f"{100 * figures['mean']:.2f} ± {100 * figures['std']:.2f} [{100 * low:.2f}, {100 * high:.2f}]"


def test_a_study_trains_every_run_per_seed_and_writes_its_report_figure_and_results_json(study):
    assert study.done.stdout.strip() == (
        f"wrote {study.readme} (2 runs), {study.figure} and {study.results}"
    )  # the plan's folder, by default
    record = json.loads(study.results.read_text())
    text = study.readme.read_text()
    assert cv2.imread(str(study.figure)) is not None and "![In-domain and unseen-domain IoU" in text
    assert "(iou.png)" in text
    # harbor's train and val sequences of four frames: (t-1, t) pairs, as the manifest holds them.
    assert record["dataset"]["split_sizes"] == {"train": [6, 2], "val": [3, 1]}
    assert (
        "trains on the train split (6 frames in 2 sequences) of\n  **harbor** and is validated on their val "
        "split (3 frames in 1 sequence);" in text
    )
    runs = record["runs"]
    assert [r["name"] for r in runs] == ["MARVIS", "PSPNet gray"]
    for summary in runs:
        assert summary["seeds"] == [0, 1]
        # One directory and result.json per seed under the plan's `out`, each trained with its seed.
        per_seed = [
            json.loads((study.out / slug(summary["name"]) / f"seed_{seed}" / "result.json").read_text())
            for seed in (0, 1)
        ]
        assert summary["per_seed"] == per_seed
        assert [r["seed"] for r in per_seed] == [r["train_config"]["seed"] for r in per_seed] == [0, 1]
        for result in per_seed:
            # In-domain: harbor's two test sequences (6 samples); unseen: both pond sequences, whatever their split.
            assert result["in_domain_samples"] == 6 and result["unseen_samples"] == 6
            assert [row["id"] for row in result["in_domain_per_sequence"]] == ["harbor/seq_0003", "harbor/seq_0004"]
            assert set(result["unseen_per_scene"]) == {"pond"}
            assert set(result["unseen_per_camera"]) == {"above", "below"}
            assert result["cpu"]["fps"] > 0 and result["parameters"] > 0
        # The seed's scores are those of its best checkpoint on the plan's scenes, as `marvis eval` gives them.
        best = study.out / slug(summary["name"]) / "seed_1" / "best.pt"
        unseen = evaluate(
            best, [str(study.dataset)], "all", cache_dir=str(study.root / "eval_cache"), workers=0, scenes=("pond",)
        )
        assert per_seed[1]["unseen"]["iou"] == pytest.approx(unseen["overall"]["iou"], abs=1e-12, nan_ok=True)
        assert per_seed[1]["unseen_per_sequence"] == finite(unseen["per_sequence"])
        cells = _cells(text, summary["name"])
        for part, metric in (("in_domain", "iou"), ("in_domain", "f1"), ("unseen", "iou"), ("unseen", "f1")):
            figures = summary[part][metric]
            # results.json's per-seed figures are the seeds' result.json values; its mean and std are numpy's over
            # them (n - 1); its interval is the bootstrap of the seeds' per-sequence pixel counts.
            values = [r[part][metric] for r in per_seed]
            assert figures["per_seed"] == values
            assert figures["mean"] == pytest.approx(np.mean(values), abs=1e-15)
            assert figures["std"] == pytest.approx(np.std(values, ddof=1), abs=1e-15)
            counts = np.array([[[row[k] for k in COUNT_KEYS] for row in r[f"{part}_per_sequence"]] for r in per_seed])
            assert figures["interval"] == bootstrap_interval(counts.astype(np.float64), metric)
            # The report prints exactly results.json's figures.
            assert cells[TITLES[part, metric]] == _printed(figures), (part, metric, cells)
        assert cells["Val IoU"] == f"{100 * summary['val_iou']['mean']:.2f} ± {100 * summary['val_iou']['std']:.2f}"
        assert cells["Seeds"] == "2" and cells["Group"] == summary["group"]
        seed_row = _row_of(text, summary["name"], 1)
        for result in per_seed:
            assert f"{100 * result['in_domain']['iou']:.2f} / {100 * result['unseen']['iou']:.2f} (" in seed_row
        scene_values = [100 * r["unseen_per_scene"]["pond"]["iou"] for r in per_seed]
        scene_figure = f"| {np.mean(scene_values):.2f} ± {np.std(scene_values, ddof=1):.2f} ["  # then its interval
        assert scene_figure in _row_of(text, summary["name"], 2)
    # The reference (the first run) compared with itself is exactly 0 with a [0, 0] interval.
    assert runs[0]["unseen"]["iou"]["vs_reference"] == {
        "reference": "MARVIS",
        "difference": 0.0,
        "interval": [0.0, 0.0],
        "significant": False,
    }
    assert "| reference | reference |" in _row_of(text, "MARVIS")
    assert "| Model | seed 0 | seed 1 |" in text and "| pond (" in text and "| Unseen below IoU |" in text


def test_a_studys_results_json_records_the_command_commit_machine_date_and_dataset_that_made_it(study):
    record = json.loads(study.results.read_text())
    text = study.readme.read_text()
    # What made the figures: the command, the code's commit, the machine, the date, the dataset.
    assert record["command"] == f"marvis results --config {study.plan}" and record["plan"] == str(study.plan)
    head = record["commit"].split(" ")[0]
    assert head in study.heads
    assert record["machine"]["cores"] == os.cpu_count() and record["machine"]["gpu"] is None
    assert study.started <= datetime.strptime(record["date"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC)
    assert datetime.strptime(record["date"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=UTC) <= study.finished
    assert f"Written by `{record['command']}` on {record['date'][:10]}, code at commit `{head[:12]}`" in text
    assert f"- **Machine**: {record['machine']['cpu']}, {os.cpu_count()} cores, no GPU;" in text
    manifest_bytes = (study.dataset / "manifest.json").read_bytes()
    assert record["dataset"]["manifest_sha256"] == hashlib.sha256(manifest_bytes).hexdigest()
    assert record["dataset"]["config"] == "configs/dataset/x.toml"


def test_marvis_compare_reads_a_studys_results_json(study, capsys):
    assert main(["compare", str(study.results), "--baseline", str(study.results), "--run", "PSPNet gray"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| in-domain | all |")]
    seeds = json.loads(study.results.read_text())["runs"][1]["per_seed"]
    pooled = np.mean([result["in_domain"]["iou"] for result in seeds])  # each seed's micro IoU over both sequences
    # Two test sequences: the difference, 0 against itself, without an interval (compare's MIN_SEQUENCES).
    expected = (
        f"| in-domain | all | 2 | {100 * pooled:.2f} | {100 * pooled:.2f} | +0.00 (too few sequences for an interval) |"
    )
    assert rows == [expected]


def test_another_plan_shares_the_runs_and_adds_other_scorings_without_training_matching_marvis_eval(study):
    """A second study with the first one's `out` (as several studies share one runs directory): its runs are the
    first's, finished, and only its other scorings are computed."""
    plan = study.root / "studies" / "scored" / "plan.toml"
    plan.parent.mkdir(parents=True, exist_ok=True)
    extra = 'score_last = true\nscale_resolutions = ["128x72", "64x36"]'
    plan.write_text(with_keys(PLAN.format(dataset=study.dataset), f'out = "{study.out}"\n{extra}'))
    done = run_marvis("results", "--config", str(plan), cwd=study.root)
    assert done.returncode == 0, done.stderr
    assert "epoch 1/1" not in done.stderr  # nothing retrained
    results = {r["name"]: r for r in json.loads((plan.parent / "results.json").read_text())["runs"]}
    # 64x36 is the runs' own resolution (the main figures); the LME is scaled only for the model that has one.
    assert list(results["MARVIS"]["other"]) == ["last epoch", "128x72", "128x72, LME scaled"]
    assert list(results["PSPNet gray"]["other"]) == ["last epoch", "128x72"]
    seed_1 = study.out / "marvis" / "seed_1"
    scored = json.loads((seed_1 / "result.json").read_text())["other"]["128x72, LME scaled"]
    direct = evaluate(
        seed_1 / "best.pt",
        [str(study.dataset)],
        "all",
        cache_dir=str(study.root / "eval_cache"),
        workers=0,
        scenes=("pond",),
        resolution=(128, 72),
        scale_lme_windows=True,
    )
    assert scored["lme_windows"] == direct["lme_windows"] == [15] and scored["resolution"] == [128, 72]
    assert scored["unseen"]["iou"] == pytest.approx(direct["overall"]["iou"], abs=1e-12, nan_ok=True)
    assert scored["unseen_per_sequence"] == finite(direct["per_sequence"])
    last = results["MARVIS"]["other"]["last epoch"]
    assert last["epoch"] == [1, 1]  # one epoch: the last is the best, and the paired difference is exactly 0
    assert last["unseen"]["vs_main"]["difference"] == pytest.approx(0.0, abs=1e-12)
    text = (plan.parent / "README.md").read_text()
    assert "Other scorings of the same trainings" in text
    assert "| MARVIS | 128x72, LME scaled | 128x72 | 15x15 | 1/1 |" in text
    assert "| PSPNet gray | 128x72 | 128x72 | none | 1/1 |" in text


def _body(text: str) -> str:
    """A report without its first paragraph (command, date, commit), other scorings and model selection (which
    another plan's scorings of the same runs add to): its data and figures."""
    body = text[text.index("- **Data**") :]
    return re.sub(r"\n(Other scorings|## Model selection).*?(?=\nThis is a small-scale)", "", body, flags=re.S)


def test_a_rerun_trains_nothing_retime_measures_again_and_another_build_is_refused(study, capsys):
    def results(*extra):
        return run_marvis("results", "--config", str(study.plan), *extra, cwd=study.root)

    def stamps():
        return {path: path.stat().st_mtime_ns for path in study.out.glob("*/seed_*/result.json")}

    # A rerun finds every result.json current and trains nothing.
    before, text, figures = stamps(), study.readme.read_text(), json.loads(study.results.read_text())["runs"]
    assert len(before) == 4
    again = results()
    assert again.returncode == 0, again.stderr
    assert "epoch 1/1" not in again.stderr
    assert _body(study.readme.read_text()) == _body(text)
    assert stamps() == before
    # --retime measures the speed again and trains nothing; results.json records the option.
    retimed = results("--retime")
    assert retimed.returncode == 0 and "epoch 1/1" not in retimed.stderr, retimed.stderr
    after = json.loads(study.results.read_text())
    assert after["command"] == f"marvis results --config {study.plan} --retime"
    assert [r["cpu_fps"] for r in after["runs"]] != [r["cpu_fps"] for r in figures]
    assert [r["unseen"] for r in after["runs"]] == [r["unseen"] for r in figures]
    # A rebuilt dataset (another manifest) is not reported with the old build's runs, nor are older result.json
    # files without the manifest's hash (best.pt names it).
    manifest = study.dataset / "manifest.json"
    manifest_bytes = manifest.read_bytes()
    first = study.out / "marvis" / "seed_0" / "result.json"  # the plan's first job
    first_text = first.read_text()
    scene_json = next(study.dataset.rglob("scene.json"))
    scene_text = scene_json.read_text()
    try:
        manifest.write_text(json.dumps(json.loads(manifest_bytes), indent=1))
        older = json.loads(first_text)
        assert older.pop("dataset_manifest_sha256") == [hashlib.sha256(manifest_bytes).hexdigest()]
        assert older.pop("dataset_build_sha256") == read_checkpoint(first.parent / "best.pt")["dataset_build_sha256"]
        first.write_text(json.dumps(older))
        capsys.readouterr()
        assert main(["results", "--config", str(study.plan)]) == 2
        refused = capsys.readouterr().err
        assert refused.strip().splitlines()[-1] == (
            f"marvis: error: {study.out / 'marvis' / 'seed_0'} was trained on another build of {study.dataset} (its "
            "manifest differs); give this plan another `out` (or --out), or move the old runs away to retrain them"
        )
        assert "epoch 1/1" not in refused and "Traceback" not in refused
        # The same manifest over other renders (the camera's settings changed, which scene.json records): refused.
        manifest.write_bytes(manifest_bytes)
        scene_json.write_text(scene_text + " ")
        assert main(["results", "--config", str(study.plan)]) == 2
        refused = capsys.readouterr().err
        assert "(its scene.json files differ)" in refused.strip().splitlines()[-1] and "epoch 1/1" not in refused
    finally:  # the module's other tests read this study as it was
        manifest.write_bytes(manifest_bytes)
        first.write_text(first_text)
        scene_json.write_text(scene_text)


@pytest.mark.parametrize(
    "change, replacement, message",
    [
        ('seen_scenes = ["harbor"]', 'seen_scenes = ["harbor"]\ncolour = "blue"', "unknown keys ['colour']"),
        ('name = "MARVIS"\ngroup = "MARVIS"', 'name = "MARVIS"\ngroup = "MARVIS"\nout = "elsewhere"', "sets ['out']"),
        ('unseen_scenes = ["pond"]', 'unseen_scenes = ["harbor"]', "must be non-empty and disjoint"),
        ('name = "PSPNet gray"', 'name = "MARVIS"', "distinct name"),
        ("lme_windows = []", "lme_windows = [4]", "lme_windows must be odd"),
        ('name = "PSPNet gray"', 'name = "PSPNet gray"\nseed = 3', "'PSPNet gray' sets seed and the plan sets seeds"),
        ("threads = 1", "threads = 1\nseed = 3", "[train] sets seed and the plan sets seeds"),
        ("seeds = [0, 1]", "seeds = [0, 0]", "seeds must be a non-empty list of distinct integers"),
        ("seeds = [0, 1]", "seeds = []", "seeds must be a non-empty list of distinct integers"),
        ("seeds = [0, 1]", 'seeds = [0, 1]\nreference = "UNet"', "reference = 'UNet' names no [[run]]"),
        ("seeds = [0, 1]", "seeds = [0, 1]\nnote = 3", "note must be a string"),
        ("seeds = [0, 1]", "seeds = [0, 1]\nout = 3", "out must be a string (the runs directory)"),
        ("seeds = [0, 1]", "seeds = [0, 1]\ndataset_config = []", "dataset_config must be a string"),
    ],
)
def test_a_bad_plan_is_refused_naming_what_is_wrong(plan_file, change, replacement, message, capsys):
    plan_file.write_text(plan_file.read_text().replace(change, replacement))
    with pytest.raises(MarvisError, match=re.escape(message)):
        read_plan(plan_file)
    assert main(["results", "--config", str(plan_file)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"marvis: error: {plan_file}: ") and message in lines[0]


def test_without_seeds_a_run_may_set_its_own_seed_and_the_train_seed_is_the_default(plan_file):
    text = plan_file.read_text().replace("seeds = [0, 1]\n", "").replace("threads = 1", "threads = 1\nseed = 4")
    plan_file.write_text(text.replace('name = "PSPNet gray"', 'name = "PSPNet gray"\nseed = 2'))
    plan = read_plan(plan_file)
    marvis_run, pspnet = plan.runs
    assert plan.seeds_of(marvis_run) == (4,) and plan.seeds_of(pspnet) == (2,)
    config = plan.config(pspnet, plan_file.parent / "runs", 2)
    assert config.seed == 2 and config.out == str(plan_file.parent / "runs" / "pspnet_gray" / "seed_2")


def _iou(counts) -> float:
    tp, fp, fn = np.asarray(counts, dtype=float).sum(axis=-2)[..., :3].T
    return tp / (tp + fp + fn)


def _counts(rng, seeds, sequences, quality=0.8):
    """(seeds, sequences, 4) pixel counts with per-sequence IoUs scattered around `quality`."""
    virtual = rng.integers(500, 2000, size=(seeds, sequences))
    true_positive = (virtual * rng.uniform(quality - 0.15, min(quality + 0.15, 1), size=virtual.shape)).astype(int)
    false_positive = rng.integers(0, 300, size=virtual.shape)
    return np.stack([true_positive, false_positive, virtual - true_positive, 10_000 - virtual - false_positive], -1)


def test_the_bootstrap_interval_holds_the_seed_mean_narrows_with_more_sequences_and_agrees_with_scipy():
    rng = np.random.default_rng(3)
    counts = _counts(rng, seeds=3, sequences=10)
    point = float(np.mean(_iou(counts)))  # each seed's micro IoU over all sequences, averaged over seeds
    low, high = bootstrap_interval(counts)
    assert low < point < high
    # The same sequences four times over: the same population, so the interval narrows by about sqrt(4).
    low4, high4 = bootstrap_interval(np.tile(counts, (1, 4, 1)))
    assert low4 < point < high4 and 0.35 < (high4 - low4) / (high - low) < 0.65
    # Every sequence alike: every draw sums to the same counts, so the interval is the point.
    alike = np.repeat(counts[:, :1], 10, axis=1)
    assert bootstrap_interval(alike) == [float(np.mean(_iou(alike)))] * 2
    # One seed: scipy's percentile bootstrap of the micro IoU (its own draws) gives about the same bounds.
    tp, fp, fn = (counts[0, :, k].astype(float) for k in range(3))
    scipy_interval = bootstrap(
        (tp, fp, fn),
        lambda tp, fp, fn, axis: tp.sum(axis) / (tp + fp + fn).sum(axis),
        paired=True,
        vectorized=True,
        n_resamples=20_000,
        method="percentile",
        random_state=0,
    ).confidence_interval
    ours = bootstrap_interval(counts[:1])
    width = scipy_interval.high - scipy_interval.low
    # 2000 draws put each bound within a few percent of the width; a 90% interval would be about 8% off.
    assert ours == pytest.approx([scipy_interval.low, scipy_interval.high], abs=0.04 * width)


def test_a_paired_difference_is_zero_against_itself_and_significant_only_when_its_interval_excludes_zero():
    rng = np.random.default_rng(5)
    counts = _counts(rng, seeds=2, sequences=12)
    assert paired_difference(counts, counts) == {"difference": 0.0, "interval": [0.0, 0.0], "significant": False}
    # Every sequence better by the same margin: positive, with the point inside the interval, and significant.
    better = counts.copy()
    better[..., 0] += 200
    better[..., 2] -= 200
    compared = paired_difference(better, counts)
    assert compared["difference"] == pytest.approx(float(np.mean(_iou(better)) - np.mean(_iou(counts))))
    assert 0 < compared["interval"][0] < compared["difference"] < compared["interval"][1] and compared["significant"]
    # Two draws from one model's distribution: no difference that the test set can tell.
    other = _counts(np.random.default_rng(6), seeds=2, sequences=12)
    assert not paired_difference(other, counts)["significant"]


def _sequence_rows(counts, scene):
    rows = []
    for k, values in enumerate(counts):
        pixels = PixelCounts(*map(int, values))
        rows.append(
            {
                "id": f"{scene}/seq_{k:04d}",
                "scene": scene,
                "camera": ("above", "below")[k % 2],
                "samples": 3,
                **asdict(pixels),
                "iou": pixels.iou(),
                "f1": pixels.f1(),
            }
        )
    return rows


def _result(name, seed, in_domain, unseen):
    """A result.json as run_one writes it, from per-sequence counts (sequences, 4) of each test set."""
    result = {
        "name": name,
        "group": "MARVIS",
        "seed": seed,
        "architecture": "marvis",
        "input": "gray + LME 7x7",
        "egc_weight": 0.1,
        "parameters": 1.5e6,
        "cpu": {"fps": 10.0 + seed},
        "best_epoch": 1,
        "epochs": 1,
        "train_seconds": 60.0,
    }
    for part, counts, scene in (("in_domain", in_domain, "harbor"), ("unseen", unseen, "pond")):
        rows = _sequence_rows(counts, scene)
        groups = {}
        for row, values in zip(rows, counts, strict=True):
            for group in (f"per_scene/{row['scene']}", f"per_camera/{row['camera']}"):
                groups[group] = groups.get(group, PixelCounts()) + PixelCounts(*map(int, values))
        result |= {
            part: sum((PixelCounts(*map(int, values)) for values in counts), PixelCounts()).summary(),
            f"{part}_samples": 3 * len(rows),
            f"{part}_per_sequence": rows,
            **{
                f"{part}_{kind}": {
                    group.split("/")[1]: counts.summary() for group, counts in groups.items() if group.startswith(kind)
                }
                for kind in ("per_scene", "per_camera")
            },
        }
    return finite(result)


def test_the_doc_calls_a_difference_only_where_the_paired_interval_excludes_zero(plan_file, tmp_path):
    rng = np.random.default_rng(1)
    reference = [_counts(rng, 1, 8)[0] for _ in range(4)]  # in-domain, unseen for seeds 0 and 1
    better = [c.copy() for c in reference]
    for c in better:
        c[:, 0] += 300
        c[:, 2] -= 300
    alike = [_counts(rng, 1, 8)[0] for _ in range(4)]
    runs = [
        [_result(name, seed, sets[2 * seed], sets[2 * seed + 1]) for seed in (0, 1)]
        for name, sets in (("MARVIS", reference), ("MARVIS better", better), ("MARVIS alike", alike))
    ]
    summaries = summarize(read_plan(plan_file), runs)
    doc = tmp_path / "docs" / "results.md"
    write_report(read_plan(plan_file), summaries, doc, DatasetRecord("0" * 64), made_by("marvis results", "cpu"))
    text = doc.read_text()
    comparison = summaries[1]["unseen"]["iou"]["vs_reference"]
    low, high = comparison["interval"]
    assert comparison["significant"]
    assert f"| {100 * comparison['difference']:+.2f} [{100 * low:+.2f}, {100 * high:+.2f}] |" in _row_of(
        text, "MARVIS better"
    )
    assert "| n.s. (" in _row_of(text, "MARVIS alike")
    # The per-seed table: each seed's in-domain / unseen IoU as its result.json has it.
    seed_row = _row_of(text, "MARVIS better", 1)
    for result in runs[1]:
        assert f"{100 * result['in_domain']['iou']:.2f} / {100 * result['unseen']['iou']:.2f} (1/1)" in seed_row
    fps = [result["cpu"]["fps"] for result in runs[0]]
    assert f"| {np.mean(fps):.2f} ± {np.std(fps, ddof=1):.2f} |" in _row_of(text, "MARVIS")


def test_an_undefined_iou_is_reported_as_undefined_not_as_zero(plan_file, tmp_path):
    """Two seeds of one run, one with no virtual pixel predicted nor present on the unseen scenes."""
    rng = np.random.default_rng(2)
    in_domain, unseen = _counts(rng, 2, 4), _counts(rng, 2, 4)
    unseen[1, :, :3] = 0
    results = [[_result("MARVIS", seed, in_domain[seed], unseen[seed]) for seed in (0, 1)]]
    assert results[0][1]["unseen"]["iou"] is None
    doc, plan = tmp_path / "docs" / "results.md", read_plan(plan_file)
    write_report(plan, summarize(plan, results), doc, DatasetRecord("0" * 64), made_by("marvis results", "cpu"))
    row = _row_of(doc.read_text(), "MARVIS")
    # The defined seed's IoU, its interval from that seed alone, and the count of seeds it was undefined in.
    low, high = bootstrap_interval(unseen[:1])
    defined = results[0][0]["unseen"]["iou"]
    assert f"| {100 * defined:.2f} (n/a in 1 of 2 seeds) [{100 * low:.2f}, {100 * high:.2f}] |" in row
    undefined = [[_result("MARVIS", seed, in_domain[seed], unseen[1]) for seed in (0, 1)]]
    write_report(plan, summarize(plan, undefined), doc, DatasetRecord("0" * 64), made_by("marvis results", "cpu"))
    row = _row_of(doc.read_text(), "MARVIS")
    assert row.split(" | ")[10:12] == ["n/a", "n/a"]  # unseen IoU and F1
    # No IoU counted as 0 (a group without virtual pixels gives the share called virtual, which may be 0).
    assert not re.search(r"(?<![\d.])0\.00 ±", re.sub(r"none virtual: [^|]*% called virtual", "", doc.read_text()))


def test_breakdowns_by_wave_height_and_environment_pool_each_groups_pixels_per_seed(plan_file, tmp_path):
    rng = np.random.default_rng(3)
    in_domain, unseen = _counts(rng, 2, 6), _counts(rng, 2, 6)
    heights = [0.005, 0.05, 0.3, 0.7, None, 0.019]
    environments = ["sky", "forest", "sky", "city", "sky", "forest"]
    views = [("above", 5.0), ("below", -30.0), ("below", 40.0), ("above", 30.0), ("below", None), ("below", 16.0)]
    results = [_result("MARVIS", seed, in_domain[seed], unseen[seed]) for seed in (0, 1)]
    for result in results:
        for part in ("in_domain", "unseen"):
            for row, height, environment, (camera, pitch) in zip(
                result[f"{part}_per_sequence"], heights, environments, views, strict=True
            ):
                row |= {"wave_height_m": height, "environment": environment, "camera": camera, "pitch_deg": pitch}
    summary = summarize(read_plan(plan_file), [results])[0]
    expected_views = {
        "above, horizon <25 deg": [0],
        "above, down >=25 deg": [3],
        "below, up <-15 deg": [1],
        "below, down >15 deg": [2, 5],
        "below": [4],
    }  # no pitch recorded: the placement alone
    assert list(summary["in_domain_per_view"]) == list(expected_views)  # in VIEW_BINS order, then by name
    for name, members in expected_views.items():
        per_seed = [
            sum((PixelCounts(*map(int, in_domain[seed][i])) for i in members), PixelCounts()).iou() for seed in (0, 1)
        ]
        assert summary["in_domain_per_view"][name]["mean"] == pytest.approx(np.mean(per_seed))
    expected_bins = {
        "glassy <2 cm": [0, 5],
        "calm 2-10 cm": [1],
        "moderate 10-40 cm": [2],
        "rough >=40 cm": [3],
        "unknown": [4],
    }
    assert list(summary["unseen_per_wave"]) == list(expected_bins)  # in WAVE_BINS order, unknown last
    for name, members in expected_bins.items():
        per_seed = [
            sum((PixelCounts(*map(int, unseen[seed][i])) for i in members), PixelCounts()).iou() for seed in (0, 1)
        ]
        figure = summary["unseen_per_wave"][name]
        assert figure["sequences"] == len(members)
        assert figure["mean"] == pytest.approx(np.mean(per_seed)) and figure["std"] == pytest.approx(
            np.std(per_seed, ddof=1)
        )
    forest = [sum((PixelCounts(*map(int, in_domain[seed][i])) for i in (1, 5)), PixelCounts()).iou() for seed in (0, 1)]
    assert summary["in_domain_per_environment"]["forest"]["mean"] == pytest.approx(np.mean(forest))
    doc = tmp_path / "docs" / "results.md"
    plan_file.write_text(plan_file.read_text().replace("seeds = [0, 1]", 'seeds = [0, 1]\nnote = "Held out: pond."'))
    data = DatasetRecord("0" * 64, command="aquasim dataset build --config c.toml --out d")
    write_report(read_plan(plan_file), [summary], doc, data, made_by("marvis results", "cpu"))
    text = doc.read_text()
    assert "no model saw in training.\n  Held out: pond.\n" in text
    assert "written by\n  `aquasim dataset build --config c.toml --out d`" in text
    assert "Unseen glassy <2 cm (2)" in text and "In-domain forest (2)" in text
    assert "In-domain below, down >15 deg (2)" in text
    glassy = summary["unseen_per_wave"]["glassy <2 cm"]
    assert f"{100 * glassy['mean']:.2f} ± {100 * glassy['std']:.2f}" in _row_of(
        text, "MARVIS", 5
    )  # after the view table


def test_hull_views_camera_depths_and_water_types_have_groups_of_their_own(plan_file, tmp_path):
    rng = np.random.default_rng(4)
    in_domain, unseen = _counts(rng, 2, 5), _counts(rng, 2, 5)
    rows = [  # camera, mount, pitch, depth, water type
        ("below", "hull", -20.0, 0.1, "Jerlov IB"),
        ("below", "hull", 5.0, 0.45, "Jerlov IB"),
        ("below", "path", 0.0, 1.5, "free optics"),
        ("above", "path", 10.0, None, "Jerlov 3C"),
        ("below", "hull", -5.0, 0.15, "free optics"),
    ]
    results = [_result("MARVIS", seed, in_domain[seed], unseen[seed]) for seed in (0, 1)]
    for result in results:
        for part in ("in_domain", "unseen"):
            for row, (camera, mount, pitch, depth, water) in zip(result[f"{part}_per_sequence"], rows, strict=True):
                row |= {"camera": camera, "mount": mount, "pitch_deg": pitch, "depth_m": depth, "water_type": water}
    summary = summarize(read_plan(plan_file), [results])[0]
    groups = {
        "per_view": {"below, ahead ±15 deg": [2], "hull, up <-10 deg": [0], "hull, ahead >=-10 deg": [1, 4]},
        "per_depth": {"depth <0.2 m": [0, 4], "depth 0.2-0.6 m": [1], "depth 0.6-2 m": [2], "above": [3]},
        "per_water": {"Jerlov 3C": [3], "Jerlov IB": [0, 1], "free optics": [2, 4]},
    }
    for group, members_of in groups.items():
        assert set(summary[f"unseen_{group}"]) >= set(members_of), group
        for name, members in members_of.items():
            per_seed = [
                sum((PixelCounts(*map(int, unseen[seed][i])) for i in members), PixelCounts()).iou() for seed in (0, 1)
            ]
            assert summary[f"unseen_{group}"][name]["sequences"] == len(members)
            assert summary[f"unseen_{group}"][name]["mean"] == pytest.approx(np.mean(per_seed)), (group, name)
    doc = tmp_path / "results.md"
    write_report(read_plan(plan_file), [summary], doc, DatasetRecord("0" * 64), made_by("marvis results", "cpu"))
    text = doc.read_text()
    assert "By the cameras' depth under the mean surface" in text and "Unseen depth <0.2 m (2)" in text
    assert "By water type" in text and "In-domain Jerlov IB (2)" in text


def test_each_unseen_look_has_its_interval_and_difference_and_hull_views_their_own_breakdowns(plan_file, tmp_path):
    rng = np.random.default_rng(6)
    in_domain, unseen = _counts(rng, 2, 6), _counts(rng, 2, 6)
    looks = ["pond", "pond", "rock_cove", "rock_cove", "rock_cove", "rock_cove"]
    hull = [  # camera, mount, pitch, depth: rock_cove rides under a hull; pond has an ROV and a mast
        ("above", "path", 5.0, None),
        ("below", "path", 0.0, 1.2),
        ("below", "hull", -20.0, 0.1),
        ("below", "hull", -8.0, 0.3),
        ("below", "hull", 0.0, 0.5),
        ("below", "hull", 8.0, 0.15),
    ]
    better = unseen.copy()
    better[:, 2:, 0] += 400
    better[:, 2:, 2] -= 400
    runs = []
    for name, counts in (("MARVIS", unseen), ("MARVIS better under a hull", better)):
        seeds = [_result(name, seed, in_domain[seed], counts[seed]) for seed in (0, 1)]
        for result in seeds:
            for row, look, (camera, mount, pitch, depth) in zip(
                result["unseen_per_sequence"], looks, hull, strict=True
            ):
                row |= {"scene": look, "camera": camera, "mount": mount, "pitch_deg": pitch, "depth_m": depth}
        runs.append(seeds)
    reference, improved = summarize(read_plan(plan_file), runs)
    cove = [2, 3, 4, 5]
    per_seed = [sum((PixelCounts(*map(int, unseen[seed][i])) for i in cove), PixelCounts()).iou() for seed in (0, 1)]
    figures = reference["unseen_per_look"]["rock_cove"]
    assert figures["sequences"] == 4 and figures["mean"] == pytest.approx(np.mean(per_seed))
    assert figures["interval"] == bootstrap_interval(unseen[:, cove])
    assert reference["unseen_per_look"]["pond"]["sequences"] == 2
    versus = improved["unseen_per_look"]["rock_cove"]["vs_reference"]
    assert versus == paired_difference(better[:, cove], unseen[:, cove]) and versus["significant"]
    assert improved["unseen_per_look"]["pond"]["vs_reference"]["difference"] == pytest.approx(0.0)
    # Under a hull alone: pond's mast and ROV are in no group; the pitch bins are the hull's own.
    pitches = reference["unseen_hull_per_pitch"]
    assert {name: group["sequences"] for name, group in pitches.items()} == {
        "up >=15 deg": 1, "up 5-15 deg": 1, "level ±5 deg": 1, "down >5 deg": 1,
    }  # fmt: skip
    assert sum(group["sequences"] for group in reference["unseen_hull_per_depth"].values()) == 4
    assert reference["in_domain_hull_per_pitch"] == {}
    shallow = [sum((PixelCounts(*map(int, unseen[seed][i])) for i in (2, 5)), PixelCounts()).iou() for seed in (0, 1)]
    assert reference["unseen_hull_per_depth"]["depth <0.2 m"]["mean"] == pytest.approx(np.mean(shallow))
    doc = tmp_path / "results.md"
    write_report(read_plan(plan_file), [reference, improved], doc, DatasetRecord("0" * 64), made_by("m", "cpu"))
    text = doc.read_text()
    assert "Each unseen look alone" in text and "| rock_cove (4) |" in text.replace("| pond (2) ", "")
    low, high = versus["interval"]
    assert f"+{100 * versus['difference']:.2f} [{100 * low:+.2f}, {100 * high:+.2f}]" in text
    assert "Under a hull, by the hull's pitch" in text and "Unseen up >=15 deg (1)" in text


def test_a_view_group_without_virtual_pixels_reports_the_share_called_virtual_not_an_iou(plan_file, tmp_path):
    rng = np.random.default_rng(5)
    in_domain, unseen = _counts(rng, 2, 4), _counts(rng, 2, 4)
    floor = (2, 3)  # the floor seen from below: the truth has no virtual pixel, the model calls some virtual
    for seed in (0, 1):
        for i in floor:
            in_domain[seed][i] = [0, rng.integers(0, 5000), 0, 0]
            in_domain[seed][i][3] = 10_000 - in_domain[seed][i][1]
    views = [("above", 5.0), ("below", -30.0), ("below", 40.0), ("below", 20.0)]
    results = [_result("MARVIS", seed, in_domain[seed], unseen[seed]) for seed in (0, 1)]
    for result in results:
        for part in ("in_domain", "unseen"):
            for row, (camera, pitch) in zip(result[f"{part}_per_sequence"], views, strict=True):
                row |= {"camera": camera, "pitch_deg": pitch}
    summary = summarize(read_plan(plan_file), [results])[0]
    group = summary["in_domain_per_view"]["below, down >15 deg"]
    called = [sum(in_domain[seed][i][1] for i in floor) / 20_000 for seed in (0, 1)]  # false positives / real pixels
    assert group["virtual_pixels"] == 0 and group["sequences"] == 2
    assert group["mean"] == 0.0  # what IoU gives: any false positive makes it 0, none makes it undefined
    assert group["false_positive_rate"]["mean"] == pytest.approx(np.mean(called))
    assert group["false_positive_rate"]["std"] == pytest.approx(np.std(called, ddof=1))
    assert summary["unseen_per_view"]["below, down >15 deg"]["virtual_pixels"] > 0
    doc = tmp_path / "docs" / "results.md"
    write_report(read_plan(plan_file), [summary], doc, DatasetRecord("0" * 64), made_by("marvis results", "cpu"))
    cell = f"none virtual: {100 * np.mean(called):.2f} ± {100 * np.std(called, ddof=1):.2f}% called virtual"
    assert cell in _row_of(doc.read_text(), "MARVIS", 4)  # the view table


def test_compare_pairs_one_run_of_two_reports_on_their_sequences_and_refuses_other_sequences(tmp_path, capsys):
    rng = np.random.default_rng(11)
    better, worse = (_counts(rng, 3, 6, quality) for quality in (0.85, 0.5))
    unseen = _counts(rng, 3, 6)
    reports = {}
    for name, in_domain in (("better", better), ("worse", worse)):
        seeds = [_result("MARVIS", seed, in_domain[seed], unseen[seed]) for seed in range(3)]
        reports[name] = tmp_path / f"{name}.json"
        reports[name].write_text(json.dumps({"runs": [{"name": "MARVIS", "per_seed": seeds}]}))
    assert main(["compare", str(reports["better"]), "--baseline", str(reports["worse"])]) == 0
    stdout = capsys.readouterr().out

    def seed_mean_iou(counts, members):  # each seed's micro IoU over the members' pixels, then the mean
        return np.mean(
            [sum((PixelCounts(*map(int, counts[s][i])) for i in members), PixelCounts()).iou() for s in range(3)]
        )

    rows = {line.split(" | ")[1]: line for line in stdout.splitlines() if line.startswith("| in-domain |")}
    everything = seed_mean_iou(better, range(6)) - seed_mean_iou(worse, range(6))
    assert (
        f"| {100 * seed_mean_iou(better, range(6)):.2f} | {100 * seed_mean_iou(worse, range(6)):.2f} | "
        f"{100 * everything:+.2f} [" in rows["all"]
    )  # 35 points on 6 sequences: no "n.s."
    below = seed_mean_iou(better, (1, 3, 5)) - seed_mean_iou(worse, (1, 3, 5))  # odd sequences are from below
    assert f"| camera below | 3 | {100 * seed_mean_iou(better, (1, 3, 5)):.2f} |" in rows["camera below"]
    assert f"{100 * below:+.2f} [" in rows["camera below"]
    unseen_rows = [line for line in stdout.splitlines() if line.startswith("| unseen | all |")]
    assert unseen_rows and "+0.00" in unseen_rows[0] and "n.s." in unseen_rows[0]  # the same counts on both sides
    other = json.loads(reports["worse"].read_text())
    for result in other["runs"][0]["per_seed"]:
        result["in_domain_per_sequence"][0]["id"] = "harbor/seq_0099"
    reports["worse"].write_text(json.dumps(other))
    assert main(["compare", str(reports["better"]), "--baseline", str(reports["worse"])]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "marvis: error: the two reports scored other in-domain sequences (6 and 6, 2 not in both); compare runs of "
        "one plan's sequences"
    ]


STUDIES = sorted(path.parent for path in (REPOSITORY / "studies").glob("*/plan.toml"))


@pytest.mark.parametrize("study_dir", STUDIES, ids=lambda path: path.name)
def test_every_study_reads_with_three_seeds_names_the_config_of_its_dataset_and_its_report_links_resolve(
    study_dir, tmp_path, monkeypatch
):
    # A run on RAFT-small names the weights `make train-flow` writes under runs/, which a checkout lacks: an
    # untrained RAFT-small's state_dict stands there (the plan is read from a scratch directory), since reading a
    # plan checks that the file exists and training is what reads it.
    monkeypatch.chdir(tmp_path)
    for weights in re.findall(r'^flow_weights = "([^"]+)"', (study_dir / "plan.toml").read_text(), re.MULTILINE):
        Path(weights).parent.mkdir(parents=True, exist_ok=True)
        torch.save(raft_small(weights=None, progress=False).state_dict(), weights)
    plan = read_plan(study_dir / "plan.toml")  # every run of every seed validated as a TrainConfig
    assert len(plan.seeds) >= 3 and str(plan.out).startswith("runs/")
    # The dataset is what `make dataset CONFIG=NAME` builds from configs/dataset/NAME.toml, so studies and the
    # dataset target share one build.
    config = Path(plan.dataset_config)
    assert config.parent == Path("configs/dataset") and (REPOSITORY / config).is_file(), config
    assert plan.dataset == ("data/dataset" if config.stem == "default" else f"data/dataset_{config.stem}")
    report = (study_dir / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", report):
        if "://" not in target:
            assert (study_dir / target).exists(), (study_dir / "README.md", target)
    for word in ("session", "the issue"):
        assert word not in report.lower() and word not in (study_dir / "plan.toml").read_text().lower()


def test_docs_studies_md_links_every_studys_report():
    index = (REPOSITORY / "docs" / "studies.md").read_text()
    linked = sorted(re.findall(r"\(\.\./studies/([a-z_]+)/README\.md\)", index))
    assert sorted(set(linked)) == [path.name for path in STUDIES]


def test_the_commit_notes_changes_to_the_code_but_not_the_studys_own_files(tmp_path):
    def git(*arguments):
        subprocess.run(["git", *arguments], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "studies").mkdir()
    report = tmp_path / "studies" / "README.md"
    report.write_text("old report\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "first")
    clean = git_commit(tmp_path)
    assert re.fullmatch(r"[0-9a-f]{40}", clean)
    report.write_text("the study's new report\n")
    assert git_commit(tmp_path, (report,)) == clean  # the study rewriting its own report changes no code
    assert git_commit(tmp_path).endswith("(with uncommitted changes to tracked files)")
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_commit(tmp_path, (report,)).endswith("(with uncommitted changes to tracked files)")
