"""MARVIS checkpoints: written atomically, carrying everything needed to rebuild and judge the model.

A checkpoint is a plain dict of tensors, numbers, strings, lists and dicts, so that
torch.load(..., weights_only=True) can read it without running any pickled code. The shipped
model (marvis/weights/marvis.pt, made by `marvis pack`) is the same format with float16 weights
and no optimizer state; loading casts its weights back to float32, so one path reads both.
"""

from dataclasses import asdict
from pathlib import Path

import torch
from torch import nn

from marvis import __version__
from marvis.data.features import FeatureSettings
from marvis.errors import MarvisError
from marvis.files import atomic_path
from marvis.nn.networks import architecture_of, known_architectures, rebuild_network

CHECKPOINT_FORMAT = "marvis.checkpoint"
CHECKPOINT_VERSION = 1
SHIPPED_WEIGHTS = Path(__file__).resolve().parents[1] / "weights" / "marvis.pt"
# What a shipped file keeps of a training checkpoint: all but the optimizer, scheduler and RNG state.
SHIPPED_KEYS = (
    "format", "version", "architecture", "code_version", "model_config", "feature_settings", "train_config",
    "dataset_manifest_sha256", "epoch", "history", "best_val_iou", "trained_resolution",
)  # fmt: skip


def checkpoint_payload(
    model: nn.Module, features: FeatureSettings, train_config: dict, manifest_sha256: list[str], **state
) -> dict:
    """The dict saved to disk: identity, configs, dataset hashes, weights and any training state."""
    architecture, model_config = architecture_of(model)
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "architecture": architecture,
        "code_version": __version__,
        "model_config": model_config,
        "feature_settings": asdict(features),
        "train_config": train_config,
        "dataset_manifest_sha256": list(manifest_sha256),
        "model": model.state_dict(),
        **state,
    }


def save_checkpoint(payload: dict, path: Path) -> None:
    """Written through atomic_path: a crash never leaves a half-written checkpoint under its name."""
    with atomic_path(path) as temporary, open(temporary, "wb") as file:
        torch.save(payload, file)


def shipped_payload(payload: dict) -> dict:
    """A training checkpoint made small enough to ship: floating-point weights in float16, no resume state."""
    shipped = {key: payload[key] for key in SHIPPED_KEYS if key in payload}
    shipped["model"] = {
        name: value.half() if value.is_floating_point() else value for name, value in payload["model"].items()
    }
    return shipped


def checkpoint_or_shipped(path: str | Path | None) -> Path:
    """`path`, or the shipped weights when none is given (refused in one line when they are missing)."""
    if path is not None:
        return Path(path)
    if not SHIPPED_WEIGHTS.is_file():
        raise MarvisError(
            f"no --checkpoint given and the shipped weights {SHIPPED_WEIGHTS} are missing; "
            f"pass --checkpoint CKPT (from `marvis train`) or rebuild them with `make weights`"
        )
    return SHIPPED_WEIGHTS


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict, refused with a message saying what the file is when it is not ours."""
    path = Path(path)
    if not path.is_file():
        raise MarvisError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError or EOFError by cause
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MarvisError(f"{path} is not a readable weights-only checkpoint ({reason})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        what = f"format {payload.get('format')!r}" if isinstance(payload, dict) else f"a {type(payload).__name__}"
        raise MarvisError(f"{path} is not a marvis checkpoint (it holds {what}); train one with `marvis train`")
    if payload.get("architecture") not in known_architectures() or payload.get("version") != CHECKPOINT_VERSION:
        raise MarvisError(
            f"{path} is a {payload.get('architecture')!r} checkpoint, version {payload.get('version')!r} "
            f"(marvis {payload.get('code_version')}); "
            f"this marvis {__version__} reads {', '.join(known_architectures())} version {CHECKPOINT_VERSION}"
        )
    return payload


def network_resolution(settings: FeatureSettings, payload: dict) -> tuple[int, int] | None:
    """(width, height) the network should see frames at: the settings' resolution, else the one it was trained at
    (a run on frames as rendered), else None (frames as they come: checkpoints from before trained_resolution)."""
    if settings.resolution is not None:
        return settings.resolution
    trained = payload.get("trained_resolution")
    return None if trained is None else tuple(trained)


def load_model(path: str | Path) -> tuple[nn.Module, FeatureSettings, dict]:
    """The trained network in eval mode, the feature settings it was trained on, and the checkpoint dict."""
    payload = read_checkpoint(path)
    model = rebuild_network(payload["architecture"], payload["model_config"])
    # Shipped weights are float16 (shipped_payload): the network runs in float32 on every runtime.
    state = {name: value.float() if value.is_floating_point() else value for name, value in payload["model"].items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise MarvisError(
            f"{path}: weights do not fit the model config it carries ({str(exc).splitlines()[0]})"
        ) from None
    return model.eval(), FeatureSettings(**payload["feature_settings"]), payload
