"""`marvis export`: the network as ONNX (any height and width), and beside it a JSON of what the pipeline needs.

The ONNX file holds only the network; flow and LME run outside it (OpenCV and marvis/nn/lme.py), so the
sidecar says how to build the input as `marvis predict` and `marvis eval` do (network_settings,
FeatureExtractor.pair_features): the resolution frames are resized to and how, flow front end and preset, LME
windows and bins, the channels in order, their normalisation, and the checkpoint's data and metrics, to tell
one export from another.
The legacy TorchScript exporter (dynamo=False) is used: it needs no onnxscript and exports this
network with dynamic height and width in seconds.
"""

import hashlib
import io
import json
import math
import warnings
from pathlib import Path

import onnx
import torch
from torch import nn

from marvis.data.features import CUE_SCALE_PX, FeatureSettings
from marvis.errors import MarvisError
from marvis.files import write_bytes, write_text
from marvis.nn.cues import HOMOGRAPHY_GRID, HOMOGRAPHY_RANSAC_PX
from marvis.training.checkpoint import load_model
from marvis.training.evaluate import network_settings

OPSET = 17
INPUT_NAME, OUTPUT_NAME = "input", "logits"
SIDECAR_FORMAT = "marvis.onnx"
SIDECAR_VERSION = 1


def onnx_bytes(network: nn.Module, in_channels: int, opset: int = OPSET) -> bytes:
    """The float32 network as an ONNX model (bytes) with dynamic batch, height and width."""
    if opset < OPSET:
        raise MarvisError(f"--opset must be {OPSET} or newer (LayerNormalization), got {opset}")
    dynamic = {0: "batch", 2: "height", 3: "width"}
    buffer = io.BytesIO()
    example = torch.rand(1, in_channels, 64, 96)  # any size: height and width stay symbolic
    with warnings.catch_warnings():
        # The tracer warns that the input check and strided slices become constants of the graph:
        # they only depend on the channel count, which the export fixes.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            network.eval().float().cpu(),
            (example,),
            buffer,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: dynamic, OUTPUT_NAME: dynamic},
            opset_version=opset,
            dynamo=False,
        )
    return buffer.getvalue()


def input_channels(settings: FeatureSettings) -> list[str]:
    image = ["red", "green", "blue"] if settings.image == "rgb" else ["gray"]
    return image + [f"lme_k{window}" for window in settings.lme_windows] + list(settings.cues)


def sidecar(payload: dict, settings: FeatureSettings, checkpoint: Path, model_file: str, opset: int) -> dict:
    """What the pipeline around the ONNX network needs, and which checkpoint it came from; `settings` are the
    network's (network_settings), whose resolution is the one frames are resized to."""
    lme = settings.make_lme()
    history = payload.get("history") or [{}]
    return {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "model": model_file,
        "opset": opset,
        "input": {
            "name": INPUT_NAME,
            "shape": ["batch", settings.in_channels, "height", "width"],
            "dtype": "float32",
            "channels": input_channels(settings),
        },
        "output": {
            "name": OUTPUT_NAME,
            "shape": ["batch", 1, "height", "width"],
            "meaning": "virtual-region logit per pixel; virtual where logit > 0 (sigmoid > 0.5)",
        },
        "normalisation": {
            "image": f"8-bit frame t ({settings.image}; gray = OpenCV COLOR_BGR2GRAY) divided by 255",
            "lme": "Local Motion Entropy in bits, not rescaled, rounded to float16 as in training",
        },
        "resize": {
            "frames": "to `resolution` before the flow: OpenCV INTER_AREA when shrinking, INTER_LINEAR when "
            "enlarging; none when `resolution` is null (frames as they come)",
            "logits": "bilinear (align_corners false) back to the frame's size",
        },
        "flow": {
            "front_end": "dis" if settings.flow == "ground_truth" else settings.flow,
            "dis_preset": settings.dis_preset,
            "pair": "gray frames t-1 -> t, forward flow in pixels on frame t-1's grid (u right, v down)",
            "trained_on": settings.flow,
            "raft_small_weights_sha256": None
            if settings.flow_weights is None
            else hashlib.sha256(Path(settings.flow_weights).read_bytes()).hexdigest(),
        },
        "lme": None
        if lme is None
        else {
            "windows": list(lme.windows),
            "bins": lme.bins,
            "alpha": lme.alpha,
            "beta": lme.beta,
            "magnitude_scale": lme.magnitude_scale,  # marvis/nn/lme.py: max, pNN, px:V, width:F or log:F
        },
        "cues": {
            "names": list(settings.cues),
            "meaning": "tanh(length / scale_px) of the flow (flow_magnitude) or of the flow less the homography "
            f"RANSAC fits to it on a {HOMOGRAPHY_GRID}x{HOMOGRAPHY_GRID} grid with {HOMOGRAPHY_RANSAC_PX} px inliers "
            "(homography_residual); marvis/data/features.py",
            "scale_px": CUE_SCALE_PX,
        }
        if settings.cues
        else None,
        "resolution": None if settings.resolution is None else list(settings.resolution),
        "checkpoint": {
            "file": checkpoint.name,
            "sha256": hashlib.sha256(checkpoint.read_bytes()).hexdigest(),
            "architecture": payload["architecture"],
            "code_version": payload.get("code_version"),
            "epoch": payload.get("epoch"),
            "data": list((payload.get("train_config") or {}).get("data") or []),
            "scenes": list((payload.get("train_config") or {}).get("scenes") or []),
            "dataset_manifest_sha256": list(payload.get("dataset_manifest_sha256") or []),
            "best_val_iou": _json_number(payload.get("best_val_iou")),
            "last_epoch_metrics": {name: _json_number(value) for name, value in history[-1].items()},
        },
    }


def _json_number(value):
    """NaN and infinities are not JSON; they become null."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def export_onnx(checkpoint: str | Path, out: str | Path, opset: int = OPSET) -> tuple[Path, Path]:
    """Write OUT (the ONNX model) and OUT with suffix .json (the sidecar), each atomically."""
    checkpoint, out = Path(checkpoint), Path(out)
    if out.suffix != ".onnx":
        raise MarvisError(f"--out {out}: the model file must end in .onnx")
    model, settings, payload = load_model(checkpoint)
    settings = network_settings(checkpoint, settings, payload)
    data = onnx_bytes(model, settings.in_channels, opset)
    onnx.checker.check_model(onnx.load_from_string(data))
    sidecar_path = out.with_suffix(".json")
    write_bytes(out, data)
    write_text(sidecar_path, json.dumps(sidecar(payload, settings, checkpoint, out.name, opset), indent=2) + "\n")
    return out, sidecar_path
