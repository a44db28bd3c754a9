"""`marvis flow-eval`: each flow front end's end-point error against the dataset's exact flow, and its CPU cost.

The flow that feeds the LME is MARVIS's bottleneck (studies/baseline/README.md), so the front ends are measured on their
own: for every pair (t, t+1) of a camera in the chosen sequences, the estimate from the gray frames is
compared with the dataset's forward flow of frame t (cam*/flow/t.exr, on t's grid, like the estimate).
End-point error (EPE) is the Euclidean distance between the two flow vectors, in pixels; an outlier is a
pixel whose EPE exceeds OUTLIER_PX (KITTI's Fl also asks for 5 % of the true motion; this does not).
Errors are split by the mask of frame t: at real pixels the dataset's flow is the apparent motion, but at
virtual pixels it is the motion of the water surface point the ray hit, not of the reflected or refracted
image the pixel shows (docs/dataset.md), so "virtual" EPE measures agreement with the surface's motion.
Micro averages weigh every pixel once; each sequence's own means are kept so that intervals over sequences
can be computed from the JSON.
"""

import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from marvis.data.features import read_bgr
from marvis.data.manifest import SPLITS, DatasetIndex, SequenceEntry, read_manifest
from marvis.data.synthetic import synthetic_sequence
from marvis.errors import MarvisError
from marvis.files import write_text
from marvis.nn.flow import make_flow_front_end, read_flow_exr

OUTLIER_PX = 3.0
REGIONS = ("all", "real", "virtual")
REGION_NOTES = {
    "all": "every pixel of frame t",
    "real": "mask 0 at frame t: EPE against the apparent motion",
    "virtual": "mask 255 at frame t: EPE against the motion of the water surface point, "
    "not of the reflected or refracted image (docs/dataset.md)",
}
FlowFrontEnd = Callable[..., np.ndarray]


@dataclass(frozen=True)
class EstimatorConfig:
    """A named front end of marvis/nn/flow.py with fixed options."""

    front_end: str  # a key of marvis.nn.flow.FRONT_ENDS
    options: dict
    description: str


ESTIMATORS = {
    "zero": EstimatorConfig("zero", {}, "no motion: the reference, whose EPE is the true flow's mean length"),
    "dis_ultrafast": EstimatorConfig("dis", {"preset": "ultrafast"}, "DIS, ultrafast preset"),
    "dis_fast": EstimatorConfig("dis", {"preset": "fast"}, "DIS, fast preset (MARVIS's default)"),
    "dis_medium": EstimatorConfig("dis", {"preset": "medium"}, "DIS, medium preset"),
    "dis_medium_refined": EstimatorConfig(
        "dis", {"preset": "medium", "refinement_iterations": 25}, "DIS, medium preset, 25 refinement iterations, not 5"
    ),
    "farneback": EstimatorConfig("farneback", {}, "Farneback polynomial expansion, FarnebackFlow's settings"),
    "deepflow": EstimatorConfig("deepflow", {}, "DeepFlow (opencv-contrib)"),
    "dualtvl1": EstimatorConfig("dualtvl1", {}, "Dual TV-L1 (opencv-contrib)"),
    "rlof": EstimatorConfig("rlof", {}, "dense RLOF (opencv-contrib)"),
    "pcaflow": EstimatorConfig("pcaflow", {}, "PCAFlow (opencv-contrib)"),
    "raft_small": EstimatorConfig("raft_small", {}, "RAFT-small, trained weights from a file, 12 updates"),
    "ground_truth": EstimatorConfig("ground_truth", {}, "the dataset's own flow: the oracle, EPE 0 by definition"),
}
#: What `marvis flow-eval` measures when no estimators are named: every CPU estimator (raft_small joins them
#: when weights are given; the oracle only on request).
DEFAULT_ESTIMATORS = tuple(name for name in ESTIMATORS if name not in ("raft_small", "ground_truth"))


def default_estimators(raft_weights: str | Path | None = None) -> tuple[str, ...]:
    return DEFAULT_ESTIMATORS + (("raft_small",) if raft_weights is not None else ())


def _resolve_estimators(
    estimators: Sequence[str | tuple[str, FlowFrontEnd]], raft_weights: str | Path | None, device: str = "cpu"
) -> list[tuple[str, FlowFrontEnd]]:
    """(label, front end) for each item: a name of ESTIMATORS, or a (label, front end) pair of the caller's.

    Every name is checked before any front end is built, so a typo fails at once, not after hours of work.
    """
    if not estimators:
        raise MarvisError(f"no flow estimators given; choose from {', '.join(ESTIMATORS)}")
    for item in estimators:
        if isinstance(item, str) and item not in ESTIMATORS:
            raise MarvisError(f"unknown flow estimator {item!r}; choose from {', '.join(ESTIMATORS)}")
    labels = [item if isinstance(item, str) else item[0] for item in estimators]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise MarvisError(f"flow estimators {', '.join(twice)} are listed more than once")
    if "raft_small" in estimators and raft_weights is None:
        raise MarvisError("flow estimator raft_small needs its weights: a state_dict file (--flow-weights)")
    resolved = []
    for item in estimators:
        if not isinstance(item, str):
            resolved.append(item)
            continue
        config = ESTIMATORS[item]
        options = dict(config.options)
        if item == "raft_small":
            options.update(weights=raft_weights, device=device)
        try:
            resolved.append((item, make_flow_front_end(config.front_end, **options)))
        except ValueError as exc:  # a missing or unreadable weights file
            raise MarvisError(f"flow estimator {item}: {exc}") from None
    return resolved


@dataclass
class EndPointErrors:
    """Sums over the pixels of one region: their count, their summed EPE, and how many exceed OUTLIER_PX."""

    pixels: int = 0
    epe_sum: float = 0.0
    outliers: int = 0

    def add(self, epe: np.ndarray) -> None:
        self.pixels += int(epe.size)
        self.epe_sum += float(epe.sum(dtype=np.float64))
        self.outliers += int(np.count_nonzero(epe > OUTLIER_PX))

    def summary(self) -> dict:
        """Pixels, mean EPE (px) and outlier fraction; None where the region has no pixel."""
        if not self.pixels:
            return {"pixels": 0, "epe": None, "outliers": None}
        return {"pixels": self.pixels, "epe": self.epe_sum / self.pixels, "outliers": self.outliers / self.pixels}


@dataclass
class RegionErrors:
    """EndPointErrors of every pixel, of the real ones and of the virtual ones."""

    regions: dict = field(default_factory=lambda: {region: EndPointErrors() for region in REGIONS})

    def add(self, epe: np.ndarray, virtual: np.ndarray) -> None:
        self.regions["all"].add(epe)
        self.regions["real"].add(epe[~virtual])
        self.regions["virtual"].add(epe[virtual])

    def summary(self) -> dict:
        return {region: errors.summary() for region, errors in self.regions.items()}


@dataclass
class EstimatorErrors:
    """Everything one estimator accumulates: overall, per scene, per camera placement, per sequence."""

    pairs: int = 0
    nonfinite_pixels: int = 0  # estimated as NaN or inf: scored as zero flow, and counted here
    overall: RegionErrors = field(default_factory=RegionErrors)
    per_scene: dict = field(default_factory=dict)
    per_camera: dict = field(default_factory=dict)
    per_sequence: dict = field(default_factory=dict)

    def add(self, key: tuple, sequence: SequenceEntry, flow: np.ndarray, truth: np.ndarray, virtual: np.ndarray):
        """One pair of sequence `key` (dataset root, sequence id): its estimate, the true flow, its virtual mask."""
        self.pairs += 1
        finite = np.isfinite(flow)
        if not finite.all():
            self.nonfinite_pixels += int(np.count_nonzero(~finite.all(axis=-1)))
            flow = np.where(finite, flow, 0)
        epe = np.linalg.norm(flow.astype(np.float32) - truth, axis=-1)
        self.overall.add(epe, virtual)
        for groups, group in (
            (self.per_scene, sequence.scene),
            (self.per_camera, sequence.camera),
            (self.per_sequence, key),
        ):
            groups.setdefault(group, RegionErrors()).add(epe, virtual)

    def summary(self, sequences: dict, pairs_per_sequence: dict) -> dict:
        per_sequence = []
        for key, errors in self.per_sequence.items():
            root, sequence = key[0], sequences[key]
            per_sequence.append(
                {"data": root, "sequence": sequence.id, "scene": sequence.scene, "split": sequence.split,
                 "camera": sequence.camera, "pairs": pairs_per_sequence[key], **errors.summary()}
            )  # fmt: skip
        return {
            "pairs": self.pairs,
            "nonfinite_pixels": self.nonfinite_pixels,
            "overall": self.overall.summary(),
            "per_scene": {name: errors.summary() for name, errors in sorted(self.per_scene.items())},
            "per_camera": {name: errors.summary() for name, errors in sorted(self.per_camera.items())},
            "sequence_means": _sequence_means(per_sequence),
            "per_sequence": per_sequence,
        }


def _sequence_means(per_sequence: list[dict]) -> dict:
    """Each region's mean over sequences of their own mean EPE and outlier fraction (macro averages)."""
    means = {}
    for region in REGIONS:
        rows = [row[region] for row in per_sequence if row[region]["pixels"]]
        means[region] = {
            "sequences": len(rows),
            "epe": statistics.fmean(row["epe"] for row in rows) if rows else None,
            "outliers": statistics.fmean(row["outliers"] for row in rows) if rows else None,
        }
    return means


class PairProgress:
    """Pairs done and the time left, on stderr: one line redrawn on a terminal, a line per sequence in a log."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled, self.done, self.start = total, enabled, 0, time.perf_counter()
        self.terminal = sys.stderr.isatty()

    def _status(self) -> str:
        elapsed = time.perf_counter() - self.start
        left = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        eta = "?" if math.isnan(left) else f"{int(left // 60)} min {int(left % 60):02d} s"
        return f"{self.done}/{self.total} pairs, ETA {eta}"

    def advance(self) -> None:
        self.done += 1
        if self.enabled and self.terminal:
            filled = round(20 * self.done / self.total)
            bar = f"[{'#' * filled}{'.' * (20 - filled)}]"
            print(f"\rmarvis flow-eval {bar} {self._status()}", end="", file=sys.stderr, flush=True)

    def sequence_done(self, name: str) -> None:
        if self.enabled and not self.terminal:
            print(f"marvis flow-eval: {name} done, {self._status()}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.terminal:
            print(file=sys.stderr)


def select_sequences(datasets: list[DatasetIndex], split: str, scenes: Sequence[str]) -> list:
    """(dataset, sequence) of every sequence of `split` ("all": any) in `scenes` (empty: every scene)."""
    if split not in (*SPLITS, "all"):
        raise MarvisError(f"split must be one of {', '.join(SPLITS)} or all, got {split!r}")
    known = {sequence.scene for dataset in datasets for sequence in dataset.sequences}
    unknown = sorted(set(scenes) - known)
    if unknown:
        raise MarvisError(f"scenes {unknown} are not in the datasets; they hold {sorted(known)}")
    chosen = [
        (dataset, sequence)
        for dataset in datasets
        for sequence in dataset.sequences
        if split in ("all", sequence.split) and (not scenes or sequence.scene in scenes) and len(sequence.frames) > 1
    ]
    if not chosen:
        among = f" among scenes {', '.join(scenes)}" if scenes else ""
        roots = ", ".join(str(dataset.root) for dataset in datasets)
        raise MarvisError(f"no {split} sequence with at least 2 frames in {roots}{among}")
    return chosen


def pair_starts(frames: int, max_pairs: int | None) -> list[int]:
    """The first frames t of the pairs (t, t+1) to score: all of them, or `max_pairs` spread evenly."""
    starts = range(frames - 1)
    if max_pairs is None or max_pairs >= len(starts):
        return list(starts)
    return sorted({int(round(x)) for x in np.linspace(0, len(starts) - 1, max_pairs)})


def _read_gray(path: Path) -> np.ndarray:
    return cv2.cvtColor(read_bgr(path), cv2.COLOR_BGR2GRAY)


def _read_virtual(path: Path) -> np.ndarray:
    mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise MarvisError(f"cannot read mask {path}")
    return mask > 127


def _read_truth(path: Path, shape: tuple[int, int]) -> np.ndarray:
    try:
        flow = read_flow_exr(path)
    except ValueError as exc:
        raise MarvisError(str(exc)) from None
    if flow.shape[:2] != shape:
        raise MarvisError(f"{path} holds a {flow.shape[1]}x{flow.shape[0]} flow but its frame is {shape[1]}x{shape[0]}")
    if not np.isfinite(flow).all():
        raise MarvisError(f"{path} holds non-finite flow; docs/dataset.md requires finite u and v")
    return flow


def evaluate_flow(
    data_roots: Sequence[str | Path],
    split: str,
    scenes: Sequence[str],
    estimators: Sequence[str | tuple[str, FlowFrontEnd]],
    raft_weights: str | Path | None = None,
    cameras: Sequence[str] = ("cam0", "cam1"),
    max_pairs_per_sequence: int | None = None,
    progress: bool = True,
    device: str = "cpu",
) -> dict:
    """EPE of each estimator against the dataset's flow, by region, scene, camera placement and sequence.

    `estimators` are names of ESTIMATORS or (label, front end) pairs; a front end is called as
    front_end(gray_t, gray_t1, flow_exr=the dataset's flow file of frame t). A camera missing from a
    sequence's frames is skipped. `device` runs raft_small (cpu or cuda).
    """
    if max_pairs_per_sequence is not None and max_pairs_per_sequence < 1:
        raise MarvisError(f"max_pairs_per_sequence must be >= 1, got {max_pairs_per_sequence}")
    if not cameras:
        raise MarvisError("no cameras given; the dataset has cam0 and cam1")
    datasets = [read_manifest(root) for root in data_roots]
    chosen = select_sequences(datasets, split, tuple(scenes))
    front_ends = _resolve_estimators(estimators, raft_weights, device)
    work = []
    for dataset, sequence in chosen:
        present = [camera for camera in cameras if all(frame.get(camera) for frame in sequence.frames)]
        dataset.require(
            [sequence], tuple((c, layer, "marvis flow-eval") for c in present for layer in ("flow", "mask"))
        )
        work.append((dataset, sequence, present, pair_starts(len(sequence.frames), max_pairs_per_sequence)))
    total = sum(len(present) * len(starts) for _, _, present, starts in work)
    if not total:
        raise MarvisError(f"none of the chosen sequences has frames of {', '.join(cameras)}")
    errors = {label: EstimatorErrors() for label, _ in front_ends}
    sequences, pairs_per_sequence = {}, {}
    bar = PairProgress(total, progress)
    for dataset, sequence, present, starts in work:
        key = (str(dataset.root), sequence.id)
        sequences[key], pairs_per_sequence[key] = sequence, 0
        for camera in present:
            for t in starts:
                files, following = sequence.frames[t][camera], sequence.frames[t + 1][camera]
                gray_prev = _read_gray(dataset.path(files["rgb"]))
                gray_curr = _read_gray(dataset.path(following["rgb"]))
                flow_file = dataset.path(files["flow"])
                truth = _read_truth(flow_file, gray_prev.shape)
                virtual = _read_virtual(dataset.path(files["mask"]))
                if virtual.shape != gray_prev.shape:
                    raise MarvisError(f"{dataset.path(files['mask'])} is not the size of its frame {files['rgb']}")
                for label, front_end in front_ends:
                    try:
                        flow = front_end(gray_prev, gray_curr, flow_exr=flow_file)
                    except ValueError as exc:
                        raise MarvisError(f"flow estimator {label} on {files['rgb']}: {exc}") from None
                    if flow.shape != truth.shape:
                        raise MarvisError(f"flow estimator {label} returned {flow.shape}, expected {truth.shape}")
                    errors[label].add(key, sequence, flow, truth, virtual)
                pairs_per_sequence[key] += 1
                bar.advance()
        bar.sequence_done(sequence.id)
    bar.close()
    return {
        "data": [str(root) for root in data_roots],
        "split": split,
        "scenes": list(scenes) or sorted({sequence.scene for _, sequence in chosen}),
        "cameras": list(cameras),
        "max_pairs_per_sequence": max_pairs_per_sequence,
        "outlier_px": OUTLIER_PX,
        "regions": REGION_NOTES,
        "descriptions": {label: _description(label) for label, _ in front_ends},
        "estimators": {
            label: accumulated.summary(sequences, pairs_per_sequence) for label, accumulated in errors.items()
        },
    }


def _description(label: str) -> str:
    return ESTIMATORS[label].description if label in ESTIMATORS else "given by the caller"


def time_estimators(
    estimators: Sequence[str | tuple[str, FlowFrontEnd]],
    width: int = 960,
    height: int = 540,
    frames: int = 3,
    threads: int = 1,
    raft_weights: str | Path | None = None,
    gray_frames: Sequence[np.ndarray] | None = None,
) -> dict:
    """CPU time per frame pair of each estimator: the median over the pairs of `frames` synthetic frames
    (or of `gray_frames`), after one untimed call (allocations, RAFT's first pass).

    OpenCV and torch run with `threads` threads (restored afterwards). With one thread the work runs in
    the calling thread, so its thread CPU time is the cost itself, whatever other jobs load the machine;
    with more, the process's CPU time is. Estimators take turns pair by pair, so a change in the load
    touches all of them alike. The oracle (ground_truth) reads a file and is not timed.
    """
    if threads < 1:
        raise MarvisError(f"threads must be >= 1, got {threads}")
    if gray_frames is None:
        if frames < 2 or width < 1 or height < 1:
            raise MarvisError(f"timing needs frames >= 2 and a positive size, got {frames} frames of {width}x{height}")
        gray_frames = synthetic_sequence(frames, width, height)
    elif len(gray_frames) < 2:
        raise MarvisError(f"timing needs at least 2 frames, got {len(gray_frames)}")
    height, width = gray_frames[0].shape[:2]
    timed = [item for item in estimators if item != "ground_truth"]
    skipped = {"ground_truth": "reads the dataset's flow file"} if len(timed) < len(estimators) else {}
    cpu_clock = time.thread_time if threads == 1 else time.process_time
    saved = cv2.getNumThreads(), torch.get_num_threads()
    cv2.setNumThreads(threads)
    torch.set_num_threads(threads)
    try:
        front_ends = _resolve_estimators(timed, raft_weights) if timed else []
        samples = {label: {"cpu": [], "wall": []} for label, _ in front_ends}
        for _, front_end in front_ends:
            front_end(gray_frames[0], gray_frames[1])
        for prev, curr in zip(gray_frames[:-1], gray_frames[1:], strict=True):
            for label, front_end in front_ends:
                cpu_start, wall_start = cpu_clock(), time.perf_counter()
                front_end(prev, curr)
                samples[label]["wall"].append(time.perf_counter() - wall_start)
                samples[label]["cpu"].append(cpu_clock() - cpu_start)
    finally:
        cv2.setNumThreads(saved[0])
        torch.set_num_threads(saved[1])
    return {
        "width": width,
        "height": height,
        "pairs": len(gray_frames) - 1,
        "threads": threads,
        "cpu_clock": "thread" if threads == 1 else "process",
        "estimators": {
            label: {
                "cpu_ms": 1000 * statistics.median(times["cpu"]),
                "wall_ms": 1000 * statistics.median(times["wall"]),
                "cpu_ms_per_pair": [1000 * s for s in times["cpu"]],
            }
            for label, times in samples.items()
        },
        "skipped": skipped,
    }


def _epe(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


def _share(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f} %"


def _region_cells(summary: dict) -> list[str]:
    return [_epe(summary[region]["epe"]) for region in REGIONS] + [_share(summary[r]["outliers"]) for r in REGIONS]


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown table: the first column (names) left-aligned, the numbers right-aligned."""
    rule = "|---|" + "--:|" * (len(header) - 1)
    return ["| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(row) + " |" for row in rows]


def format_flow_report(report: dict) -> str:
    """Markdown tables of an evaluate_flow report and/or its "timing" (a time_estimators report)."""
    lines = []
    region_header = ["EPE all", "EPE real", "EPE virtual*", f">{OUTLIER_PX:g} px all", "real", "virtual*"]
    if "estimators" in report:
        results = report["estimators"]
        scenes = ", ".join(report["scenes"])
        lines += [
            f"End-point error (px) against the dataset's flow, split {report['split']}, scenes {scenes}, "
            f"cameras {', '.join(report['cameras'])}; micro averages over pixels.",
            "",
        ]
        rows = []
        for label, result in results.items():
            means = result["sequence_means"]
            rows.append(
                [label, str(result["pairs"]), *_region_cells(result["overall"]),
                 _epe(means["real"]["epe"]), _epe(means["virtual"]["epe"]), str(means["all"]["sequences"])]
            )  # fmt: skip
        lines += _table(["estimator", "pairs", *region_header, "seq. mean EPE real", "virtual*", "sequences"], rows)
        for title, group in (("scene", "per_scene"), ("camera", "per_camera")):
            rows = [
                [label, name, *_region_cells(summary)]
                for label, result in results.items()
                for name, summary in result[group].items()
            ]
            lines += ["", f"By {title}:", ""] + _table(["estimator", title, *region_header], rows)
        lines += ["", f"*virtual: {report['regions']['virtual']}."]
    if "timing" in report:
        timing = report["timing"]
        if lines:
            lines.append("")
        lines += [
            f"Time per frame pair at {timing['width']}x{timing['height']}, "
            f"{'one thread' if timing['threads'] == 1 else str(timing['threads']) + ' threads'}, "
            f"median of {timing['pairs']} pairs ({timing['cpu_clock']} CPU time; wall time beside it).",
            "",
        ]
        rows = [
            [label, f"{result['cpu_ms']:.1f}", f"{result['wall_ms']:.1f}", f"{1000 / max(result['cpu_ms'], 1e-9):.1f}"]
            for label, result in timing["estimators"].items()
        ]
        lines += _table(["estimator", "CPU ms", "wall ms", "pairs per CPU second"], rows)
        lines += ["", *(f"{label} not timed: {why}." for label, why in timing["skipped"].items())]
    return "\n".join(lines).rstrip() + "\n"


def write_flow_report(report: dict, json_path: Path | None = None, markdown_path: Path | None = None) -> None:
    """The report as JSON and/or Markdown files, each written atomically."""
    if json_path is not None:
        write_text(Path(json_path), json.dumps(report, indent=2) + "\n")
    if markdown_path is not None:
        write_text(Path(markdown_path), format_flow_report(report))
