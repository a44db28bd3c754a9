"""How well the Local Motion Entropy alone tells virtual from real pixels, per flow front end and viewpoint.

The LME is the paper's motion cue: high where the apparent motion is chaotic (virtual images on a moving
surface), low where it is smooth. This prints, for every flow front end asked for, the ROC AUC of the LME map
(7x7, 8 bins, by default the `max` scale MARVIS uses) as a score for "virtual" over the pixels of the chosen sequences
(scikit-learn's roc_auc_score; 0.5: the cue says nothing, under 0.5: it points the wrong way), grouped by the
viewpoint bins of `marvis results`, with the mean LME on real and on virtual pixels. A group with no virtual
pixel (the floor seen from below) has no AUC; its real mean is the false alarm a network has to learn to ignore.

Run: .venv/bin/python bench/lme_separability.py --data data/dataset_randomized --scenes pond lake_dusk \
         --flows dis farneback ground_truth --max-pairs 3
(28 sequences took 21 s of CPU on a 2-core AMD EPYC at --max-pairs 1 with four front ends.) Pixels are those
of frame t of each pair (t, t+1), whose flow file is the dataset's forward flow; the ground-truth front end's flow
at virtual pixels is the surface's motion. `--gap G` pairs frame t with t+G instead (the estimators only: the
dataset's flow spans one frame), which multiplies the motion the histograms see: at 192x108 a frame's motion is
mostly under a pixel.
"""

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import torch
from sklearn.metrics import roc_auc_score

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from marvis.data.features import read_bgr
from marvis.data.manifest import read_manifest  # noqa: E402
from marvis.nn.flow import make_flow_front_end  # noqa: E402
from marvis.nn.lme import LocalMotionEntropy, parse_magnitude_scale  # noqa: E402
from marvis.studies.flow_eval import pair_starts  # noqa: E402
from marvis.studies.results import group_order, view_bin  # noqa: E402


def collect(data: Path, scenes: list[str], flows: list[str], max_pairs: int, scale: str, gap: int) -> dict:
    """{flow: {group: (lme values, virtual flags)}} over cam0 and cam1 of every chosen sequence."""
    dataset = read_manifest(data)
    chosen = [s for s in dataset.sequences if (not scenes or s.scene in scenes) and len(s.frames) > gap]
    if not chosen:
        raise SystemExit(f"no sequence of scenes {scenes} with {gap + 1} frames or more in {data}")
    front_ends = {name: make_flow_front_end(name) for name in flows}
    lme = LocalMotionEntropy(windows=(7,), bins=8, magnitude_scale=scale)
    values = {name: defaultdict(list) for name in flows}
    flags = defaultdict(list)
    started = time.perf_counter()
    for k, sequence in enumerate(chosen, 1):
        group = view_bin(sequence.camera, sequence.pitch_deg, sequence.mount)
        for t in pair_starts(len(sequence.frames) - gap + 1, max_pairs):
            for camera in ("cam0", "cam1"):
                files, following = sequence.frames[t][camera], sequence.frames[t + gap][camera]
                gray = [cv2.cvtColor(read_bgr(dataset.path(f["rgb"])), cv2.COLOR_BGR2GRAY) for f in (files, following)]
                mask = cv2.imread(str(dataset.path(files["mask"])), cv2.IMREAD_GRAYSCALE) > 127
                flags[group].append(mask.ravel())
                for name, front_end in front_ends.items():
                    flow = front_end(*gray, flow_exr=dataset.path(files["flow"]))
                    entropy = lme(torch.from_numpy(np.ascontiguousarray(flow)).permute(2, 0, 1)[None])
                    values[name][group].append(entropy[0, 0].numpy().ravel())
        elapsed = time.perf_counter() - started
        print(f"\r{k}/{len(chosen)} sequences, ETA {elapsed / k * (len(chosen) - k):.0f} s ", end="", file=sys.stderr)
    print(file=sys.stderr)
    return {
        name: {group: (np.concatenate(v), np.concatenate(flags[group])) for group, v in by_group.items()}
        for name, by_group in values.items()
    }


def cell(lme_values: np.ndarray, virtual: np.ndarray) -> str:
    real_mean = lme_values[~virtual].mean()
    if not virtual.any():
        return f"no virtual; real {real_mean:.2f}"
    if virtual.all():
        return f"all virtual; virtual {lme_values.mean():.2f}"
    auc = roc_auc_score(virtual, lme_values)
    return f"{auc:.3f} ({real_mean:.2f} / {lme_values[virtual].mean():.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="a dataset root (manifest.json)")
    parser.add_argument("--scenes", nargs="*", default=[], help="scene names (default: every scene)")
    parser.add_argument(
        "--flows",
        nargs="+",
        default=["dis", "farneback", "ground_truth"],
        help="flow front ends (marvis.nn.flow.FRONT_ENDS)",
    )
    parser.add_argument("--max-pairs", type=int, default=3, help="pairs per sequence and camera, spread evenly")
    parser.add_argument("--scale", default="max", help="the LME's magnitude scale (marvis.nn.lme: max, p95, px:1, ...)")
    parser.add_argument("--gap", type=int, default=1, help="frames from the first image of a pair to the second")
    args = parser.parse_args()
    if args.max_pairs < 1:
        raise SystemExit(f"--max-pairs must be >= 1, got {args.max_pairs}")
    if args.gap < 1:
        raise SystemExit(f"--gap must be >= 1, got {args.gap}")
    if args.gap > 1 and "ground_truth" in args.flows:
        raise SystemExit("--gap above 1 works with estimators only: the dataset's flow (ground_truth) spans one frame")
    try:
        parse_magnitude_scale(args.scale)
    except ValueError as exc:
        raise SystemExit(f"--scale: {exc}") from None
    by_flow = collect(args.data, args.scenes, args.flows, args.max_pairs, args.scale, args.gap)
    groups = sorted({g for by_group in by_flow.values() for g in by_group}, key=group_order)
    print(
        f"LME 7x7, 8 bins, scale {args.scale}; {args.data}, scenes {', '.join(args.scenes) or 'all'}, "
        f"{args.max_pairs} pairs per sequence and camera, frames t and t+{args.gap}"
    )
    print("cells: ROC AUC of the LME for virtual (mean LME on real / on virtual pixels, bits)\n")
    print("| viewpoint (pixels) | " + " | ".join(args.flows) + " |")
    print("|---|" + "---:|" * len(args.flows))
    everything = {name: ([], []) for name in args.flows}
    for group in groups:
        virtual = by_flow[args.flows[0]][group][1]
        cells = []
        for name in args.flows:
            lme_values, flags = by_flow[name][group]
            everything[name][0].append(lme_values)
            everything[name][1].append(flags)
            cells.append(cell(lme_values, flags))
        print(f"| {group} ({virtual.size:,}, {virtual.mean():.0%} virtual) | " + " | ".join(cells) + " |")
    cells = [cell(np.concatenate(v), np.concatenate(f)) for v, f in everything.values()]
    print("| all | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
