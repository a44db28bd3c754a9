"""The shipped model (marvis/weights/marvis.pt) and `marvis pack`, which makes it.

The shipped file's tests need the file; they skip, saying so, only where it is absent (it is made by
`make weights`). The pack test trains a real one-epoch run on a synthetic dataset.
"""

import hashlib
import json
import re
import shlex
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from marvis.cli import _build_parser, main
from marvis.studies.pack import seeds_section
from marvis.studies.results import read_plan, same_train_config, slug
from marvis.training import checkpoint as checkpoint_module
from marvis.training.checkpoint import SHIPPED_WEIGHTS, load_model
from marvis.training.train import config_with_overrides
from tests.marvis.helpers import run_marvis
from tests.marvis.synthetic_dataset import write_dataset

FOUR_MB = 4_000_000
needs_shipped = pytest.mark.skipif(
    not SHIPPED_WEIGHTS.is_file(), reason=f"{SHIPPED_WEIGHTS} is absent: make it with `make weights`"
)


def float_tensors(state: dict) -> dict:
    return {name: value for name, value in state.items() if value.is_floating_point()}


@needs_shipped
def test_the_shipped_file_is_float16_at_most_4_mb_and_loads_as_float32():
    assert SHIPPED_WEIGHTS.stat().st_size <= FOUR_MB
    payload = torch.load(SHIPPED_WEIGHTS, map_location="cpu", weights_only=True)
    stored = float_tensors(payload["model"])
    assert stored and all(value.dtype == torch.float16 for value in stored.values())
    assert not {"optimizer", "scheduler", "rng_torch"} & set(payload)
    model, settings, _ = load_model(SHIPPED_WEIGHTS)
    loaded = model.state_dict()
    for name, value in stored.items():
        assert loaded[name].dtype == torch.float32
        assert torch.equal(loaded[name], value.float()), name  # float16 -> float32 is exact
    assert settings.in_channels == payload["model_config"]["in_channels"]
    assert (SHIPPED_WEIGHTS.parent / "MODEL_CARD.md").is_file()


@needs_shipped
def test_the_shipped_file_is_its_studys_run_and_seed_as_the_plan_trains_it_now():
    """The card names the study and the run and seed `make weights` packs; that plan, as it reads now, gives the
    shipped file's training config exactly, so `make weights` retrains the same model."""
    card = (SHIPPED_WEIGHTS.parent / "MODEL_CARD.md").read_text()
    plan_path = re.search(r"Scenes from `([^`]+)`", card).group(1)
    plan = read_plan(Path(__file__).parents[3] / plan_path)
    packed = re.search(
        rf"--checkpoint {re.escape(str(plan.out))}/([^/ ]+)/seed_(\d+)/best\.pt --plan {plan_path} ", card
    )
    assert packed, "the card's pack command names no run of its plan's runs directory"
    run = next(run for run in plan.runs if slug(run["name"]) == packed.group(1))
    payload = torch.load(SHIPPED_WEIGHTS, map_location="cpu", weights_only=True)
    wanted = json.loads(json.dumps(asdict(plan.config(run, plan.out, int(packed.group(2))))))
    assert same_train_config(json.loads(json.dumps(payload["train_config"])), wanted)


@pytest.fixture(scope="module")
def rendered_harbor(tmp_path_factory):
    """Three 192x108 frames of a harbor sequence (the shipped model's training size), by the real renderer.

    A harbor sequence as the scene file draws it, seed 7: a view the shipped model never saw (it trained on the
    randomised set's own sequences).
    """
    root = tmp_path_factory.mktemp("harbor") / "data"
    done = subprocess.run(
        [sys.executable, "-m", "aquasim.cli", "render", "--scene", "harbor", "--n", "3", "--seed", "7",
         "--resolution", "192x108", "--samples", "4", "--preset", "tiny", "--out", str(root)],
        check=False, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return root


@needs_shipped
@pytest.mark.render
@pytest.mark.slow  # a 192x108 render and a predict process, about a minute: make test-all
def test_predict_without_a_checkpoint_segments_a_rendered_frame_pair(rendered_harbor, tmp_path):
    manifest = json.loads((rendered_harbor / "manifest.json").read_text())
    (sequence,) = manifest["sequences"]
    frames_dir = rendered_harbor / sequence["id"] / "cam0" / "rgb"
    done = run_marvis("predict", "--input", frames_dir, "--out", tmp_path / "pred")
    assert done.returncode == 0, done.stderr
    predicted = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((tmp_path / "pred" / "masks").glob("*.png"))]
    truth = [cv2.imread(str(rendered_harbor / f["cam0"]["mask"]), cv2.IMREAD_UNCHANGED) for f in sequence["frames"]]
    assert len(predicted) == len(truth) == 3
    virtual, true_virtual = np.stack(predicted) > 127, np.stack(truth) > 127
    iou = (virtual & true_virtual).sum() / (virtual | true_virtual).sum()
    # Measured 0.711 with the shipped model of 2026-12-15 and 0.691 with that of 2026-12-21 (MODEL_CARD.md). The
    # floor, 0.55, leaves room for a retrained model and renderer changes, and stays above a mask that calls
    # everything virtual.
    assert iou > 0.55, iou
    assert iou > true_virtual.mean() + 0.05  # the all-virtual mask's IoU is the virtual share (0.45 here)


@needs_shipped
def test_bench_and_export_without_a_checkpoint_use_the_shipped_file(tmp_path):
    benched = run_marvis("bench", "--resolution", "64x36", "--frames", "3", "--runtime", "torch", "--no-compile")
    assert benched.returncode == 0, benched.stderr
    assert benched.stdout.startswith(f"{SHIPPED_WEIGHTS}: marvis")
    exported = run_marvis("export", "--out", tmp_path / "marvis.onnx")
    assert exported.returncode == 0, exported.stderr
    sidecar = json.loads((tmp_path / "marvis.json").read_text())
    assert sidecar["checkpoint"]["sha256"] == hashlib.sha256(SHIPPED_WEIGHTS.read_bytes()).hexdigest()


@pytest.mark.parametrize("verb", [["predict", "--input", "IN", "--out", "OUT"], ["bench"], ["export", "--out", "X"]])
def test_without_a_checkpoint_and_without_the_shipped_file_is_a_one_line_error(verb, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(checkpoint_module, "SHIPPED_WEIGHTS", tmp_path / "absent.pt")
    frames = tmp_path / "frames"
    frames.mkdir()
    for index in range(2):
        cv2.imwrite(str(frames / f"{index:06d}.png"), np.zeros((36, 64, 3), np.uint8))
    argv = [{"IN": str(frames), "OUT": str(tmp_path / "out"), "X": str(tmp_path / "m.onnx")}.get(a, a) for a in verb]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "absent.pt" in lines[0] and "--checkpoint" in lines[0], lines
    assert not (tmp_path / "out").exists() and not (tmp_path / "m.onnx").exists()


PLAN = """
dataset = "{dataset}"
seen_scenes = {seen}
unseen_scenes = {unseen}

[[run]]
name = "MARVIS"
"""


def test_pack_writes_float16_weights_scored_as_shipped_and_a_true_card(tmp_path):
    dataset = write_dataset(
        tmp_path / "data",
        splits=("train", "train", "val", "test", "train", "test"),
        scenes=("harbor", "harbor", "harbor", "harbor", "pond", "pond"),
    )
    cache, run = tmp_path / "cache", tmp_path / "run"
    trained = run_marvis(
        "train", "--data", dataset, "--scenes", "harbor", "--epochs", "1", "--batch-size", "2", "--workers", "0",
        "--threads", "1", "--cache-dir", cache, "--out", run,
    )  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.format(dataset=dataset, seen='["harbor"]', unseen='["pond"]'))
    shipped = tmp_path / "weights" / "marvis.pt"
    packed = run_marvis("pack", "--checkpoint", run / "best.pt", "--plan", plan, "--out", shipped, "--cache-dir", cache)
    assert packed.returncode == 0, packed.stderr

    assert shipped.stat().st_size <= FOUR_MB
    stored = torch.load(shipped, map_location="cpu", weights_only=True)
    original = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
    assert all(v.dtype == torch.float16 for v in float_tensors(stored["model"]).values())
    assert not {"optimizer", "scheduler", "rng_torch"} & set(stored)
    assert stored["trained_resolution"] == [64, 36]  # what `marvis predict` resizes frames to
    # Logits of the float16 weights (run in float32) stay close to the float32 checkpoint's.
    full, _, _ = load_model(run / "best.pt")
    half, _, _ = load_model(shipped)
    x = torch.rand(2, stored["model_config"]["in_channels"], 36, 64, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert torch.allclose(full(x), half(x), atol=0.05), (full(x) - half(x)).abs().max()

    card = (shipped.parent / "MODEL_CARD.md").read_text()
    assert hashlib.sha256((dataset / "manifest.json").read_bytes()).hexdigest() in card
    # Beside it, real frame pairs of the seen scenes' train split (harbor's two train sequences: 6 pairs) that
    # calibrate INT8 where the dataset is not on disk; the card says where they came from.
    with np.load(shipped.with_suffix(".calibration.npz")) as arrays:
        assert arrays["frames"].shape == (6, 2, 36, 64, 3)
        assert str(arrays["origin"]) == f"6 pairs of the train split of {dataset} (scenes harbor)"
    assert "INT8 calibration (`marvis predict --runtime auto` or `--precision int8`): 6 pairs of the train" in card
    assert "`marvis predict` resizes frames to 64x36 for the network" in card
    assert "No test or held-out figure took part in either choice." in card
    assert "The recipe's spread over seeds is not on record for this dataset" in card  # no results.json beside
    # The card's IoU figures are `marvis eval`'s on the float16 file.
    for split, scenes, label in (("test", "harbor", "in-domain test"), ("all", "pond", "unseen, all sequences")):
        report_path = tmp_path / f"{split}.json"
        evaluated = run_marvis(
            "eval", "--checkpoint", shipped, "--data", dataset, "--split", split, "--scenes", scenes,
            "--cache-dir", cache, "--workers", "0", "--json", report_path,
        )  # fmt: skip
        assert evaluated.returncode == 0, evaluated.stderr
        iou = json.loads(report_path.read_text())["overall"]["iou"]
        row = re.search(rf"\| {re.escape(label)} \([a-z, _]+\) \| ([0-9.]+|n/a) \|", card)
        assert row and row.group(1) == ("n/a" if iou is None else f"{100 * iou:.2f}"), (row, iou)
    # The training command in the card gives the checkpoint's training config again.
    command = re.search(r"Training command: `([^`]+)`", card).group(1)
    words = shlex.split(command)
    assert words[:2] == ["marvis", "train"]
    args = _build_parser().parse_args(words[1:])
    rebuilt = config_with_overrides(
        {}, data=tuple(args.data), scenes=args.scenes, epochs=args.epochs, batch_size=args.batch_size,
        workers=args.workers, threads=args.threads, seed=args.seed, cache_dir=args.cache_dir, out=args.out,
        lr=args.lr, flow=args.flow, model=args.model, image=args.image, lme_windows=args.lme_windows,
        egc_weight=args.egc_weight, augment=False if args.no_augment else None,
    )  # fmt: skip
    expected = {k: v for k, v in original["train_config"].items() if k not in ("progress", "resume")}
    got = {k: v for k, v in json.loads(json.dumps(asdict(rebuilt))).items() if k not in ("progress", "resume")}
    assert got == json.loads(json.dumps(expected))

    # A checkpoint trained on scenes other than the plan's seen ones is refused: its unseen figure would lie.
    plan.write_text(PLAN.format(dataset=dataset, seen='["pond"]', unseen='["harbor"]'))
    refused = run_marvis("pack", "--checkpoint", run / "best.pt", "--plan", plan, "--out", tmp_path / "other.pt")
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "--scenes" in refused.stderr and not (tmp_path / "other.pt").exists()
    assert Path(shipped).is_file()


def _seed_figures(values, **extra):
    return {"per_seed": values, "mean": float(np.mean(values)), "std": float(np.std(values, ddof=1)), **extra}


def test_the_card_gives_the_rule_and_each_seed_on_the_held_out_looks_from_the_studys_results(tmp_path):
    plan_path = tmp_path / "studies" / "hull" / "plan.toml"
    plan_path.parent.mkdir(parents=True)
    plan_path.write_text(PLAN.format(dataset=tmp_path / "data", seen='["harbor"]', unseen='["rock_cove"]'))
    summary = {
        "name": "MARVIS",
        "seeds": [0, 1, 2],
        "unseen": {"iou": _seed_figures([0.6, 0.5, 0.7])},
        "unseen_per_look": {"rock_cove": _seed_figures([0.55, 0.45, 0.65], sequences=24)},
        "unseen_per_camera": {"below": _seed_figures([0.5, 0.4, 0.6])},
        "unseen_per_view": {
            "below, down >15 deg": {
                **_seed_figures([0.0, 0.0, 0.0]),
                "virtual_pixels": 0,
                "false_positive_rate": _seed_figures([0.1, 0.2, 0.3]),
            },
        },
    }
    results = {"dataset": {"manifest_sha256": "a" * 64}, "runs": [summary, {**summary, "name": "FPN RGB"}]}
    (plan_path.parent / "results.json").write_text(json.dumps(results))
    checkpoint = tmp_path / "runs" / "marvis" / "seed_1" / "best.pt"
    text = seeds_section(read_plan(plan_path), SimpleNamespace(manifest_sha256="a" * 64), checkpoint, 1)
    assert "Seed 1 of the plan's run, fixed before training" in text
    assert "| held-out set | seed 0 | seed 1 (this file) | seed 2 | mean ± std |" in text
    assert "| unseen, all sequences | 60.00 | 50.00 | 70.00 | 60.00 ± 10.00 |" in text
    assert "| unseen, rock_cove | 55.00 | 45.00 | 65.00 | 55.00 ± 10.00 |" in text
    assert "| unseen, from below | 50.00 | 40.00 | 60.00 | 50.00 ± 10.00 |" in text
    assert "| unseen, below, down >15 deg (no virtual pixel: % called virtual) | 10.00 | 20.00 | 30.00 |" in text
    # Another build of the dataset, or a run the study did not train: not on record, said so.
    for dataset, path in ((SimpleNamespace(manifest_sha256="b" * 64), checkpoint), (None, tmp_path / "x/seed_1/b.pt")):
        dataset = dataset or SimpleNamespace(manifest_sha256="a" * 64)
        assert "spread over seeds is not on record" in seeds_section(read_plan(plan_path), dataset, path, 1)
