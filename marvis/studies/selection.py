"""Model selection by a validation that stands for new domains: leave-one-look-out, and how well each signal ranks.

A val split drawn from the looks a model trains on says how it does on those looks, not on looks it never saw.
Leave-one-look-out validation (DomainBed's leave-one-domain-out, Gulrajani and Lopez-Paz, ICLR 2021) trains a
run once more per seen look with that look held out, and scores each such fold on its held-out look's train and
val sequences (never its test split, which is the in-domain test): every seen look serves once as a new domain,
and the run's new-domain score is the mean over its folds. Whether a signal chooses well is measured, not
assumed: over a study's candidates (every run and seed), the rank correlation (Spearman) of each signal with
the candidates' IoU on the unseen looks, with a bootstrap interval over candidates, and the candidate it picks.
"""

import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
from scipy.stats import rankdata, spearmanr

from marvis.data.manifest import read_manifest
from marvis.errors import MarvisError
from marvis.nn.metrics import PixelCounts
from marvis.training.checkpoint import read_checkpoint
from marvis.training.evaluate import evaluate, finite
from marvis.training.train import TrainConfig, train

#: The splits of a held-out look that score its fold: all but test, which stays the in-domain test.
FOLD_SPLITS = ("train", "val")
#: The signals a candidate can be chosen by (signal_values reads each from a result.json).
SIGNALS = ("in-look val", "in-look val, last epoch", "leave-one-look-out")
SELECTION_RESAMPLES = 2000
SELECTION_SEED = 0
COUNT_FIELDS = tuple(f.name for f in fields(PixelCounts))


def fold_name(look: tuple[str, ...]) -> str:
    """A held-out look's name: its scene, or its scenes joined by '+' (a family, as harbor and harbor_jerlov)."""
    return "+".join(look)


def fold_dir(run_dir: Path, look: tuple[str, ...]) -> Path:
    """Where the fold that holds `look` out is trained: beside the run's own checkpoints."""
    return Path(run_dir) / f"without_{fold_name(look)}"


def fold_config(config: TrainConfig, look: tuple[str, ...]) -> TrainConfig:
    """The run's training config with the scenes of `look` left out (training and validation alike)."""
    if not set(look) <= set(config.scenes):
        raise MarvisError(f"leave-one-look-out: {list(look)} are not all among the run's scenes {list(config.scenes)}")
    scenes = tuple(scene for scene in config.scenes if scene not in look)
    return replace(config, scenes=scenes, out=str(fold_dir(Path(config.out), look)))


def score_fold(config: TrainConfig, look: tuple[str, ...], data: str, device: str) -> dict:
    """Train (or resume) the fold without `look`, then score its best checkpoint on the look's train and val
    sequences: IoU, F1, the fold's own val IoU and every scored sequence's pixel counts."""
    fold = fold_config(config, look)
    last = Path(fold.out) / "last.pt"
    if not last.is_file() or read_checkpoint(last)["epoch"] < fold.epochs:
        train(replace(fold, resume=last.is_file(), device=device))
    best = Path(fold.out) / "best.pt"
    common = {"cache_dir": fold.cache_dir, "batch_size": fold.batch_size, "workers": fold.workers, "device": device}
    held_out = {s.split for s in read_manifest(data).sequences if s.scene in look}
    reports = [evaluate(best, [data], split, scenes=look, **common) for split in FOLD_SPLITS if split in held_out]
    if not reports:
        raise MarvisError(f"leave-one-look-out: {data} has no {' or '.join(FOLD_SPLITS)} sequence of {list(look)}")
    rows = sorted((row for report in reports for row in report["per_sequence"]), key=lambda row: row["id"])
    counts = sum((PixelCounts(*(row[key] for key in COUNT_FIELDS)) for row in rows), PixelCounts())
    payload = read_checkpoint(best)
    return finite(
        {
            "look": list(look),
            "scenes": list(fold.scenes),
            "iou": counts.iou(),
            "f1": counts.f1(),
            "best_epoch": payload["epoch"],
            "val_iou": payload["best_val_iou"],
            "per_sequence": rows,
        }
    )


def add_leave_one_look_out(
    config: TrainConfig, data: str, result: dict, device: str, looks: tuple[tuple[str, ...], ...]
) -> bool:
    """Adds the folds that result["leave_one_look_out"] lacks (one per look: a scene, or a family of scenes held
    out together) and their mean, the run's new-domain IoU; whether anything was added. A rerun resumes an
    interrupted fold and skips finished ones."""
    if len(looks) < 2:
        raise MarvisError(f"leave-one-look-out needs two or more looks to hold out, got {[list(x) for x in looks]}")
    folds = result.setdefault("leave_one_look_out", {}).setdefault("folds", {})
    missing = [look for look in looks if fold_name(look) not in folds]
    for look in missing:
        folds[fold_name(look)] = score_fold(config, look, data, device)
    values = [folds[fold_name(look)]["iou"] for look in looks if folds[fold_name(look)]["iou"] is not None]
    result["leave_one_look_out"]["iou"] = float(np.mean(values)) if values else None
    result["leave_one_look_out"]["std"] = float(np.std(values, ddof=1)) if len(values) > 1 else None
    return bool(missing)


def last_epoch_val_iou(run_dir: Path) -> float | None:
    """The in-look val IoU of the run's last epoch (what choosing no checkpoint at all would go by)."""
    value = read_checkpoint(Path(run_dir) / "last.pt")["history"][-1]["val_iou"]
    return None if value is None or math.isnan(value) else float(value)


def signal_values(result: dict) -> dict[str, float | None]:
    """A candidate's value of every signal (None where result.json does not hold it)."""
    return {
        "in-look val": result.get("val_iou"),
        "in-look val, last epoch": result.get("last_val_iou"),
        "leave-one-look-out": result.get("leave_one_look_out", {}).get("iou"),
    }


def spearman(signal: np.ndarray, target: np.ndarray) -> float | None:
    """Spearman's rank correlation (ties share their mean rank); None where either side is constant."""
    if len(signal) < 3 or np.ptp(signal) == 0 or np.ptp(target) == 0:
        return None
    return float(spearmanr(signal, target).statistic)


def spearman_interval(signal: np.ndarray, target: np.ndarray) -> list[float] | None:
    """95% percentile interval of Spearman's rho under resampling the candidates with replacement: every draw's
    rho at once, as the correlation of its rows' ranks (ties share their mean rank); a draw with a constant side
    has none, as in spearman()."""
    if len(signal) < 3:
        return None
    draws = np.random.default_rng(SELECTION_SEED).integers(0, len(signal), size=(SELECTION_RESAMPLES, len(signal)))
    ranks = [rankdata(np.asarray(side)[draws], axis=1) for side in (signal, target)]
    centred = [rank - rank.mean(axis=1, keepdims=True) for rank in ranks]
    spread = np.sqrt((centred[0] ** 2).sum(axis=1) * (centred[1] ** 2).sum(axis=1))
    defined = spread > 0
    if not defined.any():
        return None
    rho = (centred[0] * centred[1]).sum(axis=1)[defined] / spread[defined]
    return [float(bound) for bound in np.percentile(rho, [2.5, 97.5])]


def selection(summaries: list[dict], target: str = "unseen") -> dict:
    """Per signal, over the candidates (every run and seed) that have it: Spearman's rho with their `target` IoU
    and its interval, and the candidate the signal picks (its highest value) with that candidate's IoU and rank
    by IoU (1 = the best there is); `best` is the candidate with the highest IoU, which no signal may use."""
    candidates = [r for summary in summaries for r in summary["per_seed"] if r[target]["iou"] is not None]
    if not candidates:
        return {}
    scores = np.array([result[target]["iou"] for result in candidates])
    order = np.argsort(-scores, kind="stable")
    rank = {int(index): position + 1 for position, index in enumerate(order)}

    def name(index: int) -> dict:
        chosen = candidates[index]
        return {"name": chosen["name"], "seed": chosen["seed"], "iou": float(scores[index]), "rank": rank[index]}

    table = {}
    for signal in SIGNALS:
        have = [i for i, result in enumerate(candidates) if signal_values(result)[signal] is not None]
        if not have:
            continue
        values = np.array([signal_values(candidates[i])[signal] for i in have])
        picked = have[int(np.argmax(values))]
        table[signal] = {
            "candidates": len(have),
            "spearman": spearman(values, scores[have]),
            "interval": spearman_interval(values, scores[have]),
            "picks": name(picked),
        }
    return {"target": target, "candidates": len(candidates), "best": name(int(order[0])), "signals": table}


def selection_section(chosen: dict) -> str:
    """The report's section on model selection: what each signal ranks and picks."""
    if not chosen.get("signals"):
        return ""
    rows = []
    for signal, row in chosen["signals"].items():
        rho = "n/a" if row["spearman"] is None else f"{row['spearman']:+.2f}"
        interval = "n/a" if row["interval"] is None else f"[{row['interval'][0]:+.2f}, {row['interval'][1]:+.2f}]"
        picks = row["picks"]
        rows.append(
            f"| {signal} | {row['candidates']} | {rho} | {interval} | {picks['name']} seed {picks['seed']} | "
            f"{100 * picks['iou']:.2f} | {picks['rank']} of {chosen['candidates']} |"
        )
    best = chosen["best"]
    return "\n".join(
        [
            "## Model selection",
            "",
            f"How well each selection signal ranks the {chosen['candidates']} candidates (every run and seed) by their "
            f"IoU on the unseen looks: Spearman's rho with a 95% bootstrap interval over candidates, and the "
            f"candidate each signal would ship. The best candidate by unseen IoU is {best['name']} seed "
            f"{best['seed']} ({100 * best['iou']:.2f}); no signal sees it.",
            "",
            "| Signal | Candidates | Spearman | Interval | Picks | Its unseen IoU | Its rank |",
            "|---|---:|---:|---:|---|---:|---:|",
            *rows,
            "",
        ]
    )
