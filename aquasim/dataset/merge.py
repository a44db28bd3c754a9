"""`aquasim merge`: the shard outputs of one `aquasim dataset build` job -> one dataset with one manifest.

Shards are merged only when they provably belong together: the same job.json
but for the shard, the same shard count, every index exactly once, no sequence
twice, each shard holding exactly the sequences its plan gives it, and one
aquasim and Blender version. Files are hard-linked into the output when it is
on the same file system (no copy, no extra space; rendered files are only ever
replaced, never changed in place) and copied otherwise; the manifest comes last.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from aquasim.contract.files import write_bytes
from aquasim.contract.layout import read_manifest, write_manifest
from aquasim.dataset.build import RECORD_KIND, Shard, plan_dataset
from aquasim.dataset.config import config_from_record
from aquasim.errors import AquaSimError
from aquasim.render.jobs import JOB_FILE, prepare_output


@dataclass(frozen=True)
class _ShardOutput:
    root: Path
    record: dict
    shard: Shard
    manifest: dict


def _read_shard(root: Path) -> _ShardOutput:
    job = root / JOB_FILE
    try:
        record = json.loads(job.read_text())
    except FileNotFoundError:
        raise AquaSimError(f"{root}: no {JOB_FILE}, so not the output of `aquasim dataset build --shard I/N`") from None
    except json.JSONDecodeError as exc:
        raise AquaSimError(f"{job}: not valid JSON ({exc})") from None
    if not isinstance(record, dict) or record.get("kind") != RECORD_KIND:
        raise AquaSimError(f"{job}: not the job of `aquasim dataset build` (an `aquasim render` output?)")
    shard = record.get("shard")
    if not (
        isinstance(shard, list)
        and len(shard) == 2
        and all(isinstance(v, int) for v in shard)
        and 0 <= shard[0] < shard[1]
    ):
        raise AquaSimError(f"{job}: shard is {shard!r}; only outputs of `dataset build --shard I/N` can be merged")
    if not (root / "manifest.json").is_file():
        raise AquaSimError(
            f"{root}: no manifest.json, so shard {shard[0]}/{shard[1]} is not finished; rerun its "
            f"`aquasim dataset build --shard {shard[0]}/{shard[1]}` command, which resumes"
        )
    return _ShardOutput(root, record, Shard(*shard), read_manifest(root))


def _check_together(outputs: list[_ShardOutput]) -> None:
    first = outputs[0]
    job_of = {k: v for k, v in first.record.items() if k != "shard"}
    for other in outputs[1:]:
        theirs = {k: v for k, v in other.record.items() if k != "shard"}
        if theirs != job_of:
            changed = sorted(k for k in set(job_of) | set(theirs) if job_of.get(k) != theirs.get(k))
            raise AquaSimError(
                f"{first.root} and {other.root} are shards of different jobs (their {JOB_FILE} "
                f"differ in: {', '.join(changed)})"
            )
        if other.shard.count != first.shard.count:
            raise AquaSimError(
                f"{first.root} is shard {first.shard} but {other.root} is shard {other.shard}: shard counts differ"
            )
    by_index: dict[int, Path] = {}
    for output in outputs:
        if output.shard.index in by_index:
            raise AquaSimError(
                f"overlapping shards: {by_index[output.shard.index]} and {output.root} are both shard {output.shard}"
            )
        by_index[output.shard.index] = output.root
    missing = [f"{i}/{first.shard.count}" for i in range(first.shard.count) if i not in by_index]
    if missing:
        raise AquaSimError(f"shard {', '.join(missing)} missing: pass the output directory of every shard")
    seen: dict[str, Path] = {}
    for output in outputs:
        for seq in output.manifest["sequences"]:
            if seq["id"] in seen:
                raise AquaSimError(f"overlapping shards: {seq['id']} is in both {seen[seq['id']]} and {output.root}")
            seen[seq["id"]] = output.root
    versions = {
        (o.manifest["generator"].get("aquasim"), o.manifest["generator"].get("blender")): o.root for o in outputs
    }
    if len(versions) > 1:
        described = "; ".join(f"{root}: aquasim {a}, Blender {b}" for (a, b), root in versions.items())
        raise AquaSimError(f"inconsistent shards, made by different versions: {described}")


def _check_against_plan(outputs: list[_ShardOutput]) -> list:
    """Each shard holds exactly its share of the job's plan (ids, seeds, lengths, splits); returns the plan."""
    plans = plan_dataset(config_from_record(outputs[0].record["config"], str(outputs[0].root / JOB_FILE)))
    for output in outputs:
        expected = [(p.seq_id, p.seed, p.n_frames, p.split) for p in output.shard.select(plans)]
        held = [(s["id"], s["seed"], len(s["frames"]), s["split"]) for s in output.manifest["sequences"]]
        if held != expected:
            wrong = next((h for h, e in zip(held, expected) if h != e), None)
            detail = f"first difference: {wrong[0]}" if wrong else f"{len(held)} sequences, planned {len(expected)}"
            raise AquaSimError(
                f"{output.root}/manifest.json: does not hold what its job plans for shard {output.shard} ({detail})"
            )
    return plans


def _link_or_copy(source: Path, target: Path) -> None:
    if target.exists():
        if os.path.samefile(source, target) or source.read_bytes() == target.read_bytes():
            return  # a rerun of an interrupted merge
        raise AquaSimError(f"{target}: exists and differs from {source}; merge into a new --out")
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, target)  # appears complete or not at all
    except OSError:
        write_bytes(target, source.read_bytes())  # another file system: an atomic copy


def merge_shards(shard_roots: list[Path], out: Path, command: str = "", overwrite: bool = False) -> Path:
    """Check the shards belong together, link their sequences into out, write out's manifest; returns its path."""
    if not shard_roots:
        raise AquaSimError("merge: name the output directory of every shard")
    outputs = [_read_shard(Path(root)) for root in shard_roots]
    _check_together(outputs)
    plans = _check_against_plan(outputs)
    resolved_out = Path(out).resolve()
    for output in outputs:
        if resolved_out == output.root.resolve() or output.root.resolve() in resolved_out.parents:
            raise AquaSimError(f"--out {out}: is inside shard {output.root}; choose a directory outside the shards")
    record = {k: v for k, v in outputs[0].record.items() if k != "shard"} | {"shard": None}
    prepare_output(Path(out), record, overwrite)
    entries = {}
    for output in outputs:
        for seq in output.manifest["sequences"]:
            for source in sorted((output.root / seq["id"]).rglob("*")):
                if source.is_file() and not (source.name.startswith(".") and ".tmp" in source.name):
                    _link_or_copy(source, Path(out) / source.relative_to(output.root))
            entries[seq["id"]] = seq
    generator = outputs[0].manifest["generator"]
    return write_manifest(
        Path(out),
        [entries[p.seq_id] for p in plans],
        command=command,
        blender=generator.get("blender", "unknown"),
        aquasim=generator.get("aquasim", "unknown"),
    )
