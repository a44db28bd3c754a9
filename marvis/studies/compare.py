"""`marvis compare`: one run of two studies' results.json files (`marvis results` writes them) that scored the
same test sequences (two builds of a dataset, before and after a change to the data or the code), compared as the
reports compare runs: seed means of micro IoU and a paired bootstrap over the sequences, overall and per camera
placement, viewpoint, wave bin, camera depth and water type."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from marvis.errors import MarvisError
from marvis.studies.results import (
    COUNT_KEYS,
    count_metric,
    depth_bin,
    group_order,
    paired_difference,
    seed_mean,
    view_of,
    wave_bin,
)

PARTS = ("in_domain", "unseen")
#: Fewer sequences than this give no interval: a bootstrap over one or two sequences only repeats them.
MIN_SEQUENCES = 3
#: The groupings of a comparison: name and how a per-sequence row is grouped.
GROUPINGS = (
    ("all", lambda row: "all"),
    ("camera", lambda row: row.get("camera", "unknown")),
    ("view", view_of),
    ("waves", lambda row: wave_bin(row.get("wave_height_m"))),
    ("depth", depth_bin),
    ("water", lambda row: row.get("water_type", "unknown")),
)


def run_seeds(path: Path, name: str) -> list[dict]:
    """The per-seed results of run `name` in a study's results.json (studies/NAME/results.json)."""
    try:
        study = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise MarvisError(f"{path}: no such file; give a study's results.json, which `marvis results` writes") from None
    except (OSError, ValueError) as exc:
        raise MarvisError(f"{path}: not a `marvis results` results.json ({exc})") from None
    summaries = study.get("runs") if isinstance(study, dict) else None
    if not isinstance(summaries, list) or not all(isinstance(s, dict) and "per_seed" in s for s in summaries):
        raise MarvisError(f"{path}: not a `marvis results` results.json (its runs, each with per_seed results)")
    names = [s.get("name") for s in summaries]
    if name not in names:
        raise MarvisError(f"{path}: no run named {name!r}; it has {', '.join(map(repr, names))}")
    return summaries[names.index(name)]["per_seed"]


def compare(seeds: list[dict], baseline: list[dict]) -> list[dict]:
    """One row per part and group present in both: sequence count, each side's seed-mean IoU, the paired
    difference (seeds minus baseline) with its interval (none under MIN_SEQUENCES sequences); groups whose truth
    holds no virtual pixel are left out."""
    rows = []
    for part in PARTS:
        ids, counts, sequence_rows = _part(seeds, part)
        baseline_ids, baseline_counts, _ = _part(baseline, part)
        if ids != baseline_ids:
            raise MarvisError(
                f"the two reports scored other {part.replace('_', '-')} sequences ({len(ids)} and "
                f"{len(baseline_ids)}, {len(set(ids) ^ set(baseline_ids))} not in both); compare runs of one plan's "
                "sequences"
            )
        for grouping, group_of in GROUPINGS:
            groups = sorted({group_of(row) for row in sequence_rows}, key=group_order)
            for group in groups:
                members = [i for i, row in enumerate(sequence_rows) if group_of(row) == group]
                chosen, chosen_baseline = counts[:, members], baseline_counts[:, members]
                if chosen[0, :, 0].sum() + chosen[0, :, 2].sum() == 0:
                    continue  # no virtual pixel: IoU is 0 or undefined on both sides
                difference = paired_difference(chosen, chosen_baseline, "iou")
                if len(members) < MIN_SEQUENCES:
                    difference |= {"interval": None, "significant": False}
                rows.append({
                    "part": part, "grouping": grouping, "group": group, "sequences": len(members),
                    "iou": _mean_iou(chosen), "baseline_iou": _mean_iou(chosen_baseline), **difference,
                })  # fmt: skip
    return rows


def _part(seeds: list[dict], part: str) -> tuple[list[str], np.ndarray, list[dict]]:
    key = f"{part}_per_sequence"
    sequence_rows = seeds[0][key]
    ids = [row["id"] for row in sequence_rows]
    if any([row["id"] for row in result[key]] != ids for result in seeds):
        raise MarvisError(f"the seeds of one run were scored on other {part} sequences")
    counts = np.array([[[row[k] for k in COUNT_KEYS] for row in result[key]] for result in seeds], dtype=np.float64)
    return ids, counts, sequence_rows


def _mean_iou(counts: np.ndarray) -> float | None:
    value = float(seed_mean(count_metric(counts.sum(axis=1), "iou")))
    return None if np.isnan(value) else value


def comparison_table(rows: list[dict]) -> str:
    """The rows as a Markdown table, IoU in percent."""

    def percent(value):
        return "n/a" if value is None else f"{100 * value:.2f}"

    lines = ["| Part | Group | Sequences | IoU | Baseline IoU | Difference [95% interval] |",
             "|---|---|---:|---:|---:|---:|"]  # fmt: skip
    for row in rows:
        if row["difference"] is None:
            difference = "n/a"
        elif row["interval"] is None:
            difference = f"{100 * row['difference']:+.2f} (too few sequences for an interval)"
        else:
            low, high = row["interval"]
            difference = f"{100 * row['difference']:+.2f} [{100 * low:+.2f}, {100 * high:+.2f}]"
            difference = difference if row["significant"] else f"n.s. ({difference})"
        group = row["group"] if row["grouping"] in ("all", "view", "waves") else f"camera {row['group']}"
        lines.append(
            f"| {row['part'].replace('_', '-')} | {group} | {row['sequences']} | {percent(row['iou'])} | "
            f"{percent(row['baseline_iou'])} | {difference} |"
        )
    return "\n".join(lines)
