"""A study's trained runs scored on another dataset's held-out sequences, beside a reference model on the same ones.

Why: a study that changes the training data (the hull study adds the hull view) must show that the views it did
not target do not suffer, on the very sequences an earlier study scored. Every seed's best.pt of every run of the
plan (under its runs directory) is scored by evaluate(), the code of `marvis eval`, on every sequence of --scenes
in --data, and so is --reference. Each run's IoU is the mean ± std over its seeds with the 95% bootstrap interval
over those sequences and the paired difference from the reference on the same draws, as `marvis results` computes
them; overall, per look and per camera placement. Prints a Markdown table; --out keeps the figures as JSON.

Run: .venv/bin/python bench/rescore.py --plan studies/hull/plan.toml --data data/dataset_randomized_horizon_unseen \
         --scenes pond,lake_dusk --reference marvis/weights/marvis.pt --out studies/hull/horizon_unseen.json
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from marvis.data.manifest import read_manifest  # noqa: E402
from marvis.studies.results import (  # noqa: E402
    COUNT_KEYS,
    bootstrap_interval,
    count_metric,
    made_by,
    paired_difference,
    read_plan,
    seed_statistics,
    slug,
)
from marvis.training.evaluate import evaluate  # noqa: E402


def counts_of(reports: list[dict], keep=lambda row: True) -> tuple[list[str], np.ndarray]:
    """The kept sequences' ids and (seeds, sequences, 4) pixel counts of evaluate() reports of one run."""
    ids = [row["id"] for row in reports[0]["per_sequence"] if keep(row)]
    counts = [[[row[key] for key in COUNT_KEYS] for row in report["per_sequence"] if keep(row)] for report in reports]
    if any([row["id"] for row in report["per_sequence"] if keep(row)] != ids for report in reports):
        raise SystemExit("rescore: the seeds were scored on other sequences")
    return ids, np.asarray(counts, dtype=np.float64)


def figures(reports: list[dict], reference: list[dict], keep=lambda row: True) -> dict:
    """IoU per seed, mean ± std, bootstrap interval and the paired difference from the reference."""
    ids, counts = counts_of(reports, keep)
    reference_ids, reference_counts = counts_of(reference, keep)
    if ids != reference_ids:
        raise SystemExit("rescore: the run and the reference were scored on other sequences")
    per_seed = [float(value) for value in count_metric(counts.sum(axis=1), "iou")]
    return {
        **seed_statistics([None if np.isnan(value) else value for value in per_seed]),
        "sequences": len(ids),
        "interval": bootstrap_interval(counts, "iou"),
        "vs_reference": paired_difference(counts, reference_counts, "iou"),
    }


def breakdown(reports: list[dict], reference: list[dict]) -> dict:
    """figures() overall, per look (scene) and per camera placement."""
    rows = reports[0]["per_sequence"]
    result = {"all": figures(reports, reference)}
    for field in ("scene", "camera"):
        for name in sorted({row[field] for row in rows}):
            result[f"{field} {name}"] = figures(reports, reference, lambda row, f=field, n=name: row[f] == n)
    return result


def percent(value) -> str:
    return "n/a" if value is None else f"{100 * value:.2f}"


def cell(figure: dict) -> str:
    low, high = figure["interval"] or (None, None)
    text = f"{percent(figure['mean'])} ± {percent(figure['std'])} [{percent(low)}, {percent(high)}]"
    versus = figure["vs_reference"]
    if versus["difference"] is None:
        return text
    low, high = versus["interval"]
    difference = f"{100 * versus['difference']:+.2f} [{100 * low:+.2f}, {100 * high:+.2f}]"
    return f"{text}; {difference if versus['significant'] else f'n.s. ({difference})'}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--plan", type=Path, required=True, help="the study whose runs are scored")
    parser.add_argument("--data", required=True, help="the dataset holding the other held-out sequences")
    parser.add_argument("--scenes", required=True, help="a,b: its scenes to score, every sequence of each")
    parser.add_argument("--reference", type=Path, required=True, help="a checkpoint to score beside them")
    parser.add_argument("--cache-dir", default="runs/feature_cache_rescore")
    parser.add_argument("--out", type=Path, help="the figures as JSON")
    args = parser.parse_args()
    plan, scenes = read_plan(args.plan), tuple(args.scenes.split(","))

    def score(checkpoint: Path) -> dict:
        return evaluate(checkpoint, [args.data], "all", cache_dir=args.cache_dir, workers=1, scenes=scenes)

    reference = [score(args.reference)]
    runs = []
    for run in plan.runs:
        checkpoints = [plan.out / slug(run["name"]) / f"seed_{seed}" / "best.pt" for seed in plan.seeds_of(run)]
        found = [path for path in checkpoints if path.is_file()]
        if not found:
            continue
        print(f"{run['name']}: {len(found)} seeds", file=sys.stderr)
        reports = [score(path) for path in found]
        runs.append({"name": run["name"], "seeds": [int(p.parent.name.split("_")[1]) for p in found],
                     **breakdown(reports, reference)})  # fmt: skip
    groups = list(runs[0]) if runs else []
    groups = [group for group in groups if group not in ("name", "seeds")]
    print(f"| Model | {' | '.join(groups)} |\n|---|{'---:|' * len(groups)}")
    reference_figures = breakdown(reference, reference)
    print(
        f"| reference: {args.reference} | " + " | ".join(percent(reference_figures[g]["mean"]) for g in groups) + " |"
    )
    for run in runs:
        print(f"| {run['name']} | " + " | ".join(cell(run[g]) for g in groups) + " |")
    if args.out:
        value = {
            **made_by("python " + " ".join(sys.argv), "cpu"),
            "plan": str(args.plan),
            "data": {"root": args.data, "manifest_sha256": read_manifest(args.data).manifest_sha256},
            "scenes": list(scenes),
            "reference": {"checkpoint": str(args.reference), **reference_figures},
            "runs": runs,
        }
        args.out.write_text(json.dumps(value, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
