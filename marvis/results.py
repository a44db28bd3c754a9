"""`marvis results`: MARVIS, its ablations and the baselines through one loop, and the results table.

A plan file (configs/results.toml) names one dataset, the scene families to train on ("seen")
and those held out ("unseen"), training settings shared by every run, and the runs, each a set
of TrainConfig changes. Every run trains on the seen scenes' train split (validating on their val
split), and its best checkpoint is scored twice: in-domain on the seen scenes' test split, and
unseen-domain on every sequence of the unseen scenes, like the paper's synthetic and real columns.
Each run's outcome is written to OUT/NAME/result.json as soon as it is known, so a rerun skips the
finished runs and resumes an interrupted one; the Markdown table is rewritten after every run.
`retime` measures every finished run's speed again (for an idle machine, after a shared one).
"""

import json
import os
import platform
import re
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import cv2
import numpy as np
import torch

from marvis import __version__
from marvis.bench import CPU, synthetic_sequence, time_pipeline
from marvis.checkpoint import load_model, read_checkpoint
from marvis.data import parse_resolution, read_manifest
from marvis.errors import MarvisError
from marvis.evaluate import evaluate
from marvis.files import atomic_path, write_text
from marvis.flow import DISFlow
from marvis.lme import LocalMotionEntropy
from marvis.model import count_parameters
from marvis.train import TrainConfig, read_toml, train

PLAN_KEYS = {"dataset", "seen_scenes", "unseen_scenes", "fps_resolution", "fps_frames", "train", "run"}
RUN_KEYS = {"name", "group"}  # besides TrainConfig fields
# Set by the plan for every run: a run may not change them.
PLAN_OWNED = {"data", "scenes", "out", "cache_dir", "resume", "progress"}


@dataclass(frozen=True)
class ResultsPlan:
    path: Path
    dataset: str
    seen_scenes: tuple[str, ...]
    unseen_scenes: tuple[str, ...]
    train: dict
    runs: tuple[dict, ...]  # each: name, group, and TrainConfig changes
    fps_resolution: tuple[int, int] = (960, 540)
    fps_frames: int = 6

    def config(self, run: dict, out: Path) -> TrainConfig:
        changes = {key: value for key, value in run.items() if key not in RUN_KEYS}
        return TrainConfig(
            **{**self.train, **changes},
            data=(self.dataset,),
            scenes=self.seen_scenes,
            out=str(out / slug(run["name"])),
            cache_dir=str(out / "feature_cache"),
            progress=False,
        )


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def read_plan(path: str | Path) -> ResultsPlan:
    """The plan, checked: known keys, distinct run names, disjoint scene sets, valid TrainConfigs."""
    path = Path(path)
    values = read_toml(path, "results plan")
    unknown = sorted(set(values) - PLAN_KEYS)
    if unknown:
        raise MarvisError(f"{path}: unknown keys {unknown}; known: {sorted(PLAN_KEYS)}")
    missing = sorted({"dataset", "seen_scenes", "unseen_scenes", "run"} - set(values))
    if missing:
        raise MarvisError(f"{path}: missing {missing}")
    train_fields = {f.name for f in fields(TrainConfig)}
    for where, table, allowed in [("[train]", values.get("train", {}), train_fields - PLAN_OWNED)] + [
        (f"[[run]] {run.get('name')!r}", run, (train_fields - PLAN_OWNED) | RUN_KEYS) for run in values["run"]
    ]:
        bad = sorted(set(table) - allowed)
        if bad:
            raise MarvisError(f"{path}: {where} sets {bad}; allowed: TrainConfig fields except {sorted(PLAN_OWNED)}")
    names = [run.get("name") for run in values["run"]]
    if any(not isinstance(name, str) or not name for name in names) or len({slug(n) for n in names}) != len(names):
        raise MarvisError(f"{path}: every [[run]] needs a distinct name, got {names}")
    seen, unseen = tuple(values["seen_scenes"]), tuple(values["unseen_scenes"])
    if not seen or not unseen or set(seen) & set(unseen):
        raise MarvisError(f"{path}: seen_scenes and unseen_scenes must be non-empty and disjoint, got {seen}, {unseen}")
    plan = ResultsPlan(
        path=path,
        dataset=values["dataset"],
        seen_scenes=seen,
        unseen_scenes=unseen,
        train=values.get("train", {}),
        runs=tuple({"group": "", **run} for run in values["run"]),
        fps_resolution=parse_resolution(values.get("fps_resolution", "960x540")),
        fps_frames=int(values.get("fps_frames", 6)),
    )
    for run in plan.runs:
        plan.config(run, Path("runs/results"))  # every run's settings are valid before anything starts
    return plan


def cpu_fps(network, settings, width: int, height: int, frames: int) -> dict:
    """Milliseconds per frame on one CPU thread, eager float32: flow + LME (when the model uses them) + network."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cv2_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        lme = LocalMotionEntropy(windows=settings.lme_windows) if settings.lme_windows else None
        network = network.eval().to(memory_format=torch.channels_last)
        sequence = synthetic_sequence(frames, width, height)
        timed = [
            # The first pass is a warm-up (oneDNN builds its kernels, buffers are allocated): not reported.
            time_pipeline(DISFlow(settings.dis_preset), lme, network, pairs, CPU, image_channels=settings.image_channels)
            for pairs in (sequence[:2], sequence)
        ]
        times = timed[-1]
    finally:
        torch.set_num_threads(threads)
        cv2.setNumThreads(cv2_threads)
    return {"total_ms": times["total"], "network_ms": times["network"], "fps": 1000 / times["total"]}


def _write_json(path: Path, value) -> None:
    write_text(path, json.dumps(value, indent=2) + "\n")


def _finite(report: dict) -> dict:
    return {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in report.items()}


def run_one(plan: ResultsPlan, run: dict, out: Path, device: str, retime: bool = False) -> dict:
    """Train (or resume) one run, score it in-domain and unseen-domain, time it; result.json holds the outcome."""
    config = plan.config(run, out)
    run_dir = Path(config.out)
    result_path = run_dir / "result.json"
    wanted = json.loads(json.dumps(asdict(config)))
    if result_path.is_file():
        result = json.loads(result_path.read_text())
        if result.get("train_config") == wanted:
            if retime:
                network, settings, _ = load_model(run_dir / "best.pt")
                result["cpu"] = cpu_fps(network, settings, *plan.fps_resolution, plan.fps_frames)
                _write_json(result_path, result)
            return result
    last = run_dir / "last.pt"
    started = time.perf_counter()
    if not last.is_file() or read_checkpoint(last)["epoch"] < config.epochs:
        train(TrainConfig(**{**asdict(config), "resume": last.is_file(), "device": device}))
    best = run_dir / "best.pt"
    scoring = {
        "cache_dir": config.cache_dir,
        "batch_size": config.batch_size,
        "workers": config.workers,
        "device": device,
    }
    in_domain = evaluate(best, [plan.dataset], "test", scenes=plan.seen_scenes, **scoring)
    unseen = evaluate(best, [plan.dataset], "all", scenes=plan.unseen_scenes, **scoring)
    network, settings, payload = load_model(best)
    result = {
        "name": run["name"],
        "group": run["group"],
        "architecture": payload["architecture"],
        "input": _describe_input(settings),
        "egc_weight": config.egc_weight,
        "parameters": count_parameters(network),
        "best_epoch": payload["epoch"],
        "epochs": config.epochs,
        "train_seconds": sum(row["epoch_s"] for row in payload["history"]),
        "in_domain": _finite(in_domain["overall"]),
        "in_domain_samples": in_domain["samples"],
        "unseen": _finite(unseen["overall"]),
        "unseen_samples": unseen["samples"],
        "unseen_per_scene": {name: _finite(m) for name, m in unseen["per_scene"].items()},
        "cpu": cpu_fps(network, settings, *plan.fps_resolution, plan.fps_frames),
        "train_config": wanted,
        "wall_seconds": time.perf_counter() - started,
    }
    _write_json(result_path, result)
    return result


def _describe_input(settings) -> str:
    parts = [settings.image]
    if settings.lme_windows:
        windows = ",".join(f"{w}x{w}" for w in settings.lme_windows)
        parts.append(f"LME {windows}" + (" (GT flow)" if settings.flow == "ground_truth" else ""))
    return " + ".join(parts)


def run_results(plan: ResultsPlan, out: Path, doc: Path, device: str = "cpu", retime: bool = False) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    dataset = read_manifest(plan.dataset)  # refuses a missing or foreign dataset before any training
    results, started = [], time.perf_counter()
    for index, run in enumerate(plan.runs, start=1):
        print(f"[{index}/{len(plan.runs)}] {run['name']}", file=sys.stderr, flush=True)
        result = run_one(plan, run, out, device, retime)
        results.append(result)
        elapsed = time.perf_counter() - started
        remaining = elapsed / index * (len(plan.runs) - index)
        print(
            f"[{index}/{len(plan.runs)}] {run['name']}: in-domain IoU {_pct(result['in_domain']['iou'])}, "
            f"unseen IoU {_pct(result['unseen']['iou'])}, {result['cpu']['fps']:.2f} FPS; "
            f"elapsed {elapsed / 60:.0f} min, about {remaining / 60:.0f} min left",
            file=sys.stderr,
            flush=True,
        )
        write_report(plan, dataset.manifest_sha256, results, doc)
    _write_json(out / "results.json", results)
    return results


def _pct(value) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def write_report(plan: ResultsPlan, manifest_sha256: str, results: list[dict], doc: Path) -> None:
    """docs/results.md: the table, what produced it, and a bar chart beside it."""
    doc.parent.mkdir(parents=True, exist_ok=True)
    chart = doc.parent / "images" / "results.png"
    _plot(results, chart)
    first = results[0]
    header = (
        "| Model | Group | Input | EGC | Params | CPU FPS 960x540 | In-domain IoU | In-domain F1 "
        "| Unseen IoU | Unseen F1 | Best epoch | Train min |\n"
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"
    )
    rows = [
        f"| {r['name']} | {r['group']} | {r['input']} | {'yes' if r['egc_weight'] > 0 else 'no'} "
        f"| {r['parameters'] / 1e6:.2f}M | {r['cpu']['fps']:.2f} | {_pct(r['in_domain']['iou'])} "
        f"| {_pct(r['in_domain']['f1'])} | {_pct(r['unseen']['iou'])} | {_pct(r['unseen']['f1'])} "
        f"| {r['best_epoch']}/{r['epochs']} | {r['train_seconds'] / 60:.1f} |"
        for r in results
    ]
    shared = ", ".join(f"{k} = {v}" for k, v in sorted(plan.train.items()))
    scenes = sorted({scene for r in results for scene in r["unseen_per_scene"]})
    per_scene = "\n".join(
        [
            "| Model | " + " | ".join(f"{scene} IoU" for scene in scenes) + " |",
            "|---|" + "---:|" * len(scenes),
            *(
                f"| {r['name']} | " + " | ".join(_pct(r["unseen_per_scene"][scene]["iou"]) for scene in scenes) + " |"
                for r in results
            ),
        ]
    )
    text = f"""# Results: MARVIS, ablations and baselines

Written by `marvis results --config {plan.path}` (`make results`); every number below comes from
the runs under the plan's output directory, and a rerun skips finished runs.

- **Data**: `{plan.dataset}` (manifest sha256 `{manifest_sha256[:16]}`), from `make dataset`
  (configs/dataset/default.toml). Every model trains on the train split of
  **{", ".join(plan.seen_scenes)}** and is validated on their val split; the best epoch by val IoU is scored
  **in-domain** on their test split ({first["in_domain_samples"]} frames) and **unseen-domain** on every
  sequence of **{", ".join(plan.unseen_scenes)}** ({first["unseen_samples"]} frames), scenes that differ in
  light, water colour, turbidity and objects and that no model saw in training.
- **Training** (shared by all runs): {shared}; otherwise the paper's defaults (AdamW 1e-3, ExponentialLR 0.9,
  0.8 BCE + 0.1 Dice + 0.1 EGC where EGC is on). Baselines come from segmentation_models_pytorch with a
  ResNet-18 encoder and `encoder_weights=None`: no weights can be downloaded here, so they train from scratch
  like MARVIS.
- **Metrics**: IoU and F1 of the virtual class in percent, micro over pixels (`marvis eval`).
- **Speed**: frames per second on one CPU thread at {plan.fps_resolution[0]}x{plan.fps_resolution[1]},
  eager float32, median of {plan.fps_frames - 1} frames, for the whole pipeline each model needs (DIS flow
  and LME included for the models that use them), timed in thread CPU time.
- **Hardware**: {_cpu_name()}, {os.cpu_count()} cores, no GPU; torch {torch.__version__}, marvis {__version__}.

{header}
{chr(10).join(rows)}

![In-domain and unseen-domain IoU of every run](images/{chart.name})

Unseen domain by scene:

{per_scene}

This is a small-scale reproduction (see the data and training lines above) with small test splits.
{_seed_spread(results)}"Train min" is wall time under whatever else the machine ran at the time. The paper's Table III
(960x540, 3012 pairs, real-world unseen domain) reports MARVIS 94.08 / 78.56 IoU (synthetic / real)
against 89.02 / 68.68 for DeepLabv3, the best baseline on real images.
"""
    write_text(doc, text)


def _seed_spread(results: list[dict]) -> str:
    """Sentences on runs that differ only in their seed: the yardstick for every other difference.

    An undefined IoU (no virtual pixel predicted nor present) is said to be undefined, never counted as 0.
    """
    groups = {}
    for r in results:
        key = json.dumps({k: v for k, v in r["train_config"].items() if k not in ("seed", "out")}, sort_keys=True)
        groups.setdefault(key, []).append(r)
    lines = []
    for runs in groups.values():
        if len(runs) < 2:
            continue
        fps = [r["cpu"]["fps"] for r in runs]
        lines.append(
            f"Runs that differ only in their seed ({', '.join(r['name'] for r in runs)}) span "
            f"{_span([r['in_domain']['iou'] for r in runs], 'in-domain IoU', mean=False)}, "
            f"{_span([r['unseen']['iou'] for r in runs], 'unseen IoU', mean=True)} and "
            f"{min(fps):.2f} to {max(fps):.2f} FPS for the same network: differences smaller than that say nothing."
        )
    return "".join(line + "\n" for line in lines)


def _span(values: list[float | None], what: str, mean: bool) -> str:
    """'a to b WHAT' in percent over the defined values, saying how many runs left it undefined."""
    defined = [100 * v for v in values if v is not None]
    if not defined:
        return f"an undefined {what} in every run"
    text = f"{min(defined):.2f} to {max(defined):.2f} {what}"
    notes = ([f"mean {np.mean(defined):.2f}"] if mean else []) + (
        [f"undefined in {len(values) - len(defined)} of {len(values)} runs"] if len(defined) < len(values) else [])
    return text + (f" ({', '.join(notes)})" if notes else "")


def _plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    names = [r["name"] for r in results]
    position = np.arange(len(results))
    figure, axes = plt.subplots(figsize=(max(6, 0.6 * len(results) + 2), 4))
    for offset, key, label in ((-0.2, "in_domain", "in-domain"), (0.2, "unseen", "unseen domain")):
        values = [r[key]["iou"] for r in results]
        # An undefined IoU gets no bar (NaN) and says so, rather than a bar at 0 that reads as a score.
        bars = axes.bar(position + offset, [np.nan if v is None else 100 * v for v in values], width=0.4, label=label)
        for bar, value in zip(bars, values, strict=True):
            if value is None:
                axes.text(bar.get_x() + bar.get_width() / 2, 2, "undefined", rotation=90, ha="center", va="bottom",
                          fontsize=8)
    axes.set_xticks(position, names, rotation=45, ha="right")
    axes.set(ylabel="IoU of the virtual class (%)", ylim=(0, 100))
    axes.grid(axis="y", alpha=0.3)
    axes.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=100)
    plt.close(figure)
