"""`aquasim dataset build`: a config -> a plan of sequences -> worker processes (or Ray) -> manifest -> summary.

The plan is a pure function of the config: every sequence's scene, seed,
length, camera placement and split are fixed before anything renders, so a
shard (`--shard I/N`), a Ray task or a rerun after kill -9 renders exactly
the bytes a serial run would. The output is guarded like `aquasim render`'s:
job.json records the config, a rerun of the same one resumes, another one is
refused.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aquasim import __version__
from aquasim.contract.files import read_png
from aquasim.contract.layout import CAMERAS, SPLITS, assign_splits, sequence_id, write_manifest
from aquasim.dataset.config import STRATIFY_FIELDS, DatasetConfig
from aquasim.dataset.workers import (
    DEFAULT_FRAMES_PER_WORKER,
    FrameCallback,
    SequencePlan,
    WorkerFailed,
    render_planned_sequences,
)
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.render.distortion import lens_remaps
from aquasim.render.jobs import optional_layers, prepare_output, sequence_entry, sequence_seeds
from aquasim.render.settings import RenderSettings
from aquasim.scene.spec import SCENES_DIR, available_scenes, load_scene, sample_scene, with_overrides

RECORD_KIND = "aquasim dataset build"
LOW_DISK_BYTES = 64 * 2**20

#: A backend renders plans into root and returns how many worker processes it started.
Backend = Callable[[list[SequencePlan], RenderSettings, Path, int, FrameCallback], int]


def frame_counts(low: int, high: int, count: int, total: int | None, seed: int) -> list[int]:
    """Each sequence's length, drawn in [low, high] from the seed; with total, nudged a frame at a time to add up."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    lengths = rng.integers(low, high + 1, size=count)
    if total is not None:
        order = rng.permutation(count)
        while (gap := total - int(lengths.sum())) != 0:
            step = 1 if gap > 0 else -1
            movable = [i for i in order if low <= lengths[i] + step <= high]
            if not movable:
                raise ValueError(f"{count} sequences of {low}..{high} frames cannot add up to {total}")
            for i in movable[: abs(gap)]:
                lengths[i] += step
    return [int(n) for n in lengths]


def plan_dataset(config: DatasetConfig) -> list[SequencePlan]:
    """Every sequence of the config, scene by scene, with its split (config.split_ratios, shuffled by the seed)."""
    count = config.n_sequences
    seeds = sequence_seeds(config.seed, count)
    lengths = frame_counts(*config.frames_per_sequence, count, config.total_frames, config.seed)
    places = [
        (scene, {"alternate": ("above", "below")[k % 2], "scene": None}.get(mode, mode))
        for scene, mode in ((scene, config.camera_of(scene)) for scene in config.scenes)
        for k in range(config.sequences_per_scene)
    ]
    splits = stratified_splits(places, config)
    plans = []
    for s, scene in enumerate(config.scenes):
        for k in range(config.sequences_per_scene):
            i = s * config.sequences_per_scene + k
            plans.append(
                SequencePlan(
                    index=i,
                    scene=scene,
                    seq_id=sequence_id(scene, k),
                    seed=seeds[i],
                    n_frames=lengths[i],
                    camera=places[i][1],
                    split=splits[i],
                    virtual_labels=config.virtual_labels,
                    scene_overrides=config.scene_overrides(scene),
                )
            )
    return plans


def stratified_splits(places: list[tuple[str, str | None]], config: DatasetConfig) -> list[str]:
    """Each sequence's split: over the whole job, or within each group of config.split_stratify's fields."""
    if not config.split_stratify:
        return assign_splits(len(places), config.seed, config.split_ratios)
    fields = [STRATIFY_FIELDS.index(field) for field in config.split_stratify]
    keys = [tuple(place[f] for f in fields) for place in places]
    groups = list(dict.fromkeys(keys))  # in the order they first appear, so the plan follows the config
    splits: list[str] = [""] * len(places)
    for g, key in enumerate(groups):
        members = [i for i, other in enumerate(keys) if other == key]
        for i, split in zip(members, assign_splits(len(members), [config.seed, g], config.split_ratios)):
            splits[i] = split
    return splits


@dataclass(frozen=True)
class Shard:
    """Shard index of count (index from 0, like SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX)."""

    index: int
    count: int

    @classmethod
    def parse(cls, text: str) -> Shard:
        parts = text.split("/")
        if len(parts) != 2 or not all(p.isdigit() for p in parts) or not int(parts[0]) < int(parts[1]):
            raise AquaSimError(
                f"--shard {text!r}: expected I/N with 0 <= I < N, e.g. 0/4 (I counts from 0, "
                f"like SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX)"
            )
        return cls(int(parts[0]), int(parts[1]))

    def select(self, plans: list[SequencePlan]) -> list[SequencePlan]:
        """Every count-th sequence from the index-th on: deterministic, and it spreads each scene over shards."""
        if self.count > len(plans):
            raise AquaSimError(f"--shard {self}: the config has {len(plans)} sequences, so at most {len(plans)} shards")
        return plans[self.index :: self.count]

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"


def scene_digests(config: DatasetConfig) -> dict[str, str]:
    """sha256 of each scene as the config renders it (extends and overrides merged in): a job.json with them
    refuses a resume after a change."""
    missing = [s for s in config.scenes if not (SCENES_DIR / f"{s}.toml").is_file()]
    if missing:
        raise AquaSimError(
            f"scenes {', '.join(missing)}: no scene file in {SCENES_DIR} (known: "
            f"{', '.join(available_scenes())}); add them or remove them from the config"
        )
    digests = {}
    for scene in config.scenes:
        spec = with_overrides(load_scene(scene), config.scene_overrides(scene))
        resolved = json.dumps({"name": spec.name, "sections": spec.sections, "objects": spec.objects}, sort_keys=True)
        digests[scene] = hashlib.sha256(resolved.encode()).hexdigest()
    return digests


def build_record(
    config: DatasetConfig, scenes: dict[str, str], shard: Shard | None, only_scenes: tuple[str, ...] = ()
) -> dict:
    """job.json of a build: shards of one job differ only in shard; a build of some scenes names them."""
    record = {
        "kind": RECORD_KIND,
        "config": config.record(),
        "scenes_sha256": scenes,
        "shard": None if shard is None else [shard.index, shard.count],
    }
    return record | ({"only_scenes": list(only_scenes)} if only_scenes else {})


def select_scenes(plans: list[SequencePlan], config: DatasetConfig, only_scenes: tuple[str, ...]) -> list[SequencePlan]:
    """The sequences of only these scenes, each as the whole config draws it (seed, id, split, camera): a held-out
    look rebuilt alone gives the very sequences a study of the whole config scored."""
    unknown = [scene for scene in only_scenes if scene not in config.scenes]
    if unknown:
        raise AquaSimError(
            f"--scenes {','.join(unknown)}: not among {config.name}'s scenes ({', '.join(config.scenes)})"
        )
    return [p for p in plans if p.scene in only_scenes] if only_scenes else plans


class _JobProgress:
    """Frames and sequences of the whole job on one progress line, whichever backend reports them."""

    def __init__(self, plans: list[SequencePlan], stream):
        self.frames_of = {p.seq_id: p.n_frames for p in plans}
        self.done_of = dict.fromkeys(self.frames_of, 0)
        self.sequences_done = 0
        self.bar = Progress(total=sum(self.frames_of.values()), label="frames", stream=stream)

    def __call__(self, seq_id: str, n: int, skipped: bool) -> None:
        n = min(n, self.frames_of[seq_id] - self.done_of[seq_id])  # a retried Ray task reports its frames again
        if n == 0:
            return
        self.done_of[seq_id] += n
        if self.done_of[seq_id] == self.frames_of[seq_id]:
            self.sequences_done += 1
        self.bar.advance(n, skipped=skipped, note=f"sequences {self.sequences_done}/{len(self.frames_of)} {seq_id} ")


def render_serially(
    plans: list[SequencePlan], settings: RenderSettings, root: Path, frames_per_worker: int, on_frames: FrameCallback
) -> int:
    """The local backend: one worker process at a time (Cycles already uses every core), each rendering
    consecutive sequences until it has frames_per_worker frames."""
    return render_planned_sequences(plans, settings, root, frames_per_worker, on_frames)


@dataclass
class SceneSummary:
    sequences: int = 0
    frames: int = 0
    cameras: dict[str, int] = field(default_factory=dict)
    virtual_pixels: int = 0
    pixels: int = 0


@dataclass
class BuildSummary:
    root: Path
    manifest: Path
    frames: int
    rendered: int
    skipped: int
    workers: int
    seconds: float
    disk_bytes: int
    splits: dict[str, int]
    scenes: dict[str, SceneSummary]

    def text(self) -> str:
        minutes, seconds = divmod(int(round(self.seconds)), 60)
        split_text = ", ".join(f"{name} {self.splits.get(name, 0)}" for name in SPLITS)
        width = max([12, *map(len, self.scenes)])  # the scene column fits its longest name
        lines = [
            f"{self.root}: {sum(s.sequences for s in self.scenes.values())} sequences ({split_text}), "
            f"{self.frames} stereo frames ({self.rendered} rendered now, {self.skipped} already done) "
            f"in {minutes}m{seconds:02d}s, {self.workers} worker processes",
            f"{'scene':{width}s} {'sequences':>9s} {'cameras':>18s} {'frames':>7s} {'virtual':>8s}",
        ]
        for name, s in self.scenes.items():
            cameras = ", ".join(f"{n} {c}" for c, n in sorted(s.cameras.items()))
            lines.append(
                f"{name:{width}s} {s.sequences:9d} {cameras:>18s} {s.frames:7d} "
                f"{100 * s.virtual_pixels / max(s.pixels, 1):7.1f}%"
            )
        lines.append(f"disk used {self.disk_bytes / 2**20:.1f} MiB; manifest {self.manifest}")
        return "\n".join(lines)


def summarize(root: Path, manifest: dict) -> tuple[dict[str, SceneSummary], dict[str, int]]:
    """Per scene: sequences, camera placements, frames and the fraction of virtual pixels (both cameras)."""
    scenes: dict[str, SceneSummary] = {}
    splits: dict[str, int] = {}
    for seq in manifest["sequences"]:
        summary = scenes.setdefault(seq["scene"], SceneSummary())
        scene = json.loads((root / seq["files"]["scene"]).read_text())
        camera = scene.get("parameters", {}).get("drawn", {}).get("rig", {}).get("camera", "unknown")
        summary.cameras[camera] = summary.cameras.get(camera, 0) + 1
        summary.sequences += 1
        summary.frames += len(seq["frames"])
        splits[seq["split"]] = splits.get(seq["split"], 0) + 1
        for frame in seq["frames"]:
            for cam in CAMERAS:
                mask = read_png(root / frame[cam]["mask"])
                summary.virtual_pixels += int(np.count_nonzero(mask == 255))
                summary.pixels += mask.size
    return scenes, splits


def disk_usage_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in Path(root).rglob("*") if p.is_file())


def blender_version_of(root: Path, entries: list[dict]) -> str:
    """The Blender version the workers recorded in scene.json; a dataset must not mix versions."""
    versions: dict[str, str] = {}
    for entry in entries:
        scene = json.loads((root / entry["files"]["scene"]).read_text())
        versions.setdefault(scene.get("blender", "unknown"), entry["id"])
    if len(versions) > 1:
        mixed = ", ".join(f"{v} ({seq} and others)" for v, seq in versions.items())
        raise AquaSimError(
            f"{root}: sequences were rendered by different Blender versions: {mixed}; rerender into a new --out"
        )
    return next(iter(versions), "unknown")


def build_dataset(
    config: DatasetConfig,
    root: Path,
    shard: Shard | None = None,
    backend: Backend = render_serially,
    frames_per_worker: int = DEFAULT_FRAMES_PER_WORKER,
    overwrite: bool = False,
    command: str = "",
    stream=sys.stderr,
    only_scenes: tuple[str, ...] = (),
) -> BuildSummary:
    """Render the config's sequences (or a shard's share, or only_scenes' sequences) into root, then write
    manifest.json; resumable."""
    if frames_per_worker < 1:
        raise AquaSimError(f"--frames-per-worker {frames_per_worker}: must be at least 1")
    start = time.monotonic()
    scenes = scene_digests(config)
    plans = select_scenes(plan_dataset(config), config, only_scenes)
    if shard is not None:
        plans = shard.select(plans)
    check_lenses(config, plans)
    prepare_output(root, build_record(config, scenes, shard, only_scenes), overwrite)
    progress = _JobProgress(plans, stream)
    settings = config.settings
    try:
        workers = backend(plans, settings, root, frames_per_worker, progress)
    except WorkerFailed as exc:
        complete = sum(progress.done_of.values())
        free = shutil.disk_usage(root).free
        disk = f" (only {free / 2**20:.0f} MiB free on {root}'s file system)" if free < LOW_DISK_BYTES else ""
        raise AquaSimError(
            f"stopped: {exc}{disk}; {complete} of {progress.bar.total} frames are complete and "
            f"kept; rerun the same command to resume"
        ) from None
    specs = {scene: with_overrides(load_scene(scene), config.scene_overrides(scene)) for scene in config.scenes}
    entries = [
        sequence_entry(
            sample_scene(specs[p.scene], p.seed, p.n_frames, settings.width, settings.height, p.camera),
            p.seq_id,
            p.split,
            optional_layers(p.virtual_labels),
        )
        for p in plans
    ]
    manifest_path = write_manifest(
        root, entries, command=command, blender=blender_version_of(root, entries), aquasim=__version__
    )
    scenes, splits = summarize(root, json.loads(manifest_path.read_text()))
    return BuildSummary(
        root=root,
        manifest=manifest_path,
        frames=progress.bar.total,
        rendered=progress.bar.done - progress.bar.skipped,
        skipped=progress.bar.skipped,
        workers=workers,
        seconds=time.monotonic() - start,
        disk_bytes=disk_usage_bytes(root),
        splits=splits,
        scenes=scenes,
    )


def check_lenses(config: DatasetConfig, plans: list[SequencePlan]) -> None:
    """Every sequence's drawn lenses, checked before anything renders: a lens that folds its image over would
    otherwise stop the build at that sequence, hours in. Sampling a scene draws nothing from Blender."""
    specs = {scene: with_overrides(load_scene(scene), config.scene_overrides(scene)) for scene in config.scenes}
    width, height = config.resolution
    for p in plans:
        desc = sample_scene(specs[p.scene], p.seed, p.n_frames, width, height, p.camera)
        if any(any(D) for D in desc.distortion):
            try:
                lens_remaps(desc.intrinsics, desc.distortion)
            except AquaSimError as exc:
                raise AquaSimError(
                    f"{config.name}: sequence {p.seq_id} ({p.scene}) draws {exc}; nothing rendered"
                ) from None


def plan_text(config: DatasetConfig, shard: Shard | None = None, only_scenes: tuple[str, ...] = ()) -> str:
    """The plan as a table (what `aquasim dataset plan` prints), for checking a config or a shard before a run."""
    plans = plan_dataset(config)
    chosen = select_scenes(plans, config, only_scenes)
    chosen = shard.select(chosen) if shard else chosen
    width, height = config.resolution
    lines = [
        f"{config.name}: {len(chosen)} of {len(plans)} sequences, {sum(p.n_frames for p in chosen)} stereo "
        f"frames at {width}x{height}, preset {config.preset}, {config.samples} samples, {config.engine}"
        + (f", shard {shard}" if shard else ""),
        f"{'index':>5s}  {'sequence':22s} {'frames':>6s} {'camera':7s} {'split':5s} seed",
    ]
    for p in chosen:
        lines.append(f"{p.index:5d}  {p.seq_id:22s} {p.n_frames:6d} {p.camera or 'scene':7s} {p.split:5s} {p.seed}")
    return "\n".join(lines)
