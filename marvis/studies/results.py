"""`marvis results`: a study's runs (MARVIS, its ablations, the baselines) through one loop, and its report.

A study is a folder, studies/NAME/: its plan (plan.toml) names one dataset and the config that builds it, the
scene families to train on ("seen") and those held out ("unseen"), training settings shared by every run, the
seeds, the runs directory, and the runs, each a set of TrainConfig changes. Every run is trained once per seed
on the seen scenes' train split (validating on their val split), and each seed's best checkpoint is scored
twice: in-domain on the seen scenes' test split, and unseen-domain on every sequence of the unseen scenes, like
the paper's synthetic and real columns. Each seed's outcome is written to OUT/NAME/seed_N/result.json as soon
as it is known, so a rerun skips the finished seeds and resumes an interrupted one; the Markdown report
(README.md beside the plan), its chart (iou.png) and results.json (every figure, with the command, the code's
git commit, the machine and the date that made them) are rewritten after every seed. A figure is the mean and
standard deviation over seeds with a 95% bootstrap interval over test sequences, and runs are compared with a
reference run on the same resampled sequences, so that a difference is only called one when the test set cannot
explain it.
`retime` measures every finished run's speed again (for an idle machine, after a shared one).
Besides the main figures, a plan can ask for other scorings of the same trainings: the last epoch's
checkpoint (`score_last`), and the best one at other resolutions (`scale_resolutions`), with the LME
windows fixed in pixels and scaled with the width; they are added to finished runs without retraining.
"""

import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field, fields
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np
import torch

from marvis import __version__
from marvis.config import read_toml
from marvis.data.features import FeatureExtractor
from marvis.data.manifest import DatasetIndex, parse_resolution, read_manifest
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.bench import CPU, time_pipeline
from marvis.errors import MarvisError
from marvis.files import atomic_path, write_text
from marvis.nn.model import count_parameters
from marvis.studies.selection import add_leave_one_look_out, last_epoch_val_iou, selection, selection_section
from marvis.training.checkpoint import load_model, read_checkpoint
from marvis.training.evaluate import evaluate, finite
from marvis.training.train import TrainConfig, train

PLAN_KEYS = {
    "dataset", "seen_scenes", "unseen_scenes", "fps_resolution", "fps_frames", "seeds", "reference", "train", "run",
    "note", "score_last", "scale_resolutions", "dataset_config", "out", "leave_one_look_out",
}  # fmt: skip
RUN_KEYS = {"name", "group"}  # besides TrainConfig fields
# Set by the plan for every run: a run may not change them.
PLAN_OWNED = {"data", "scenes", "out", "cache_dir", "resume", "progress"}
COUNT_KEYS = ("true_positive", "false_positive", "false_negative", "true_negative")
# The bootstrap over test sequences: fixed, so that the report is reproducible from the result files.
RESAMPLES = 2000
BOOTSTRAP_SEED = 0
LEVEL = 0.95
#: A study's outputs, beside its report (studies/NAME/README.md): the chart and the machine-readable figures.
FIGURE_NAME = "iou.png"
RESULTS_NAME = "results.json"
#: The wave-height bins of the breakdowns: name and upper bound of the significant wave height in metres
#: (glassy water mirrors; from calm on the surface breaks reflections up).
WAVE_BINS = (("glassy <2 cm", 0.02), ("calm 2-10 cm", 0.10), ("moderate 10-40 cm", 0.40), ("rough >=40 cm", math.inf))
#: The viewpoint bins: camera placement, then name and upper bound of the rig's mean pitch in degrees (above:
#: 0 at the horizon, positive down; below: negative up at the surface, positive down at the floor, where a
#: view may hold no virtual pixel at all).
VIEW_BINS = {
    "above": (("above, horizon <25 deg", 25.0), ("above, down >=25 deg", math.inf)),
    "below": (("below, up <-15 deg", -15.0), ("below, ahead ±15 deg", 15.0), ("below, down >15 deg", math.inf)),
    "hull": (("hull, up <-10 deg", -10.0), ("hull, ahead >=-10 deg", math.inf)),  # the paper's view: 25 up, 10 down
}
#: The camera-depth bins (below the water): name and upper bound of the cameras' depth under the mean surface.
DEPTH_BINS = (("depth <0.2 m", 0.2), ("depth 0.2-0.6 m", 0.6), ("depth 0.6-2 m", 2.0), ("depth >=2 m", math.inf))
#: The pitch bins of views under a hull (hull_pitch_deg: negative up at the surface; the paper's GoPros looked
#: ahead, so the bins are finer than VIEW_BINS' two).
HULL_PITCH_BINS = (
    ("up >=15 deg", -15.0), ("up 5-15 deg", -5.0), ("level ±5 deg", 5.0), ("down >5 deg", math.inf),
)  # fmt: skip
#: The breakdowns of views under a hull alone: name and how a per-sequence row is grouped.
HULL_GROUPINGS = (
    ("pitch", lambda row: _pitch_bin(row.get("pitch_deg"))),
    ("depth", lambda row: depth_bin(row)),
    ("water", lambda row: row.get("water_type", "unknown")),
    ("waves", lambda row: wave_bin(row.get("wave_height_m"))),
)


@dataclass(frozen=True)
class ResultsPlan:
    path: Path
    dataset: str
    seen_scenes: tuple[str, ...]
    unseen_scenes: tuple[str, ...]
    train: dict
    runs: tuple[dict, ...]  # each: name, group, and TrainConfig changes
    out: Path  # the runs directory, OUT/NAME/seed_N: several plans may share one, and so their runs
    dataset_config: str = ""  # the aquasim dataset config that builds `dataset` (configs/dataset/*.toml)
    seeds: tuple[int, ...] = (TrainConfig.seed,)  # every run's, unless the run sets its own seed
    reference: str = ""  # the run every other is compared with; "" = the first
    fps_resolution: tuple[int, int] = (960, 540)
    fps_frames: int = 6
    note: str = ""  # printed under the report's data line: what is held out, and why
    score_last: bool = False  # also score each seed's last epoch (what choosing the best epoch by val is worth)
    scale_resolutions: tuple[tuple[int, int], ...] = ()  # also score the best epoch at these (width, height)
    # Also train each run once per look held out (marvis/studies/selection.py): each a seen scene or a family of
    # them held out together; () for none.
    leave_one_look_out: tuple[tuple[str, ...], ...] = ()

    def seeds_of(self, run: dict) -> tuple[int, ...]:
        return (run["seed"],) if "seed" in run else self.seeds

    def reference_name(self) -> str:
        return self.reference or self.runs[0]["name"]

    def config(self, run: dict, out: Path, seed: int) -> TrainConfig:
        changes = {key: value for key, value in run.items() if key not in RUN_KEYS}
        return TrainConfig(
            **{**self.train, **changes, "seed": seed},
            data=(self.dataset,),
            scenes=self.seen_scenes,
            out=str(out / slug(run["name"]) / f"seed_{seed}"),
            cache_dir=str(out / "feature_cache"),
            progress=False,
        )


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def read_plan(path: str | Path) -> ResultsPlan:
    """The plan, checked: known keys, distinct run names, disjoint scene sets, seeds, valid TrainConfigs."""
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
        if "seeds" in values and "seed" in table:
            raise MarvisError(f"{path}: {where} sets seed and the plan sets seeds; give the seeds in one place only")
    names = [run.get("name") for run in values["run"]]
    if any(not isinstance(name, str) or not name for name in names) or len({slug(n) for n in names}) != len(names):
        raise MarvisError(f"{path}: every [[run]] needs a distinct name, got {names}")
    seen, unseen = tuple(values["seen_scenes"]), tuple(values["unseen_scenes"])
    if not seen or not unseen or set(seen) & set(unseen):
        raise MarvisError(f"{path}: seen_scenes and unseen_scenes must be non-empty and disjoint, got {seen}, {unseen}")
    seeds = values.get("seeds", [values.get("train", {}).get("seed", TrainConfig.seed)])
    if (
        not isinstance(seeds, list)
        or not seeds
        or any(not isinstance(seed, int) or isinstance(seed, bool) or seed < 0 for seed in seeds)
        or len(set(seeds)) != len(seeds)
    ):
        raise MarvisError(f"{path}: seeds must be a non-empty list of distinct integers >= 0, got {seeds!r}")
    reference = values.get("reference", "")
    if not isinstance(values.get("score_last", False), bool):
        raise MarvisError(f"{path}: score_last must be true or false, got {values['score_last']!r}")
    looks = held_out_looks(path, values.get("leave_one_look_out", False), seen)
    resolutions = values.get("scale_resolutions", [])
    if not isinstance(resolutions, list) or not all(isinstance(text, str) for text in resolutions):
        raise MarvisError(f"{path}: scale_resolutions must be a list of WIDTHxHEIGHT strings, got {resolutions!r}")
    for key, what in (("note", "a paragraph of the report"), ("out", "the runs directory"),
                      ("dataset_config", "the path of the aquasim dataset config that builds `dataset`")):  # fmt: skip
        if not isinstance(values.get(key, ""), str):
            raise MarvisError(f"{path}: {key} must be a string ({what}), got {values[key]!r}")
    if reference and reference not in names:
        raise MarvisError(f"{path}: reference = {reference!r} names no [[run]]; runs: {names}")
    plan = ResultsPlan(
        path=path,
        dataset=values["dataset"],
        seen_scenes=seen,
        unseen_scenes=unseen,
        train={key: value for key, value in values.get("train", {}).items() if key != "seed"},
        runs=tuple({"group": "", **run} for run in values["run"]),
        out=Path(values.get("out") or f"runs/{path.parent.name}"),
        dataset_config=values.get("dataset_config", ""),
        seeds=tuple(seeds),
        reference=reference,
        fps_resolution=parse_resolution(values.get("fps_resolution", "960x540")),
        fps_frames=int(values.get("fps_frames", 6)),
        note=values.get("note", ""),
        score_last=values.get("score_last", False),
        scale_resolutions=tuple(parse_resolution(text, "scale_resolutions") for text in resolutions),
        leave_one_look_out=looks,
    )
    for run in plan.runs:  # every run's settings are valid before anything starts
        try:
            for seed in plan.seeds_of(run):
                plan.config(run, plan.out, seed)
        except MarvisError as exc:
            raise MarvisError(f"{path}: [[run]] {run['name']!r}: {exc}") from None
    return plan


def held_out_looks(path: Path, value, seen: tuple[str, ...]) -> tuple[tuple[str, ...], ...]:
    """A plan's leave_one_look_out: false (none), true (each seen scene alone) or a list of families, lists of
    seen scenes held out together, that share out every seen scene once (a look and its Jerlov twin are one
    domain: holding out one while training on the other tests nothing new)."""
    if value is False:
        return ()
    if value is True:
        looks = tuple((scene,) for scene in seen)
    elif isinstance(value, list) and all(isinstance(g, list) and all(isinstance(x, str) for x in g) for g in value):
        looks = tuple(tuple(group) for group in value if group)
    else:
        raise MarvisError(f"{path}: leave_one_look_out must be true, false or a list of lists of seen scenes")
    flat = [scene for look in looks for scene in look]
    if sorted(flat) != sorted(seen) or len(looks) < 2:
        raise MarvisError(
            f"{path}: leave_one_look_out must share out the seen_scenes {list(seen)} into two or more looks, each "
            f"scene once; got {[list(look) for look in looks]}"
        )
    return looks


def cpu_fps(network, settings, width: int, height: int, frames: int) -> dict:
    """Milliseconds per frame on one CPU thread, eager float32: flow + LME and cues (when the model uses them) +
    network."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cv2_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        lme, flow = settings.make_lme(), settings.make_flow_front_end()
        cues = FeatureExtractor(settings).motion_cues if settings.cues else None
        network = network.eval().to(memory_format=torch.channels_last)
        sequence = synthetic_sequence(frames, width, height)
        timed = [
            # The first pass is a warm-up (oneDNN builds its kernels, buffers are allocated): not reported.
            time_pipeline(flow, lme, network, pairs, CPU, image_channels=settings.image_channels, cues=cues)
            for pairs in (sequence[:2], sequence)
        ]
        times = timed[-1]
    finally:
        torch.set_num_threads(threads)
        cv2.setNumThreads(cv2_threads)
    return {"total_ms": times["total"], "network_ms": times["network"], "fps": 1000 / times["total"]}


def _write_json(path: Path, value) -> None:
    write_text(path, json.dumps(value, indent=2) + "\n")


def run_one(
    plan: ResultsPlan,
    run: dict,
    seed: int,
    out: Path,
    device: str,
    retime: bool = False,
    dataset: DatasetIndex | None = None,
) -> dict:
    """Train (or resume) one run with one seed, score it in-domain and unseen-domain with every test sequence's
    pixel counts, time it; result.json holds the outcome. A finished run trained on another build of `dataset`
    (another manifest or scene.json files) is refused, not reported under the new build's name."""
    config = plan.config(run, out, seed)
    run_dir = Path(config.out)
    result_path = run_dir / "result.json"
    wanted = json.loads(json.dumps(asdict(config)))
    if result_path.is_file():
        result = json.loads(result_path.read_text())
        if same_train_config(result.get("train_config"), wanted):
            _check_same_build(result, run_dir, dataset)
            if retime:
                network, settings, _ = load_model(run_dir / "best.pt")
                result["cpu"] = cpu_fps(network, settings, *plan.fps_resolution, plan.fps_frames)
            added = [_add_other_scorings(plan, config, run_dir, result, device)]
            added.append(_add_selection_signals(plan, config, run_dir, result, device))
            if retime or any(added):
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
    result = finite(
        {
            "name": run["name"],
            "group": run["group"],
            "seed": seed,
            "architecture": payload["architecture"],
            "input": _describe_input(settings),
            "egc_weight": config.egc_weight,
            "parameters": count_parameters(network),
            "best_epoch": payload["epoch"],
            "val_iou": payload["best_val_iou"],
            "epochs": config.epochs,
            # Every epoch's, from the last checkpoint: the best one's history stops at its own epoch.
            "train_seconds": sum(row["epoch_s"] for row in read_checkpoint(last)["history"]),
            **{
                f"{part}{suffix}": report[key]
                for part, report in (("in_domain", in_domain), ("unseen", unseen))
                for suffix, key in (
                    ("", "overall"),
                    ("_samples", "samples"),
                    ("_per_scene", "per_scene"),
                    ("_per_camera", "per_camera"),
                    ("_per_sequence", "per_sequence"),
                )
            },
            "cpu": cpu_fps(network, settings, *plan.fps_resolution, plan.fps_frames),
            "train_config": wanted,
            "dataset_manifest_sha256": payload["dataset_manifest_sha256"],
            "dataset_build_sha256": payload["dataset_build_sha256"],
            "wall_seconds": time.perf_counter() - started,
        }
    )
    _add_other_scorings(plan, config, run_dir, result, device)
    _write_json(result_path, result)  # the run's own figures are safe before any fold trains
    if _add_selection_signals(plan, config, run_dir, result, device):
        _write_json(result_path, result)
    return result


def _add_selection_signals(plan: ResultsPlan, config: TrainConfig, run_dir: Path, result: dict, device: str) -> bool:
    """Adds what result.json lacks of the selection signals (marvis/studies/selection.py): the last epoch's val IoU,
    and, where the plan asks, the leave-one-look-out folds; whether anything was added."""
    added = "last_val_iou" not in result
    if added:
        result["last_val_iou"] = last_epoch_val_iou(run_dir)
    if plan.leave_one_look_out:
        added |= add_leave_one_look_out(config, plan.dataset, result, device, plan.leave_one_look_out)
    return added


def _check_same_build(result: dict, run_dir: Path, dataset: DatasetIndex | None) -> None:
    """Refuse a finished run whose training data was another build of the plan's dataset: its manifest or, where
    result.json or best.pt records it, its build hash (manifest and scene.json files) differs. Runs from before
    the build hash can only be checked by their manifest."""
    if dataset is None:
        return
    recorded = result if "dataset_manifest_sha256" in result else read_checkpoint(run_dir / "best.pt")
    manifest, build = recorded["dataset_manifest_sha256"], recorded.get("dataset_build_sha256")
    if list(manifest) != [dataset.manifest_sha256] or (build is not None and list(build) != [dataset.build_sha256]):
        what = "manifest differs" if list(manifest) != [dataset.manifest_sha256] else "scene.json files differ"
        raise MarvisError(
            f"{run_dir} was trained on another build of {dataset.root} (its {what}); give this plan "
            "another `out` (or --out), or move the old runs away to retrain them"
        )


def same_train_config(saved: dict | None, wanted: dict) -> bool:
    """Whether a result.json's training settings are `wanted`; a field it predates counts as its default."""
    if saved is None:
        return False
    defaults = json.loads(json.dumps({f.name: f.default for f in fields(TrainConfig)}))
    return {**{name: defaults[name] for name in wanted if name not in saved}, **saved} == wanted


def other_scorings(plan: ResultsPlan, trained_resolution: tuple[int, int], uses_lme: bool) -> dict[str, dict]:
    """The plan's other scorings of one run: label -> evaluate() arguments (checkpoint file name included)."""
    scorings = {"last epoch": {"file": "last.pt"}} if plan.score_last else {}
    for width, height in plan.scale_resolutions:
        if (width, height) == tuple(trained_resolution):
            continue  # the main figures
        scorings[f"{width}x{height}"] = {"file": "best.pt", "resolution": (width, height)}
        if uses_lme:
            scorings[f"{width}x{height}, LME scaled"] = {
                "file": "best.pt", "resolution": (width, height), "scale_lme_windows": True,
            }  # fmt: skip
    return scorings


def _add_other_scorings(plan: ResultsPlan, config: TrainConfig, run_dir: Path, result: dict, device: str) -> bool:
    """Scores what result["other"] lacks of the plan's other scorings; whether anything was added."""
    if not plan.score_last and not plan.scale_resolutions:
        return False  # nothing to read the checkpoint for
    payload = read_checkpoint(run_dir / "best.pt")
    trained = payload.get("trained_resolution")
    if trained is None:
        return False  # a checkpoint from before trained_resolution: only its main figures
    wanted = other_scorings(plan, trained, bool(payload["feature_settings"]["lme_windows"]))
    missing = {label: scoring for label, scoring in wanted.items() if label not in result.get("other", {})}
    for label, scoring in missing.items():
        arguments = {key: value for key, value in scoring.items() if key != "file"}
        common = {"cache_dir": config.cache_dir, "batch_size": config.batch_size, "workers": config.workers,
                  "device": device, **arguments}  # fmt: skip
        checkpoint = run_dir / scoring["file"]
        reports = {
            "in_domain": evaluate(checkpoint, [plan.dataset], "test", scenes=plan.seen_scenes, **common),
            "unseen": evaluate(checkpoint, [plan.dataset], "all", scenes=plan.unseen_scenes, **common),
        }
        result.setdefault("other", {})[label] = finite(
            {
                "epoch": reports["unseen"]["epoch"],
                "resolution": reports["unseen"]["resolution"],
                "lme_windows": reports["unseen"]["lme_windows"],
                **{part: report["overall"] for part, report in reports.items()},
                **{f"{part}_per_sequence": report["per_sequence"] for part, report in reports.items()},
            }
        )
    return bool(missing)


def _describe_input(settings) -> str:
    parts = [settings.image]
    if settings.lme_windows:
        windows = ",".join(f"{w}x{w}" for w in settings.lme_windows)
        parts.append(f"LME {windows}" + (" (GT flow)" if settings.flow == "ground_truth" else ""))
    parts += [cue.replace("_", " ") for cue in settings.cues]
    return " + ".join(parts)


@dataclass(frozen=True)
class StudyFiles:
    """A study's outputs, side by side: the report, its chart, and results.json, the figures as data."""

    report: Path

    @property
    def figure(self) -> Path:
        return self.report.with_name(FIGURE_NAME)

    @property
    def results(self) -> Path:
        return self.report.with_name(RESULTS_NAME)


def study_files(plan: ResultsPlan, doc: Path | None = None) -> StudyFiles:
    """The report `doc`, by default README.md beside the plan (studies/NAME/README.md), and its neighbours."""
    return StudyFiles(Path(doc) if doc is not None else plan.path.with_name("README.md"))


@dataclass(frozen=True)
class DatasetRecord:
    """What a report says of the plan's dataset: its hashes, the command that built it, the seen splits' sizes."""

    manifest_sha256: str
    build_sha256: str = ""
    command: str = ""
    split_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)  # split: (frame pairs, sequences)

    @classmethod
    def of(cls, plan: ResultsPlan, dataset: DatasetIndex) -> "DatasetRecord":
        sizes = {split: dataset.split_size(split, plan.seen_scenes) for split in ("train", "val")}
        return cls(dataset.manifest_sha256, dataset.build_sha256, dataset.command, sizes)


def run_results(
    plan: ResultsPlan, out: Path | None, files: StudyFiles, device: str = "cpu", retime: bool = False
) -> list[dict]:
    """Every run once per seed, seed by seed (every run's first seed, then every run's second, ...), so that an
    interrupted plan has a row for every run; the study's files are rewritten after each. out: the runs
    directory, by default the plan's. Returns summarize()'s rows."""
    out = Path(out) if out is not None else plan.out
    out.mkdir(parents=True, exist_ok=True)
    dataset = read_manifest(plan.dataset)  # refuses a missing or foreign dataset before any training
    rounds = max(len(plan.seeds_of(run)) for run in plan.runs)
    jobs = [(run, plan.seeds_of(run)[k]) for k in range(rounds) for run in plan.runs if k < len(plan.seeds_of(run))]
    done = {run["name"]: [] for run in plan.runs}
    data = DatasetRecord.of(plan, dataset)
    command = study_command(plan, out, files, device, retime)
    started = time.perf_counter()
    for index, (run, seed) in enumerate(jobs, start=1):
        label = f"[{index}/{len(jobs)}] {run['name']} seed {seed}"
        print(label, file=sys.stderr, flush=True)
        result = run_one(plan, run, seed, out, device, retime, dataset)
        done[run["name"]].append(result)
        elapsed = time.perf_counter() - started
        remaining = elapsed / index * (len(jobs) - index)
        print(
            f"{label}: in-domain IoU {_pct(result['in_domain']['iou'])}, unseen IoU {_pct(result['unseen']['iou'])}, "
            f"{result['cpu']['fps']:.2f} FPS; elapsed {elapsed / 60:.0f} min, about {remaining / 60:.0f} min left",
            file=sys.stderr,
            flush=True,
        )
        summaries = summarize(plan, [seeds for seeds in done.values() if seeds])
        record = made_by(command, device, own_files=(files.report, files.figure, files.results))
        write_report(plan, summaries, files.report, data, record)
        write_results(plan, summaries, files.results, data, record)
    return summaries


def study_command(plan: ResultsPlan, out: Path, files: StudyFiles, device: str, retime: bool) -> str:
    """The `marvis results` command that gives these figures: options only where they differ from the plan's."""
    words = ["marvis", "results", "--config", str(plan.path)]
    if out != plan.out:
        words += ["--out", str(out)]
    if files != study_files(plan):
        words += ["--doc", str(files.report)]
    if device != "cpu":
        words += ["--device", device]
    return " ".join(words + ["--retime"] * retime)


def made_by(command: str, device: str, own_files: tuple[Path, ...] = ()) -> dict:
    """What made a study's figures, for its report and results.json: command, commit, machine and date (UTC).
    own_files: what the study itself rewrites (its report, chart and results.json), no change to the code."""
    return {
        "command": command,
        "commit": git_commit(Path(__file__).parent, own_files),
        "machine": {
            "cpu": _cpu_name(),
            "cores": os.cpu_count(),
            "gpu": torch.cuda.get_device_name() if device == "cuda" else None,
            "python": platform.python_version(),
            "torch": torch.__version__,
            "marvis": __version__,
        },
        "date": f"{datetime.now(UTC):%Y-%m-%dT%H:%M:%SZ}",
    }


def git_commit(where: Path, ignored: tuple[Path, ...] = ()) -> str:
    """HEAD of the repository holding `where`, noting uncommitted changes to tracked files other than `ignored`;
    "unknown" outside a git checkout."""

    def git(*arguments: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", *arguments], check=False, cwd=where, capture_output=True, text=True, timeout=30
            )
        except (OSError, subprocess.TimeoutExpired):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return "unknown (not run from a git checkout)"
    top = Path(git("rev-parse", "--show-toplevel") or where).resolve()
    skip = {str(Path(path).resolve().relative_to(top)) for path in ignored if Path(path).resolve().is_relative_to(top)}
    changed = (git("diff", "--name-only", "HEAD") or "").splitlines()  # tracked files, staged or not, from the top
    dirty = [path for path in changed if path not in skip]
    return commit + (" (with uncommitted changes to tracked files)" if dirty else "")


def write_results(plan: ResultsPlan, summaries: list[dict], path: Path, data: DatasetRecord, record: dict) -> None:
    """results.json: every run's figures as the report prints them (per seed, mean, std, bootstrap interval, the
    paired difference from the reference) and each seed's result.json, under what made them; `marvis compare`
    reads it."""
    value = {
        "plan": str(plan.path),
        **record,
        "dataset": {"root": plan.dataset, "config": plan.dataset_config, **asdict(data)},
        "seen_scenes": list(plan.seen_scenes),
        "unseen_scenes": list(plan.unseen_scenes),
        "bootstrap": {"resamples": RESAMPLES, "seed": BOOTSTRAP_SEED, "level": LEVEL, "over": "test sequences"},
        "runs": summaries,
        "selection": selection(summaries),
    }
    _write_json(path, value)


def summarize(plan: ResultsPlan, per_run: list[list[dict]]) -> list[dict]:
    """One row per run from its seeds' result.json: every figure's mean and std over seeds, its bootstrap
    interval over test sequences, the paired difference from the plan's reference run, and the seeds' results."""
    reference = next((seeds for seeds in per_run if seeds[0]["name"] == plan.reference_name()), None)
    summaries = []
    for seeds in per_run:
        first = seeds[0]
        summary = {key: first[key] for key in ("name", "group", "architecture", "input", "egc_weight", "parameters")}
        summary["seeds"] = [result["seed"] for result in seeds]
        for part in ("in_domain", "unseen"):
            ids, counts = sequence_counts(seeds, part)
            summary[part] = {
                metric: {
                    **seed_statistics([result[part][metric] for result in seeds]),
                    "interval": bootstrap_interval(counts, metric),
                }
                for metric in ("iou", "f1")
            }
            if reference is not None:
                reference_ids, reference_counts = sequence_counts(reference, part)
                if reference_ids != ids:
                    raise MarvisError(
                        f"{first['name']} and {plan.reference_name()} were scored on other {part} sequences; "
                        "delete the older result.json files and rerun"
                    )
                summary[part]["iou"]["vs_reference"] = {
                    "reference": plan.reference_name(),
                    **paired_difference(counts, reference_counts, "iou"),
                }
            summary[f"{part}_samples"], summary[f"{part}_sequences"] = first[f"{part}_samples"], len(ids)
            for group in ("per_scene", "per_camera"):
                names = sorted({name for result in seeds for name in result[f"{part}_{group}"]})
                summary[f"{part}_{group}"] = {
                    name: seed_statistics([result[f"{part}_{group}"].get(name, {}).get("iou") for result in seeds])
                    for name in names
                }
            summary[f"{part}_per_wave"] = grouped_iou(seeds, part, lambda row: wave_bin(row.get("wave_height_m")))
            summary[f"{part}_per_environment"] = grouped_iou(seeds, part, lambda row: row.get("environment", "unknown"))
            summary[f"{part}_per_view"] = grouped_iou(seeds, part, view_of)
            summary[f"{part}_per_depth"] = grouped_iou(seeds, part, depth_bin)
            summary[f"{part}_per_water"] = grouped_iou(seeds, part, lambda row: row.get("water_type", "unknown"))
            for name, group_of in HULL_GROUPINGS:
                summary[f"{part}_hull_per_{name}"] = grouped_iou(seeds, part, _under_a_hull(group_of))
        summary["unseen_per_look"] = look_figures(seeds, reference)
        summary["other"] = _summarize_other(seeds)
        summary["leave_one_look_out"] = _summarize_folds(seeds)
        summary["val_iou"] = seed_statistics([result.get("val_iou") for result in seeds])
        summary["cpu_fps"] = seed_statistics([result["cpu"]["fps"] for result in seeds])
        summary["train_minutes"] = seed_statistics([result["train_seconds"] / 60 for result in seeds])
        summary["per_seed"] = seeds
        summaries.append(summary)
    return summaries


def look_figures(seeds: list[dict], reference: list[dict] | None) -> dict:
    """Each unseen look (scene) alone: IoU over its sequences per seed, mean and std, its bootstrap interval over
    those sequences and the paired difference from the reference run on them. A study that holds out a family of
    its own (a view no training sequence has) is read by these, not by the pooled unseen figure."""
    ids, counts = sequence_counts(seeds, "unseen")
    reference_counts = sequence_counts(reference, "unseen")[1] if reference is not None else None
    scenes = [row["scene"] for row in seeds[0]["unseen_per_sequence"]]
    figures = {}
    for look in sorted(set(scenes)):
        chosen = [i for i, scene in enumerate(scenes) if scene == look]
        look_counts = counts[:, chosen]
        figures[look] = {
            **seed_statistics([_defined(count_metric(c, "iou")) for c in look_counts.sum(axis=1)]),
            "sequences": len(chosen),
            "interval": bootstrap_interval(look_counts, "iou"),
        }
        if reference_counts is not None:
            figures[look]["vs_reference"] = paired_difference(look_counts, reference_counts[:, chosen], "iou")
    return figures


def _defined(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def _under_a_hull(group_of):
    """group_of for the rows of views under a hull; None (left out) for every other row."""
    return lambda row: group_of(row) if row.get("mount") == "hull" else None


def _pitch_bin(pitch_deg: float | None) -> str:
    return "unknown" if pitch_deg is None else next(name for name, upper in HULL_PITCH_BINS if pitch_deg < upper)


def _summarize_folds(seeds: list[dict]) -> dict | None:
    """A run's new-domain IoU (the mean over its leave-one-look-out folds) over seeds, and each look's; None where
    a seed lacks its folds."""
    if not all(result.get("leave_one_look_out", {}).get("folds") for result in seeds):
        return None
    looks = list(seeds[0]["leave_one_look_out"]["folds"])
    return {
        **seed_statistics([result["leave_one_look_out"]["iou"] for result in seeds]),
        "per_look": {
            look: seed_statistics([result["leave_one_look_out"]["folds"][look]["iou"] for result in seeds])
            for look in looks
        },
    }


def _summarize_other(seeds: list[dict]) -> dict:
    """Every other scoring that all seeds have: IoU statistics and interval per part, and the paired difference
    from the run's own main figure on the same resampled sequences."""
    labels = [label for label in seeds[0].get("other", {}) if all(label in r.get("other", {}) for r in seeds)]
    summary = {}
    for label in labels:
        scored = [{"name": r["name"], "seed": r["seed"], **r["other"][label]} for r in seeds]
        summary[label] = {"epoch": [r["epoch"] for r in scored], "resolution": scored[0]["resolution"],
                          "lme_windows": scored[0]["lme_windows"]}  # fmt: skip
        for part in ("in_domain", "unseen"):
            _, counts = sequence_counts(scored, part)
            _, main_counts = sequence_counts(seeds, part)
            summary[label][part] = {
                **seed_statistics([r[part]["iou"] for r in scored]),
                "interval": bootstrap_interval(counts, "iou"),
                "vs_main": paired_difference(counts, main_counts, "iou"),
            }
    return summary


def sequence_counts(seeds: list[dict], part: str) -> tuple[list[str], np.ndarray]:
    """The scored sequences' ids and pixel counts, (seeds, sequences, 4) in COUNT_KEYS order, from result.json."""
    ids = [row["id"] for row in seeds[0][f"{part}_per_sequence"]]
    for result in seeds:
        if [row["id"] for row in result[f"{part}_per_sequence"]] != ids:
            raise MarvisError(f"{result['name']}: seed {result['seed']} was scored on other {part} sequences")
    counts = [[[row[key] for key in COUNT_KEYS] for row in result[f"{part}_per_sequence"]] for result in seeds]
    return ids, np.array(counts, dtype=np.float64).reshape(len(seeds), len(ids), len(COUNT_KEYS))


def wave_bin(height_m: float | None) -> str:
    """The WAVE_BINS name of a significant wave height; "unknown" for a sequence whose scene.json does not say."""
    if height_m is None:
        return "unknown"
    return next(name for name, upper in WAVE_BINS if height_m < upper)


def view_bin(camera: str, pitch_deg: float | None, mount: str = "path") -> str:
    """The VIEW_BINS name of a placement and pitch (a hull's rig has bins of its own); the placement alone where the
    pitch is not known."""
    camera = "hull" if mount == "hull" else camera
    if camera not in VIEW_BINS or pitch_deg is None:
        return camera
    return next(name for name, upper in VIEW_BINS[camera] if pitch_deg < upper)


def view_of(row: dict) -> str:
    """A per-sequence row's view_bin."""
    return view_bin(row.get("camera", "unknown"), row.get("pitch_deg"), row.get("mount", "path"))


def depth_bin(row: dict) -> str:
    """A per-sequence row's DEPTH_BINS name; "above" for a rig above the water, "unknown" where scene.json does not
    say."""
    if row.get("camera") == "above":
        return "above"
    depth = row.get("depth_m")
    return "unknown" if depth is None else next(name for name, upper in DEPTH_BINS if depth < upper)


def grouped_iou(seeds: list[dict], part: str, group_of) -> dict:
    """IoU per group of test sequences (group_of(row) names a row's group): each seed's micro IoU over the pixel
    counts of its group's sequences, then seed_statistics; groups in WAVE_BINS or VIEW_BINS order, then by name.
    A row whose group_of is None is left out of every group.

    A group may hold no virtual pixel at all (views down at the floor from below), where IoU can only be 0 or
    undefined; so each group also says how many virtual pixels its truth has and, per seed, the share of its real
    pixels called virtual (the false-positive rate), which is what such a group measures."""
    groups = {group_of(row) for row in seeds[0][f"{part}_per_sequence"]} - {None}  # None: a row left out
    groups = sorted(groups, key=group_order)
    statistics = {}
    for group in groups:
        values, false_positive_rates = [], []
        for result in seeds:
            rows = [row for row in result[f"{part}_per_sequence"] if group_of(row) == group]
            counts = np.array([[row[key] for key in COUNT_KEYS] for row in rows], dtype=np.float64).sum(axis=0)
            iou = float(count_metric(counts, "iou"))
            values.append(None if math.isnan(iou) else iou)
            false_positive, true_negative = counts[1], counts[3]
            real = false_positive + true_negative
            false_positive_rates.append(float(false_positive / real) if real else None)
        statistics[group] = {
            **seed_statistics(values),
            "sequences": len(rows),
            "virtual_pixels": int(counts[0] + counts[2]),  # the truth's: every seed's alike
            "false_positive_rate": seed_statistics(false_positive_rates),
        }
    return statistics


def group_order(name: str) -> tuple[int, str]:
    """Sort key of a breakdown group: wave and viewpoint bins in their own order, then other names alphabetically."""
    names = [bin_name for bin_name, _ in (*WAVE_BINS, *DEPTH_BINS, *HULL_PITCH_BINS)]
    names += [bin_name for bins in VIEW_BINS.values() for bin_name, _ in bins]
    return (names.index(name), "") if name in names else (len(names), name)


def seed_statistics(values: list[float | None]) -> dict:
    """Mean and sample standard deviation (n - 1) over the seeds whose value is defined (None = undefined)."""
    defined = [value for value in values if value is not None]
    return {
        "mean": float(np.mean(defined)) if defined else None,
        "std": float(np.std(defined, ddof=1)) if len(defined) > 1 else None,
        "per_seed": values,
        "undefined": len(values) - len(defined),
    }


def bootstrap_interval(counts: np.ndarray, metric: str = "iou") -> list[float] | None:
    """95% percentile interval of the seed mean of `metric` under resampling the test sequences with replacement.

    counts: (seeds, sequences, 4) pixel counts in COUNT_KEYS order. Per resample, each seed's micro metric comes
    from its counts summed over the drawn sequences; None when the metric is undefined in every resample.
    """
    return _percentile_interval(seed_mean(count_metric(_resampled(counts), metric)))


def paired_difference(counts: np.ndarray, reference_counts: np.ndarray, metric: str = "iou") -> dict:
    """The seed-mean `metric` of counts minus that of reference_counts (same sequences, in the same order), and its
    95% interval on the same resampled sequences; `significant` when the interval excludes 0."""
    point = seed_mean(count_metric(counts.sum(axis=1), metric)) - seed_mean(
        count_metric(reference_counts.sum(axis=1), metric)
    )
    differences = seed_mean(count_metric(_resampled(counts), metric)) - seed_mean(
        count_metric(_resampled(reference_counts), metric)
    )
    interval = _percentile_interval(differences)
    return {
        "difference": None if np.isnan(point) else float(point),
        "interval": interval,
        "significant": interval is not None and (interval[0] > 0 or interval[1] < 0),
    }


def _resampled(counts: np.ndarray) -> np.ndarray:
    """(seeds, RESAMPLES, 4): every seed's counts summed over each of RESAMPLES draws of the sequences. The draws
    depend only on the number of sequences, so every run is resampled on the same sequences."""
    sequences = counts.shape[1]
    draws = np.random.default_rng(BOOTSTRAP_SEED).integers(0, sequences, size=(RESAMPLES, sequences))
    rows = np.arange(RESAMPLES)[:, None] * sequences
    multiplicity = np.bincount((draws + rows).ravel(), minlength=RESAMPLES * sequences).reshape(RESAMPLES, sequences)
    return np.einsum("rj,sjk->srk", multiplicity.astype(np.float64), counts)


def count_metric(counts: np.ndarray, metric: str) -> np.ndarray:
    """IoU or F1 from counts (..., 4), NaN where undefined."""
    true_positive, false_positive, false_negative = counts[..., 0], counts[..., 1], counts[..., 2]
    if metric == "iou":
        numerator, denominator = true_positive, true_positive + false_positive + false_negative
    elif metric == "f1":
        numerator, denominator = 2 * true_positive, 2 * true_positive + false_positive + false_negative
    else:
        raise ValueError(f"metric must be iou or f1, got {metric!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        return numerator / denominator


def seed_mean(values: np.ndarray) -> np.ndarray:
    """The mean over axis 0 (seeds) of the defined values; NaN where no seed's is defined."""
    defined = ~np.isnan(values)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(defined, values, 0.0).sum(axis=0) / defined.sum(axis=0)


def _percentile_interval(values: np.ndarray) -> list[float] | None:
    defined = values[~np.isnan(values)]
    if not defined.size:
        return None
    tail = 100 * (1 - LEVEL) / 2
    return [float(bound) for bound in np.percentile(defined, [tail, 100 - tail])]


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


def _mean_std(statistics: dict, scale: float = 100, digits: int = 2) -> str:
    """'mean ± std' of the defined seeds, saying in how many the value was undefined; 'n/a' when in all."""
    if statistics["mean"] is None:
        return "n/a"
    text = f"{scale * statistics['mean']:.{digits}f}"
    if statistics["std"] is not None:
        text += f" ± {scale * statistics['std']:.{digits}f}"
    if statistics["undefined"]:
        text += f" (n/a in {statistics['undefined']} of {len(statistics['per_seed'])} seeds)"
    return text


def _figure(statistics: dict) -> str:
    """'mean ± std [low, high]': the seed statistics and the bootstrap interval, in percent."""
    text = _mean_std(statistics)
    if statistics["interval"] is not None:
        low, high = statistics["interval"]
        text += f" [{100 * low:.2f}, {100 * high:.2f}]"
    return text


def _versus(summary: dict, part: str) -> str:
    """The paired difference from the reference run in IoU points, or n.s. when its interval includes 0."""
    comparison = summary[part]["iou"].get("vs_reference")
    if comparison is None:
        return "—"
    if comparison["reference"] == summary["name"]:
        return "reference"
    return _difference(comparison)


def _table(header: list[str], rows: list[list[str]], text_columns: int = 1) -> str:
    """A Markdown table, the first text_columns left-aligned and the others (figures) right-aligned."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * text_columns + "---:|" * (len(header) - text_columns)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def write_report(plan: ResultsPlan, summaries: list[dict], doc: Path, data: DatasetRecord, record: dict) -> None:
    """A study's report from summarize()'s rows, its chart beside it: what made the figures, the main table, each
    seed's figures, the breakdowns and the other scorings. record: made_by()'s, as results.json holds it."""
    figure = study_files(plan, doc).figure
    _plot(summaries, figure)
    caption = "In-domain and unseen-domain IoU of every run: mean over seeds, whiskers the bootstrap interval"
    sections = [
        _heading(plan, summaries, data, record),
        _main_table(plan, summaries),
        f"![{caption}]({figure.name})",
        f"Each seed: in-domain / unseen IoU (best epoch):\n\n{_per_seed_table(summaries)}",
        _breakdowns(summaries),
        _hull_section(summaries),
        _other_section(summaries),
        _folds_section(summaries),
        selection_section(selection(summaries)),
        CLOSING,
    ]
    write_text(doc, "\n\n".join(section for section in sections if section) + "\n")


#: The report's last paragraph: what its scale is, and the paper's figures to read it against.
CLOSING = """This is a small-scale reproduction (see the data and training lines above) with small test splits.
"Train min" is wall time under whatever else the machine ran at the time. The paper's Table III
(960x540, 3012 pairs, real-world unseen domain) reports MARVIS 94.08 / 78.56 IoU (synthetic / real)
against 89.02 / 68.68 for DeepLabv3, the best baseline on real images."""


def _heading(plan: ResultsPlan, summaries: list[dict], data: DatasetRecord, record: dict) -> str:
    """The title, what wrote the report, and the lines on data, training, metrics, figures, speed and machine."""
    sha, _, note = record["commit"].partition(" ")
    machine = record["machine"]
    gpu = machine["gpu"] or "no GPU"
    return f"""# Results: MARVIS, ablations and baselines

Written by `{record["command"]}` on {record["date"][:10]}, code at commit `{sha[:12]}`{" " + note if note else ""};
every number below comes from the runs under the plan's runs directory, and a rerun skips finished runs.
[{RESULTS_NAME}]({RESULTS_NAME}) beside this report holds every figure below with the command, commit, machine, date.

{_data_line(plan, summaries[0], data)}
{_training_line(plan)}
{_method_lines(plan)}
- **Machine**: {machine["cpu"]}, {machine["cores"]} cores, {gpu}; torch {machine["torch"]}, \
marvis {machine["marvis"]}."""


def _data_line(plan: ResultsPlan, first: dict, data: DatasetRecord) -> str:
    """Which dataset, how it was built, and which of its scenes train, validate and test."""
    build = f", build `{data.build_sha256[:16]}` with its scene.json files" if data.build_sha256 else ""
    made_by = f"`{data.command}`" if data.command else "a command its manifest does not record"

    def size(split: str) -> str:
        pairs, sequences = data.split_sizes.get(split, (None, None))
        return "" if pairs is None else f" ({pairs} frames in {sequences} sequence{'s' * (sequences != 1)})"

    return f"""- **Data**: `{plan.dataset}` (manifest sha256 `{data.manifest_sha256[:16]}`{build}), written by
  {made_by}. Every model trains on the train split{size("train")} of
  **{", ".join(plan.seen_scenes)}** and is validated on their val split{size("val")}; the best epoch by val IoU is \
scored
  **in-domain** on their test split ({first["in_domain_samples"]} frames in {first["in_domain_sequences"]} sequences)
  and **unseen-domain** on every sequence of **{", ".join(plan.unseen_scenes)}** ({first["unseen_samples"]} frames
  in {first["unseen_sequences"]} sequences), scenes that differ in light, water colour, turbidity and objects and
  that no model saw in training.{f"{chr(10)}  {plan.note}" if plan.note else ""}"""


def _training_line(plan: ResultsPlan) -> str:
    """The settings every run shares, and each run's own."""
    own = [
        f"{run['name']}: " + ", ".join(f"{key} = {value}" for key, value in run.items() if key not in RUN_KEYS)
        for run in plan.runs
        if set(run) - RUN_KEYS
    ]
    own_settings = "".join(f"{chr(10)}  - {line}" for line in own)
    shared = ", ".join(f"{k} = {v}" for k, v in sorted(plan.train.items()))
    seed_line = ", ".join(str(seed) for seed in plan.seeds)
    return f"""- **Training** (shared by all runs): {shared}; seeds {seed_line}, each run trained once per seed;
  otherwise the paper's defaults (AdamW 1e-3, ExponentialLR 0.9, 0.8 BCE + 0.1 Dice + 0.1 EGC where EGC is on).
  Each run's own settings:{own_settings or " none"}
  Baselines come from segmentation_models_pytorch with a ResNet-18 encoder and `encoder_weights=None`: no
  pretrained weights, so they train from scratch like MARVIS."""


def _method_lines(plan: ResultsPlan) -> str:
    """How the figures are made: the metrics, the statistics over seeds and test sequences, the speed."""
    percent, tail, reference = f"{100 * LEVEL:.0f}", 100 * (1 - LEVEL) / 2, plan.reference_name()
    return f"""\
- **Metrics**: IoU and F1 of the virtual class in percent, micro over pixels (`marvis eval`). "Val IoU" is
  the chosen epoch's on the seen scenes' val split, the only figure a choice between recipes may use.
- **Figures**: mean ± sample standard deviation (n − 1) over seeds, then in brackets a {percent}% bootstrap
  interval over test sequences: the sequences are drawn with replacement {RESAMPLES} times (seed
  {BOOTSTRAP_SEED}); in each draw every seed's micro IoU (or F1) comes from its pixel counts summed over the
  drawn sequences, the seeds' values are averaged, and the interval runs from the {tail:.1f}th to the
  {100 - tail:.1f}th percentile of that average. Sequences, not frames, are drawn because the frames of a
  sequence are not independent. The standard deviation is the spread between trainings; the interval is what
  the few test sequences allow. "vs {reference}" is the paired difference from {reference} in IoU points on the
  same drawn sequences, with its {percent}% interval: a difference only where that interval excludes 0, "n.s."
  (not significant) otherwise. An undefined IoU (no virtual pixel predicted nor present) is `n/a`, left out of
  the mean with the number of seeds it was undefined in, and never counted as 0.
- **Speed**: frames per second on one CPU thread at {plan.fps_resolution[0]}x{plan.fps_resolution[1]},
  eager float32, median of {plan.fps_frames - 1} frames, for the whole pipeline each model needs (DIS flow
  and LME included for the models that use them), timed in thread CPU time; mean ± std over seeds."""


def _main_table(plan: ResultsPlan, summaries: list[dict]) -> str:
    """One row per run: what it is, its speed, and its figures with their intervals and paired differences."""
    reference = plan.reference_name()
    header = [
        "Model", "Group", "Input", "EGC", "Params", "Seeds", "CPU FPS {}x{}".format(*plan.fps_resolution), "Val IoU",
        "In-domain IoU", "In-domain F1", "Unseen IoU", "Unseen F1", f"In-domain IoU vs {reference}",
        f"Unseen IoU vs {reference}", "Train min",
    ]  # fmt: skip
    rows = [
        [
            s["name"],
            s["group"],
            s["input"],
            "yes" if s["egc_weight"] > 0 else "no",
            f"{s['parameters'] / 1e6:.2f}M",
            str(len(s["seeds"])),
            _mean_std(s["cpu_fps"], scale=1),
            _mean_std(s["val_iou"]),
            _figure(s["in_domain"]["iou"]),
            _figure(s["in_domain"]["f1"]),
            _figure(s["unseen"]["iou"]),
            _figure(s["unseen"]["f1"]),
            _versus(s, "in_domain"),
            _versus(s, "unseen"),
            _mean_std(s["train_minutes"], scale=1, digits=1),
        ]
        for s in summaries
    ]
    return _table(header, rows, text_columns=4)


def _per_seed_table(summaries: list[dict]) -> str:
    """Each seed's in-domain / unseen IoU and its best epoch of all, one column per seed."""
    seeds = sorted({seed for s in summaries for seed in s["seeds"]})

    def cell(summary: dict, seed: int) -> str:
        for r in summary["per_seed"]:
            if r["seed"] == seed:
                return f"{_pct(r['in_domain']['iou'])} / {_pct(r['unseen']['iou'])} ({r['best_epoch']}/{r['epochs']})"
        return ""

    return _table(
        ["Model", *(f"seed {seed}" for seed in seeds)],
        [[s["name"], *(cell(s, seed) for seed in seeds)] for s in summaries],
    )


def _breakdowns(summaries: list[dict]) -> str:
    """The figures by unseen look, camera placement, viewpoint, wave height and environment, each with its caption."""
    cameras = [
        (part, camera)
        for part in ("in_domain", "unseen")
        for camera in sorted({camera for s in summaries for camera in s[f"{part}_per_camera"]})
    ]
    per_camera = _table(
        ["Model", *(f"{part.replace('_', '-').capitalize()} {camera} IoU" for part, camera in cameras)],
        [[s["name"], *(_breakdown(s[f"{part}_per_camera"], camera) for part, camera in cameras)] for s in summaries],
    )
    per_wave, per_environment, per_view = (
        _condition_table(summaries, group) for group in ("per_wave", "per_environment", "per_view")
    )
    return f"""{_looks_section(summaries)}

By camera placement, rig above or below the water (mean ± std over seeds):

{per_camera}

By viewpoint, the rig's mean pitch as scene.json records it (as above): from above, toward the horizon or
looking down; from below, up at the surface, ahead, or down at the floor. A group whose truth holds no virtual
pixel (the floor seen from below, when the frame's top edge is under the horizontal) has no IoU to give but 0
or n/a; its cell gives the share of its pixels called virtual instead (mean ± std over seeds):

{per_view}

By the sequence's significant wave height (scene.json; IoU over the pixels of the bin's sequences, per seed,
then mean ± std; the number of sequences in brackets):

{per_wave}

By environment, the sky or photographed map around the scene (as above):

{per_environment}{_depth_and_water(summaries)}"""


def _looks_section(summaries: list[dict]) -> str:
    """Each unseen look alone, with its interval and the paired difference from the reference run."""
    looks = sorted({look for s in summaries for look in s.get("unseen_per_look", {})})
    if not looks:
        return ""

    def cell(summary: dict, look: str) -> str:
        figures = summary["unseen_per_look"].get(look)
        if figures is None:
            return "—"
        versus, text = figures.get("vs_reference"), _figure(figures)
        if versus is None:
            return text
        is_reference = summary["unseen"]["iou"]["vs_reference"]["reference"] == summary["name"]
        return f"{text}; reference" if is_reference else f"{text}; {_difference(versus)}"

    counts = {look: next(s["unseen_per_look"][look]["sequences"] for s in summaries) for look in looks}
    table = _table(
        ["Model", *(f"{look} ({counts[look]})" for look in looks)],
        [[s["name"], *(cell(s, look) for look in looks)] for s in summaries],
    )
    return f"""Each unseen look alone (IoU over its sequences per seed, mean ± std, [95% bootstrap interval over
its sequences]; then the paired difference from the reference run on them, n.s. where its interval holds 0;
the number of sequences in brackets):

{table}"""


def _hull_section(summaries: list[dict]) -> str:
    """The breakdowns of views under a hull alone, where the study has any."""
    groups = [name for name, _ in HULL_GROUPINGS]
    if not any(s[f"{part}_hull_per_{name}"] for s in summaries for part in ("in_domain", "unseen") for name in groups):
        return ""
    captions = {
        "pitch": "by the hull's pitch (hull_pitch_deg)",
        "depth": "by the cameras' depth under the mean surface",
        "water": "by water type",
        "waves": "by significant wave height",
    }
    tables = "\n\n".join(
        f"Under a hull, {captions[name]}:\n\n{_condition_table(summaries, f'hull_per_{name}')}" for name in groups
    )
    return f"""Views under a hull alone (`rig.mount = "hull"`: the cameras fixed under a floating hull, as the
paper's GoPros were), grouped as above; IoU over the group's pixels per seed, mean ± std:

{tables}"""


def _depth_and_water(summaries: list[dict]) -> str:
    """The breakdowns by camera depth and water type, where the runs' scene.json files record them."""
    known = [
        group
        for group in ("per_depth", "per_water")
        if any(
            name != "unknown" for s in summaries for part in ("in_domain", "unseen") for name in s[f"{part}_{group}"]
        )
    ]
    captions = {
        "per_depth": "By the cameras' depth under the mean surface (below the water; as above)",
        "per_water": "By water type, a Jerlov type or free optics (as above)",
    }
    return "".join(f"\n\n{captions[group]}:\n\n{_condition_table(summaries, group)}" for group in known)


def _other_section(summaries: list[dict]) -> str:
    """The other scorings of the same trainings (the last epoch, other resolutions), or nothing."""
    rows = []
    for s in summaries:
        for label, figures in s["other"].items():
            windows = ", ".join(f"{w}x{w}" for w in figures["lme_windows"]) or "none"
            epochs = "/".join(str(epoch) for epoch in figures["epoch"])
            rows.append([
                s["name"], label, f"{figures['resolution'][0]}x{figures['resolution'][1]}", windows, epochs,
                _figure(figures["in_domain"]), _difference(figures["in_domain"]["vs_main"]),
                _figure(figures["unseen"]), _difference(figures["unseen"]["vs_main"]),
            ])  # fmt: skip
    if not rows:
        return ""
    table = _table(
        [
            "Model",
            "Scoring",
            "Resolution",
            "LME windows",
            "Epoch per seed",
            "In-domain IoU",
            "vs main",
            "Unseen IoU",
            "vs main",
        ],
        rows,
        text_columns=5,
    )
    return f"""\
Other scorings of the same trainings: the last epoch's checkpoint instead of the best by val IoU, and the best
one at another resolution (frames area-averaged down or bilinearly enlarged, masks nearest), with the LME windows
fixed in pixels or scaled by the change of width. "vs main" is the paired difference from the run's main figure
in IoU points on the same drawn sequences, n.s. where its {100 * LEVEL:.0f}% interval includes 0:

{table}"""


def _folds_section(summaries: list[dict]) -> str:
    """Each run's leave-one-look-out figures: the new-domain IoU and every held-out look's, or nothing."""
    rows = [s for s in summaries if s.get("leave_one_look_out")]
    if not rows:
        return ""
    looks = list(rows[0]["leave_one_look_out"]["per_look"])
    table = _table(
        ["Model", "New-domain IoU", *(f"without {look}" for look in looks)],
        [
            [s["name"], _mean_std(s["leave_one_look_out"]),
             *(_mean_std(s["leave_one_look_out"]["per_look"][look]) for look in looks)]
            for s in rows
        ],
    )  # fmt: skip
    return f"""\
Leave-one-look-out validation: every run trained once more per look (a seen scene, or a family of them) with that
look held out (training and validation alike), each fold scored on its held-out look's train and val sequences,
never its test split; the new-domain IoU is the mean over the folds (mean ± std over seeds):

{table}"""


def _difference(comparison: dict) -> str:
    if comparison["difference"] is None or comparison["interval"] is None:
        return "n/a"
    low, high = comparison["interval"]
    text = f"{100 * comparison['difference']:+.2f} [{100 * low:+.2f}, {100 * high:+.2f}]"
    return text if comparison["significant"] else f"n.s. ({text})"


def _condition_table(summaries: list[dict], group: str) -> str:
    """A breakdown of grouped_iou() figures: one column per part and group, with the group's sequence count."""
    columns = [
        (part, name, next(s[f"{part}_{group}"][name]["sequences"] for s in summaries if name in s[f"{part}_{group}"]))
        for part in ("in_domain", "unseen")
        for name in sorted({name for s in summaries for name in s[f"{part}_{group}"]}, key=group_order)
    ]
    return _table(
        ["Model", *(f"{part.replace('_', '-').capitalize()} {name} ({count})" for part, name, count in columns)],
        [[s["name"], *(_breakdown(s[f"{part}_{group}"], name) for part, name, _ in columns)] for s in summaries],
    )


def _breakdown(groups: dict, name: str) -> str:
    """The group's IoU; for a group with no virtual pixel, the share of its pixels called virtual instead."""
    if name not in groups:
        return "—"
    if groups[name].get("virtual_pixels") == 0:
        return f"none virtual: {_mean_std(groups[name]['false_positive_rate'])}% called virtual"
    return _mean_std(groups[name])


def _plot(summaries: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    names = [s["name"] for s in summaries]
    position = np.arange(len(summaries))
    figure, axes = plt.subplots(figsize=(max(6, 0.6 * len(summaries) + 2), 4))
    for offset, key, label in ((-0.2, "in_domain", "in-domain"), (0.2, "unseen", "unseen domain")):
        figures = [s[key]["iou"] for s in summaries]
        # An undefined IoU gets no bar (NaN) and says so, rather than a bar at 0 that reads as a score.
        means = np.array([np.nan if f["mean"] is None else 100 * f["mean"] for f in figures])
        bounds = np.array([[np.nan] * 2 if f["interval"] is None else f["interval"] for f in figures]) * 100
        bars = axes.bar(position + offset, means, width=0.4, label=label)
        shown = ~np.isnan(bounds[:, 0])
        if shown.any():
            # A percentile interval need not hold the mean: a whisker is never drawn below 0 long.
            whiskers = np.clip(np.stack([means - bounds[:, 0], bounds[:, 1] - means])[:, shown], 0, None)
            axes.errorbar(position[shown] + offset, means[shown], yerr=whiskers, fmt="none", ecolor="black", capsize=2)
        for bar, value in zip(bars, means, strict=True):
            if np.isnan(value):
                axes.text(
                    bar.get_x() + bar.get_width() / 2, 2, "undefined", rotation=90, ha="center", va="bottom", fontsize=8
                )
    axes.set_xticks(position, names, rotation=45, ha="right")
    axes.set(ylabel="IoU of the virtual class (%)", ylim=(0, 100))
    axes.grid(axis="y", alpha=0.3)
    axes.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=100)
    plt.close(figure)
