"""`marvis eval`: IoU, F1, precision and recall of the virtual class on a split, overall and by group.

Groups: each scene, and the rig above or below the water (from each sequence's scene.json).
`per_sequence` keeps every sequence's raw pixel counts, so that intervals over test sequences
(`marvis results`' bootstrap) can be computed from a report without scoring again.
`scenes` and split "all" score a chosen set of scene families whole, as the unseen-domain test does.
Frames of any size are resized to the resolution the checkpoint was trained at (network_settings), where
the network, flow and LME see what they saw in training and what `marvis predict` gives them: both build the
input with FeatureExtractor.pair_features. The masks are resized to that resolution too (nearest), so IoU is
counted at the network's resolution (predict counts it at the frames' own size, on its upsampled logits).
`resolution` scores at another one instead (how a model fares at a camera's own resolution), with
the LME windows fixed in pixels or, with `scale_lme_windows`, scaled by the change of width.
On CUDA the network runs under mixed precision (marvis/device.py); the CPU scores in float32.
With `sheet`, the middle frame of every sequence is drawn with its truth and prediction.
"""

import json
import math
from collections import Counter
from dataclasses import asdict, replace
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader

from marvis.data.features import FeatureSettings
from marvis.data.manifest import read_manifest
from marvis.data.samples import MarvisSamples, loader_workers
from marvis.device import (
    autocast,
    prepare_network,
    resolve_device,
    to_device,
    uses_pinned_memory,
)
from marvis.errors import MarvisError
from marvis.files import write_bytes
from marvis.nn.metrics import PixelCounts
from marvis.training.checkpoint import load_model, network_resolution


@torch.no_grad()
def evaluate(
    checkpoint: str | Path,
    data: list[str],
    split: str = "test",
    cache_dir: str = "runs/feature_cache",
    batch_size: int = 8,
    workers: int = 2,
    device: str = "cpu",
    scenes: tuple[str, ...] = (),
    sheet: Path | None = None,
    resolution: tuple[int, int] | None = None,
    scale_lme_windows: bool = False,
) -> dict:
    run_on = resolve_device(device)
    model, features, payload = load_model(checkpoint)
    features = network_settings(checkpoint, features, payload, resolution, scale_lme_windows)
    model = prepare_network(model, run_on)
    samples = MarvisSamples([read_manifest(root) for root in data], split, features, Path(cache_dir), scenes=scenes)
    overall, per_scene, per_camera, per_sequence, rows = PixelCounts(), {}, {}, {}, []
    for batch in DataLoader(samples, batch_size, **loader_workers(workers), pin_memory=uses_pinned_memory(run_on)):
        with autocast(run_on):
            predicted = (model(to_device(batch["input"], run_on)).float() > 0).cpu()
        for x, prediction, mask, index in zip(
            batch["input"], predicted, batch["mask"] > 0.5, batch["index"].tolist(), strict=True
        ):
            sequence = samples.sequence_of(index)
            if sheet is not None and samples.items[index][2] == len(sequence.frames) // 2:
                rows.append((sequence.id, x[: features.image_channels], mask[0], prediction[0]))
            overall.update(prediction, mask)
            per_scene.setdefault(sequence.scene, PixelCounts()).update(prediction, mask)
            per_camera.setdefault(sequence.camera, PixelCounts()).update(prediction, mask)
            per_sequence.setdefault(samples.items[index][:2], PixelCounts()).update(prediction, mask)
    height, width = samples[0]["mask"].shape[-2:]
    frames_of = Counter(item[:2] for item in samples.items)
    if sheet is not None:
        write_sheet(rows, Path(sheet))
    return {
        "checkpoint": str(checkpoint),
        "epoch": payload.get("epoch"),
        "split": split,
        "scenes": list(scenes) or sorted(per_scene),
        "samples": len(samples),
        "resolution": [width, height],
        "lme_windows": list(features.windows_at(width)),
        "overall": overall.summary(),
        "per_scene": {name: counts.summary() for name, counts in sorted(per_scene.items())},
        "per_camera": {name: counts.summary() for name, counts in sorted(per_camera.items())},
        "per_sequence": sorted(
            (
                _sequence_row(samples.datasets[dataset].sequences[sequence], frames_of[dataset, sequence], counts)
                for (dataset, sequence), counts in per_sequence.items()
            ),
            key=lambda row: row["id"],
        ),
    }


def network_settings(
    checkpoint: str | Path,
    settings: FeatureSettings,
    payload: dict,
    resolution: tuple[int, int] | None = None,
    scale_lme_windows: bool = False,
) -> FeatureSettings:
    """The feature settings a checkpoint's network input is prepared with, by eval, predict and export alike.

    Frames are resized to `resolution`, else to the checkpoint's own (network_resolution: the one it was trained
    at; frames as they come for a checkpoint from before it was recorded). The LME windows are fixed in pixels,
    or scaled from the trained width when asked. No EGC maps: only training's loss uses them.
    """
    trained = payload.get("trained_resolution")
    if scale_lme_windows and trained is None:
        raise MarvisError(
            f"{checkpoint} does not record the resolution it was trained at, so its LME windows cannot be scaled; "
            f"retrain it with this marvis or score without scaling"
        )
    return replace(
        settings,
        resolution=tuple(resolution) if resolution is not None else network_resolution(settings, payload),
        lme_window_width=trained[0] if scale_lme_windows else None,
        egc=False,
    )


def _sequence_row(sequence, samples: int, counts: PixelCounts) -> dict:
    return {
        "id": sequence.id,
        "scene": sequence.scene,
        "camera": sequence.camera,
        "wave_height_m": sequence.wave_height_m,
        "pitch_deg": sequence.pitch_deg,
        "mount": sequence.mount,
        "depth_m": sequence.depth_m,
        "water_type": sequence.water_type,
        "environment": sequence.environment,
        "samples": samples,
        **asdict(counts),
        "iou": counts.iou(),
        "f1": counts.f1(),
    }


def write_sheet(rows: list, path: Path) -> None:
    """One row per sequence: the frame, its truth mask, and the prediction coloured by outcome.

    Prediction colours: white = virtual and right, black = real and right, red = called virtual
    but real (false positive), blue = missed virtual (false negative).
    """
    lines = []
    for name, image, truth, prediction in rows:
        frame = (image.clamp(0, 1) * 255).byte().numpy()
        frame = cv2.cvtColor(frame[0], cv2.COLOR_GRAY2BGR) if len(frame) == 1 else frame.transpose(1, 2, 0)[..., ::-1]
        truth, prediction = truth.numpy(), prediction.numpy()
        outcome = np.zeros((*truth.shape, 3), dtype=np.uint8)
        outcome[truth & prediction] = (255, 255, 255)
        outcome[~truth & prediction] = (0, 0, 255)
        outcome[truth & ~prediction] = (255, 0, 0)
        tiles = [np.ascontiguousarray(frame), cv2.cvtColor(truth.astype(np.uint8) * 255, cv2.COLOR_GRAY2BGR), outcome]
        row = np.hstack([np.pad(tile, ((0, 0), (0, 4), (0, 0)), constant_values=128) for tile in tiles])
        label = np.full((18, row.shape[1], 3), 255, dtype=np.uint8)
        cv2.putText(label, f"{name}: frame | truth | prediction", (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        lines += [label, row]
    ok, encoded = cv2.imencode(path.suffix or ".png", np.vstack(lines))
    if not ok:
        raise MarvisError(f"{path}: cannot encode the sheet as {path.suffix or '.png'} (use .png or .jpg)")
    write_bytes(path, encoded.tobytes())


def format_table(report: dict) -> str:
    """The report as an aligned text table (metrics in percent)."""
    lines = [
        f"{report['checkpoint']} (epoch {report['epoch']}) on split {report['split']}: "
        f"{report['samples']} frames at {report['resolution'][0]}x{report['resolution'][1]}"
        + (f", LME windows {', '.join(map(str, report['lme_windows']))}" if report.get("lme_windows") else ""),
        f"{'group':<22}{'IoU':>8}{'F1':>8}{'precision':>11}{'recall':>8}{'virtual px':>12}{'pixels':>10}",
    ]
    rows = [("overall", report["overall"])]
    rows += [(f"scene {name}", metrics) for name, metrics in report["per_scene"].items()]
    rows += [(f"camera {name}", metrics) for name, metrics in report["per_camera"].items()]
    for name, metrics in rows:
        percent = [_percent(metrics[key]) for key in ("iou", "f1", "precision", "recall")]
        lines.append(
            f"{name:<22}{percent[0]:>8}{percent[1]:>8}{percent[2]:>11}{percent[3]:>8}"
            f"{metrics['virtual_pixels']:>12}{metrics['pixels']:>10}"
        )
    return "\n".join(lines)


def _percent(value: float) -> str:
    return "n/a" if math.isnan(value) else f"{100 * value:.2f}"


def finite(value):
    """`value` with every undefined metric (NaN), at any depth of dicts and lists, as None (JSON null)."""
    if isinstance(value, dict):
        return {key: finite(item) for key, item in value.items()}
    if isinstance(value, list):
        return [finite(item) for item in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def report_json(report: dict) -> str:
    """JSON with undefined metrics (NaN) as null, so that any JSON reader parses it."""
    return json.dumps(finite(report), indent=2)
