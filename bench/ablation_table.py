"""A results plan's runs scored on selection sets, to choose between them without looking at the unseen scenes.

`marvis results` trains every run once per seed (studies/lme/plan.toml gives each LME setting three).
This script scores every seed's best.pt (itself chosen on val) on the selection sets, seen-scene data that no
run trained on, and prints one row per run: the selection IoU, the in-domain and the unseen IoU, each as
mean +- standard deviation over seeds (n - 1 in the denominator). The run to keep is the one with the best
selection mean; the unseen column is reported, never used to choose.

Run: .venv/bin/python bench/ablation_table.py --runs runs/lme_ablation \
         --selection data/dataset:val data/dataset_flow:test [--markdown runs/lme_ablation/table.md]
A selection set is ROOT:SPLIT[:SCENE,SCENE]; the selection IoU is the mean of the sets' IoUs.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from marvis.training.evaluate import evaluate


def selection_sets(texts: list[str]) -> list[tuple[str, str, tuple[str, ...]]]:
    sets = []
    for text in texts:
        root, split, *scenes = text.split(":")
        sets.append((root, split, tuple(scenes[0].split(",")) if scenes else ()))
    return sets


def spread(values: list[float]) -> str:
    if len(values) < 2:
        return f"{100 * values[0]:.2f}"
    return f"{100 * statistics.mean(values):.2f} +- {100 * statistics.stdev(values):.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, required=True, help="a marvis results --out directory")
    parser.add_argument("--selection", nargs="+", required=True, help="ROOT:SPLIT[:SCENES] sets to choose on")
    parser.add_argument("--cache-dir", default=None, help="feature cache (default RUNS/feature_cache)")
    parser.add_argument("--markdown", type=Path, help="also write the table here")
    args = parser.parse_args()
    cache_dir = args.cache_dir or str(args.runs / "feature_cache")
    runs: dict[str, dict[str, list]] = {}
    for result_path in sorted(args.runs.glob("*/seed_*/result.json")):
        result = json.loads(result_path.read_text())
        best = result_path.parent / "best.pt"
        scores = [
            evaluate(best, [root], split, cache_dir, workers=1, scenes=scenes)["overall"]["iou"]
            for root, split, scenes in selection_sets(args.selection)
        ]
        row = runs.setdefault(result["name"], {"selection": [], "in_domain": [], "unseen": [], "names": []})
        row["selection"].append(statistics.mean(scores))
        row["in_domain"].append(result["in_domain"]["iou"])
        row["unseen"].append(result["unseen"]["iou"])
        row["names"].append(f"seed {result['seed']}")
        print(f"{result['name']} seed {result['seed']}: selection {[round(100 * s, 2) for s in scores]}", flush=True)
    lines = [
        f"Selection sets: {', '.join(args.selection)} (mean of their IoUs); mean +- std over seeds, IoU in percent.",
        "",
        "| Run | Seeds | Selection IoU | In-domain IoU | Unseen IoU |",
        "|---|---:|---:|---:|---:|",
    ]
    best = max(runs, key=lambda name: statistics.mean(runs[name]["selection"]))
    for name, row in runs.items():
        label = f"**{name}** (chosen)" if name == best else name
        lines.append(
            f"| {label} | {len(row['names'])} | {spread(row['selection'])} | {spread(row['in_domain'])} | "
            f"{spread(row['unseen'])} |"
        )
    table = "\n".join(lines)
    print(table)
    if args.markdown:
        args.markdown.write_text(table + "\n")


if __name__ == "__main__":
    main()
