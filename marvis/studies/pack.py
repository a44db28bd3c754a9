"""`marvis pack`: a trained checkpoint made into the shipped model, scored as shipped, with its model card.

The shipped file is the run's best-on-validation checkpoint with float16 weights and no optimizer
state (marvis/training/checkpoint.py, shipped_payload), at most MAX_SHIPPED_BYTES. Its figures come from the
written float16 file through evaluate(), the function behind `marvis eval`, on the scenes a study's
plan (studies/NAME/plan.toml) names, scored as `marvis results` scores a run: in-domain on the seen
scenes' test split, unseen on every sequence of the unseen scenes. A checkpoint trained on anything
but the plan's seen scenes of the plan's dataset (same manifest bytes) is refused, since its
"unseen" figure would not be unseen.
"""

import json
import math
from dataclasses import dataclass, fields
from datetime import UTC, datetime
from pathlib import Path

from marvis.data.features import FeatureSettings
from marvis.data.manifest import DatasetIndex, read_manifest
from marvis.deploy.quantize import calibration_frames_path, write_calibration_frames
from marvis.errors import MarvisError
from marvis.files import write_text
from marvis.studies.results import git_commit, read_plan, slug, study_files
from marvis.training.checkpoint import network_resolution, read_checkpoint, save_checkpoint, shipped_payload
from marvis.training.evaluate import evaluate, network_settings
from marvis.training.train import TrainConfig

MAX_SHIPPED_BYTES = 4_000_000
CARD_NAME = "MODEL_CARD.md"
# TrainConfig fields and the `marvis train` flag that sets each (fields without one come from --config).
TRAIN_FLAGS = {
    "data": "--data", "scenes": "--scenes", "train_share": "--train-share", "epochs": "--epochs",
    "batch_size": "--batch-size", "lr": "--lr", "lr_schedule": "--lr-schedule", "ema_decay": "--ema-decay",
    "resolution": "--resolution", "flow": "--flow", "model": "--model", "image": "--image",
    "lme_windows": "--lme-windows", "egc_weight": "--egc-weight", "device": "--device", "workers": "--workers",
    "threads": "--threads", "seed": "--seed", "cache_dir": "--cache-dir", "augment": "--no-augment", "out": "--out",
}  # fmt: skip
ALWAYS_STATED = ("data", "scenes", "epochs", "seed", "out")  # in the command even at their defaults


@dataclass
class PackResult:
    weights: Path
    card: Path
    size_bytes: int
    in_domain: dict  # evaluate() reports of the float16 file
    unseen: dict
    calibration_frames: Path  # the frame pairs beside it that calibrate its INT8 network


def train_command(train_config: dict) -> str:
    """The `marvis train` command that gives this training config (flags only where it differs from the default)."""
    defaults = {f.name: f.default for f in fields(TrainConfig)}
    config = json.loads(json.dumps(train_config))  # tuples and lists alike
    words, from_file = ["marvis", "train"], []
    for name, value in config.items():
        default = json.loads(json.dumps(defaults.get(name)))
        if name not in ALWAYS_STATED and value == default or name in ("resume", "progress"):
            continue
        flag = TRAIN_FLAGS.get(name)
        if flag is None:
            from_file.append(f"{name} = {json.dumps(value)}")
        elif name == "data":
            words += [part for root in value for part in (flag, root)]
        elif name == "augment":
            words += [] if value else [flag]
        elif name in ("scenes", "lme_windows"):
            words += [flag, ",".join(map(str, value)) or "none"]
        elif name == "resolution":
            words += [flag, f"{value[0]}x{value[1]}"]
        else:
            words += [flag, str(value)]
    command = " ".join(words)
    return command + (f" --config FILE (holding {'; '.join(from_file)})" if from_file else "")


def pack(
    checkpoint: str | Path,
    plan_path: str | Path,
    out: str | Path,
    cache_dir: str = "runs/feature_cache",
    workers: int = 1,
    device: str = "cpu",
) -> PackResult:
    """Write OUT (the float16 model) and MODEL_CARD.md beside it, after scoring OUT itself."""
    checkpoint, out = Path(checkpoint), Path(out)
    if out.suffix != ".pt":
        raise MarvisError(f"--out {out}: the shipped model file must end in .pt")
    plan = read_plan(plan_path)
    payload = read_checkpoint(checkpoint)
    dataset = read_manifest(plan.dataset)
    trained_scenes = tuple((payload.get("train_config") or {}).get("scenes") or ())
    if sorted(trained_scenes) != sorted(plan.seen_scenes):
        raise MarvisError(
            f"{checkpoint} was trained on scenes {list(trained_scenes) or 'all'}; {plan.path} holds out "
            f"{list(plan.unseen_scenes)}, so it must be trained on exactly {list(plan.seen_scenes)} (--scenes)"
        )
    if payload.get("dataset_manifest_sha256") != [dataset.manifest_sha256]:
        raise MarvisError(
            f"{checkpoint} was not trained on {plan.dataset} alone as it is now (its manifest hashes differ); "
            f"train on --data {plan.dataset} only"
        )
    commit = git_commit(Path(__file__).parent)  # before writing: the file being packed is no uncommitted change
    save_checkpoint(shipped_payload(payload), out)
    size = out.stat().st_size
    if size > MAX_SHIPPED_BYTES:
        out.unlink()
        raise MarvisError(f"{out} would be {size:,} bytes, over the {MAX_SHIPPED_BYTES:,} a shipped model may take")
    scoring = {"cache_dir": cache_dir, "workers": workers, "device": device}
    in_domain = evaluate(out, [plan.dataset], "test", scenes=plan.seen_scenes, **scoring)
    unseen = evaluate(out, [plan.dataset], "all", scenes=plan.unseen_scenes, **scoring)
    # Real frames of the training distribution beside it, so that INT8 calibrates without the dataset on disk.
    frames = calibration_frames_path(out)
    shipped = read_checkpoint(out)
    settings = network_settings(out, FeatureSettings(**shipped["feature_settings"]), shipped)
    calibration = write_calibration_frames([plan.dataset], plan.seen_scenes, settings, frames)
    card = out.parent / CARD_NAME
    text = model_card(payload, plan, dataset, out, size, in_domain, unseen, cache_dir, commit, calibration)
    write_text(card, text + seeds_section(plan, dataset, checkpoint, payload["train_config"]["seed"]))
    return PackResult(out, card, size, in_domain, unseen, frames)


def build_config(dataset: DatasetIndex) -> dict | None:
    """The dataset config an `aquasim dataset build` recorded in the root's job.json, if it made this dataset."""
    job = dataset.root / "job.json"
    try:
        record = json.loads(job.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return record.get("config") if isinstance(record, dict) and record.get("kind") == "aquasim dataset build" else None


def model_card(payload, plan, dataset, out, size, in_domain, unseen, cache_dir, commit, calibration) -> str:
    """The Markdown card: what the model was trained on, how, and how well it does, seen and unseen."""
    generator = json.loads((dataset.root / "manifest.json").read_text()).get("generator", {})
    data_config = build_config(dataset)
    config = payload["train_config"]
    history = {row["epoch"]: row for row in payload.get("history") or []}
    best = history.get(payload.get("epoch"), {})
    seen, held_out = ", ".join(plan.seen_scenes), ", ".join(plan.unseen_scenes)
    resolution = "x".join(map(str, in_domain["resolution"]))
    # What `marvis predict` does with other frame sizes (marvis.training.checkpoint.network_resolution).
    resizing = (
        f"`marvis predict` resizes frames to {resolution} for the network"
        if network_resolution(FeatureSettings(**payload["feature_settings"]), payload) is not None
        else f"`marvis predict` runs the network at the frames' own size (this file records no training "
        f"resolution): pass `--resolution {resolution}` to run it at the size it trained at"
    )
    render = (data_config or {}).get("render", {})
    renders = f"{resolution} renders" + (
        f" (preset {render.get('preset')}, {render.get('samples')} samples)" if render else ""
    )
    evals = [
        f"marvis eval --checkpoint {out} --data {plan.dataset} --split {split} --scenes {','.join(scenes)}"
        for split, scenes in (("test", plan.seen_scenes), ("all", plan.unseen_scenes))
    ]
    per_scene = "".join(
        f"| {name} (unseen) | {_percent(metrics['iou'])} | {_percent(metrics['f1'])} |\n"
        for name, metrics in unseen["per_scene"].items()
    )
    config_block = (
        f"\nThe build's config (`job.json`):\n\n```json\n{json.dumps(data_config, indent=2)}\n```\n"
        if data_config
        else ""
    )
    lme = ", ".join(f"{w}x{w}" for w in config["lme_windows"]) or "none"
    train_pairs, val_pairs = (dataset.split_size(split, plan.seen_scenes)[0] for split in ("train", "val"))
    best_path = Path(config["out"]) / "best.pt"
    return f"""# MARVIS shipped model

`{out.name}`: {payload["architecture"]}, input {config["image"]} frame + LME windows {lme},
weights in float16 ({size:,} bytes). `marvis predict`, `marvis bench` and `marvis export` use it
when no `--checkpoint` is given; loading casts the weights to float32. Packed by `marvis pack` on
{datetime.now(UTC):%Y-%m-%d %H:%M} UTC.

## Data

- Dataset `{plan.dataset}`, made by `{generator.get("command", "unknown")}`
  (aquasim {generator.get("aquasim", "?")}, Blender {generator.get("blender", "?")}).
- sha256 of its manifest.json: `{dataset.manifest_sha256}`
- Scenes from `{plan.path}`: trained and validated on the seen scenes ({seen}); the unseen
  scenes ({held_out}) took no part in training or in choosing the checkpoint.
- Frames counted (cam0 frame pairs t-1, t at {resolution}): train {train_pairs},
  val {val_pairs}, in-domain test {in_domain["samples"]}, unseen {unseen["samples"]}.
{config_block}
## Training

- Training command: `{train_command(config)}`
- then: `marvis pack --checkpoint {best_path} --plan {plan.path} --out {out} --cache-dir {cache_dir}`
- Checkpoint: epoch {payload.get("epoch")} of {config["epochs"]}, chosen on validation IoU only (best.pt:
  val IoU {_percent(payload.get("best_val_iou"))}%{_train_iou(best)}).
- Code: marvis {payload.get("code_version")}, git commit {commit}.
- INT8 calibration (`marvis predict --runtime auto` or `--precision int8`): {calibration}, kept in
  `{calibration_frames_path(out).name}` beside this file (`marvis calibrate` writes them anew).

## Figures (`marvis eval` on this float16 file)

| split | IoU % | F1 % |
|---|---|---|
| in-domain test ({seen}) | {_percent(in_domain["overall"]["iou"])} | {_percent(in_domain["overall"]["f1"])} |
| unseen, all sequences ({held_out}) | {_percent(unseen["overall"]["iou"])} | {_percent(unseen["overall"]["f1"])} |
{per_scene}
Reproduce: `{evals[0]}` and `{evals[1]}`.

## Limits

- Trained on {renders} of {len(plan.seen_scenes)} scene families ({seen}); real cameras,
  other water and other scenes are untested. {resizing}.
- The unseen figure is from one training seed ({config["seed"]}) on {unseen["samples"]} frame pairs; the
  recipe's spread over seeds, where the plan's study has measured it, follows.
"""


def seeds_section(plan, dataset: DatasetIndex, checkpoint: Path, seed: int) -> str:
    """The card's last section: the rule that chose this file, and its recipe's seeds on the held-out looks, from
    above and from below, out of the study's results.json (`marvis results` writes it beside the plan) when that
    study scored this run on this dataset."""
    run_name = checkpoint.parent.parent.name  # OUT/RUN/seed_N/best.pt, as `marvis results` lays runs out
    summary = _study_run(plan, dataset, run_name)
    rule = (
        f"\n## Seeds and how this file was chosen\n\nSeed {seed} of the plan's run, fixed before training (`make "
        "weights` packs seed 0); its checkpoint is the epoch of best validation IoU on the seen looks' val split. "
        "No test or held-out figure took part in either choice.\n"
    )
    if summary is None or seed not in summary["seeds"]:
        return (
            f"{rule}\nThe recipe's spread over seeds is not on record for this dataset: `marvis results --config "
            f"{plan.path}` measures it and writes it beside the plan.\n"
        )
    looks = summary.get("unseen_per_look") or summary["unseen_per_scene"]
    rows = [("unseen, all sequences", summary["unseen"]["iou"])]
    rows += [(f"unseen, {look}", figures) for look, figures in looks.items()]
    rows += [(f"unseen, from {camera}", figures) for camera, figures in summary["unseen_per_camera"].items()]
    rows += [(f"unseen, {view}", figures) for view, figures in summary["unseen_per_view"].items()]
    seeds = summary["seeds"]
    header = [f"seed {s}" + (" (this file)" if s == seed else "") for s in seeds]
    lines = [
        "| held-out set | " + " | ".join(header) + " | mean ± std |",
        "|---|" + "---:|" * (len(seeds) + 1),
    ]
    for label, figures in rows:
        no_virtual = figures.get("virtual_pixels") == 0  # the floor from below: the share called virtual instead
        shown = figures["false_positive_rate"] if no_virtual else figures
        cells = [_percent(value) for value in shown["per_seed"]]
        spread = f"{_percent(shown['mean'])} ± {_percent(shown['std'])}"
        suffix = " (no virtual pixel: % called virtual)" if no_virtual else ""
        lines.append(f"| {label}{suffix} | " + " | ".join(cells) + f" | {spread} |")
    return (
        f"{rule}\nIoU % of each seed of `{summary['name']}` in `{study_files(plan).results}` (the same recipe and "
        f"dataset, scored by `marvis results` on the best-on-validation checkpoints):\n\n" + "\n".join(lines) + "\n"
    )


def _study_run(plan, dataset: DatasetIndex, run_name: str) -> dict | None:
    """The study's summary of run `run_name` when its results.json scored it on this very dataset."""
    try:
        study = json.loads(study_files(plan).results.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if study.get("dataset", {}).get("manifest_sha256") != dataset.manifest_sha256:
        return None
    return next((run for run in study.get("runs", []) if slug(run["name"]) == run_name), None)


def _percent(value) -> str:
    return "n/a" if value is None or math.isnan(value) else f"{100 * value:.2f}"


def _train_iou(row: dict) -> str:
    return f", train IoU {_percent(row['train_iou'])}% at that epoch" if "train_iou" in row else ""
