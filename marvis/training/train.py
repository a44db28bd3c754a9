"""Training MARVIS on AquaSim datasets: one function of a TrainConfig.

Defaults are the paper's (Sec. V): AdamW at lr 1e-3, the learning rate times 0.9 after every
epoch, loss 0.8 BCE + 0.1 Dice + 0.1 EGC, grayscale input, one 7x7 LME window. `lr_schedule`
"cosine" anneals the rate to 0 over the run's steps instead, and `ema_decay` > 0 keeps an
exponential moving average of the weights that is validated and saved in place of the raw weights,
which a run resumes from (short runs on small data end wherever the last noisy steps left them; the
average and the annealing take that luck out). BatchNorm statistics are not averaged: before each
validation they are recounted over the train split for the averaged weights, since statistics
gathered under other weights do not fit them (averaged ones gave val IoU 0 for five of six
epochs). Runs on one process, or on several under torchrun (DistributedDataParallel; gloo on CPU, NCCL on CUDA).
Every epoch validates on the val split, appends a row to metrics.csv, redraws curves.png and
writes last.pt (and best.pt when val IoU improves), each atomically. `model` picks MARVIS or one
of the baselines (marvis/nn/baselines.py); `image`, `lme_windows` and `egc_weight` pick its inputs and
loss, which is how the ablations are run; `scenes` restricts every split to some scene families. `init` fine-tunes:
the network starts from a checkpoint's weights (the shipped model's with "shipped"), on inputs prepared as for it.
"""

import math
import os
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn, update_bn
from torch.utils.data import DataLoader, DistributedSampler, Subset

from marvis.config import check_resumable, check_same_datasets, read_settings_file, settings_with_overrides
from marvis.data.features import FeatureSettings
from marvis.data.manifest import read_manifest
from marvis.data.samples import Augmentation, MarvisSamples, check_share, loader_workers
from marvis.device import (
    autocast,
    grad_scaler,
    prepare_network,
    resolve_device,
    to_device,
    uses_pinned_memory,
)
from marvis.errors import MarvisError
from marvis.files import atomic_path, write_csv
from marvis.nn.losses import MarvisLoss
from marvis.nn.metrics import PixelCounts
from marvis.nn.networks import MARVIS_ARCHITECTURE, MARVIS_NETWORKS, MODELS, build_network, marvis_config
from marvis.training.checkpoint import (
    checkpoint_or_shipped,
    checkpoint_payload,
    load_model,
    read_checkpoint,
    save_checkpoint,
)

# Fields a resumed run may change; anything else must match the checkpoint's run.
RESUMABLE_CHANGES = ("epochs", "out", "cache_dir", "device", "workers", "threads", "resume", "progress")
METRIC_COLUMNS = [
    "epoch", "lr", "train_loss", "train_bce", "train_dice", "train_egc", "train_iou",
    "val_loss", "val_iou", "val_f1", "val_precision", "val_recall",
    "step_s", "data_wait_share", "epoch_s",
]  # fmt: skip
LR_SCHEDULES = ("exponential", "cosine")
#: The feature settings a network's weights are tied to: a fine-tuned network must see inputs prepared alike.
INPUT_SETTINGS = ("flow", "dis_preset", "image", "lme_windows", "lme_bins", "lme_scale", "cues")


@dataclass(frozen=True)
class TrainConfig:
    data: tuple[str, ...] = ()  # dataset roots (each holds manifest.json)
    scenes: tuple[str, ...] = ()  # train and validate on these scenes' sequences only; () = all
    train_share: float = 1.0  # of the training sequences, per scene and placement (a learning curve); 1 = all
    out: str = "runs/marvis"
    model: str = "marvis"  # marvis, or a baseline: unet, fpn, pspnet, deeplabv3, pan
    encoder: str = "resnet18"  # the baselines' encoder
    epochs: int = 30
    batch_size: int = 8
    lr: float = 1e-3
    lr_schedule: str = "exponential"  # exponential: times lr_gamma per epoch; cosine: to 0 over the run's steps
    lr_gamma: float = 0.9  # ExponentialLR factor per epoch
    ema_decay: float = 0.0  # > 0: validate and save an EMA of the weights, updated every step; 0: the raw weights
    weight_decay: float = 0.01  # AdamW's default
    bce_weight: float = 0.8
    dice_weight: float = 0.1
    egc_weight: float = 0.1
    resolution: tuple[int, int] | None = None  # (width, height) to train at; None: as rendered
    flow: str = "dis"  # dis, farneback, raft_small (with flow_weights) or ground_truth
    flow_weights: str | None = None  # RAFT-small state_dict from marvis train-flow (OUT/raft_small.pt)
    image: str = "gray"  # gray or rgb: the frame channels the network sees
    lme_windows: tuple[int, ...] = (7,)  # () for no LME input (the baselines, and an ablation)
    lme_bins: int = 8  # histogram bins of the LME's magnitude and angle
    lme_scale: str = "max"  # the LME's magnitude normalisation: max, pNN, px:V, width:F, log:F (marvis/nn/lme.py)
    cues: tuple[str, ...] = ()  # motion cues of the flow beside the LME (marvis.data.features.CUES)
    augment: bool = True
    device: str = "cpu"  # cpu, cuda, or auto (CUDA when torch sees a device)
    workers: int = 2  # DataLoader worker processes per rank
    threads: int | None = None  # torch threads per rank; None: torch's default (one per core)
    seed: int = 0
    cache_dir: str = "runs/feature_cache"
    resume: bool = False
    init: str | None = None  # a checkpoint to fine-tune from, "shipped" for marvis/weights/marvis.pt; None: fresh
    progress: bool = True  # a progress bar per epoch on stderr, when stderr is a terminal

    def __post_init__(self):
        object.__setattr__(self, "data", tuple(str(d) for d in self.data))
        object.__setattr__(self, "scenes", tuple(self.scenes))
        object.__setattr__(self, "lme_windows", tuple(self.lme_windows))
        object.__setattr__(self, "cues", tuple(self.cues))
        if self.resolution is not None:
            object.__setattr__(self, "resolution", tuple(self.resolution))
        if not self.data:
            raise MarvisError("no dataset given: pass --data DATASET (a directory holding manifest.json)")
        if (
            self.epochs < 1
            or self.batch_size < 1
            or self.workers < 0
            or (self.threads is not None and self.threads < 1)
        ):
            raise MarvisError(
                f"epochs, batch size and threads must be >= 1 and workers >= 0, "
                f"got {self.epochs}, {self.batch_size}, {self.threads}, {self.workers}"
            )
        if self.lr_schedule not in LR_SCHEDULES:
            raise MarvisError(f"lr_schedule {self.lr_schedule!r}: allowed are {', '.join(LR_SCHEDULES)}")
        check_share(self.train_share)
        if not 0.0 <= self.ema_decay < 1.0:
            raise MarvisError(f"ema_decay must be in [0, 1) (0 = no weight averaging), got {self.ema_decay!r}")
        if self.model not in MODELS:
            raise MarvisError(f"model {self.model!r}: allowed are {', '.join(MODELS)}")
        resolve_device(self.device)  # refuses an unknown kind, and cuda where torch sees none
        self.features()  # refuses unknown image kinds, flows and LME windows

    def features(self) -> FeatureSettings:
        # EGC maps are only worth computing when the EGC term has weight.
        return FeatureSettings(
            flow=self.flow,
            flow_weights=self.flow_weights,
            image=self.image,
            lme_windows=self.lme_windows,
            lme_bins=self.lme_bins,
            lme_scale=self.lme_scale,
            egc=self.egc_weight > 0,
            resolution=self.resolution,
            cues=self.cues,
        )


def read_config_file(path: str | Path) -> dict:
    """TrainConfig fields from a TOML file (keys are the field names)."""
    return read_settings_file(path, TrainConfig, "training settings")


@dataclass
class TrainResult:
    model: torch.nn.Module
    history: list[dict]
    last_checkpoint: Path
    best_checkpoint: Path
    rank: int  # 0 is the process that wrote the files


def train(config: TrainConfig) -> TrainResult:
    rank, world_size, device = _start_distributed(resolve_device(config.device).type)
    try:
        return _train(config, rank, world_size, device)
    finally:
        if world_size > 1:
            dist.destroy_process_group()


def _start_distributed(device_kind: str) -> tuple[int, int, torch.device]:
    """Rank, world size and device from torchrun's environment (one process without it)."""
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank, local_rank = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    if device_kind == "cuda":
        torch.cuda.set_device(local_rank)
    if world_size > 1:
        dist.init_process_group("nccl" if device_kind == "cuda" else "gloo")
    return rank, world_size, torch.device(device_kind, local_rank) if device_kind == "cuda" else torch.device("cpu")


@dataclass
class _Trainables:
    """What the steps change and last.pt keeps for --resume: the network, the average of its weights (or None),
    the optimizer and the learning-rate schedule."""

    model: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    ema: AveragedModel | None

    @property
    def judged(self) -> torch.nn.Module:
        """The weights validated, saved as "model" and scored."""
        return self.model if self.ema is None else self.ema.module


def _train(config: TrainConfig, rank: int, world_size: int, device: torch.device) -> TrainResult:
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    out = Path(config.out)
    last_path, best_path = out / "last.pt", out / "best.pt"
    datasets = [read_manifest(root) for root in config.data]
    features = config.features()
    train_samples, val_samples = _train_and_val_samples(datasets, features, config)

    torch.manual_seed(config.seed)
    model = prepare_network(_initial_network(config, features), device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sampler = DistributedSampler(train_samples, num_replicas=world_size, rank=rank, shuffle=True, seed=config.seed)
    drop_last, steps_per_epoch = _batches_per_epoch(len(sampler), config.batch_size)
    scheduler = _scheduler(optimizer, config, steps_per_epoch)
    # The average starts as a copy of the first step's weights (torch's EMA copies on its first update); its
    # buffers follow the raw model's until _recount_batchnorm replaces them for validation.
    ema = AveragedModel(model, multi_avg_fn=get_ema_multi_avg_fn(config.ema_decay)) if config.ema_decay > 0 else None
    trainables = _Trainables(model, optimizer, scheduler, ema)
    loss_function = MarvisLoss(config.bce_weight, config.dice_weight, config.egc_weight)
    scaler = grad_scaler(device)
    history, best_iou, start_epoch = [], -math.inf, 1
    hashes = ([d.manifest_sha256 for d in datasets], [d.build_sha256 for d in datasets])
    if config.resume:
        history, best_iou, start_epoch = _resume(trainables, config, last_path, hashes)
    network = DistributedDataParallel(model) if world_size > 1 else model
    judged = trainables.judged

    val_shard = Subset(val_samples, range(rank, len(val_samples), world_size))
    # (width, height) of the frames the network learned from: what a change of resolution is measured against.
    trained_resolution = list(features.resolution or train_samples.sequence_of(0).resolution)
    writer = _tensorboard_writer(out) if rank == 0 else None
    for epoch in range(start_epoch, config.epochs + 1):
        sampler.set_epoch(epoch)
        train_samples.epoch = epoch
        loader = DataLoader(
            train_samples,
            config.batch_size,
            sampler=sampler,
            **loader_workers(config.workers),
            drop_last=drop_last,
            pin_memory=uses_pinned_memory(device),
        )
        lr = optimizer.param_groups[0]["lr"]
        per_step = scheduler if config.lr_schedule == "cosine" else None
        train_row = _train_epoch(
            network, loader, optimizer, scaler, loss_function, device, epoch, config, rank, last_path, per_step, ema
        )
        if per_step is None:
            scheduler.step()
        if ema is not None:
            _recount_batchnorm(ema.module, train_samples, device, config)
        if world_size > 1:
            _share_rank0_buffers(model, judged)
        # The plain module: identical on every rank now, and free of DDP's per-forward synchronisation.
        val_row = _validate(judged, val_shard, loss_function, device, config, world_size)
        row = {"epoch": epoch, "lr": lr, **train_row, **val_row}
        history.append(row)
        if rank == 0:
            improved = not math.isnan(row["val_iou"]) and row["val_iou"] > best_iou
            best_iou = row["val_iou"] if improved else best_iou
            payload = _epoch_payload(trainables, features, config, hashes, epoch, history, best_iou, trained_resolution)
            save_checkpoint(payload, last_path)
            if improved or not best_path.is_file():
                save_checkpoint(payload, best_path)
            _report_epoch(out, history, writer, config.epochs)
    if writer is not None:
        writer.close()
    return TrainResult(judged, history, last_path, best_path, rank)


def init_input_settings(init: str) -> dict:
    """The input settings (INPUT_SETTINGS) an --init checkpoint was trained with: a fine-tuning run's defaults, so
    that `marvis train --init` starts from the shipped model whatever inputs it takes."""
    path = checkpoint_or_shipped(None if init == "shipped" else init)
    trained = read_checkpoint(path).get("feature_settings") or {}
    settable = {field.name for field in fields(TrainConfig)}
    return {name: trained[name] for name in INPUT_SETTINGS if name in trained and name in settable}


def _initial_network(config: TrainConfig, features: FeatureSettings) -> torch.nn.Module:
    """A new network of the config, or with `init` the checkpoint's network and weights, refused in one line where
    it is another model or was trained on other inputs."""
    if config.init is None:
        return build_network(config.model, features.in_channels, config.encoder)
    path = checkpoint_or_shipped(None if config.init == "shipped" else config.init)
    network, trained, payload = load_model(path)
    expected = MARVIS_ARCHITECTURE if config.model in MARVIS_NETWORKS else f"smp-{config.model}"
    if payload["architecture"] != expected:
        raise MarvisError(f"--init {path} is a {payload['architecture']} network; this run trains {expected} (--model)")
    for name in INPUT_SETTINGS:
        if getattr(trained, name) != getattr(features, name):
            raise MarvisError(
                f"--init {path} was trained with {name} {getattr(trained, name)!r}, this run asks for "
                f"{getattr(features, name)!r}; fine-tune with the checkpoint's {name}"
            )
    if config.model in MARVIS_NETWORKS and network.config != marvis_config(config.model, features.in_channels):
        raise MarvisError(f"--init {path} is a MARVIS network of another configuration than {config.model} (--model)")
    return network.train()


def _train_and_val_samples(datasets, features: FeatureSettings, config: TrainConfig) -> tuple[MarvisSamples, ...]:
    """The train split (augmented, and cut to train_share) and the val split, of the config's scenes."""
    train_samples = MarvisSamples(
        datasets,
        "train",
        features,
        Path(config.cache_dir),
        Augmentation() if config.augment else None,
        config.seed,
        config.scenes,
        config.train_share,
    )
    val_samples = MarvisSamples(datasets, "val", features, Path(config.cache_dir), scenes=config.scenes)
    return train_samples, val_samples


def _batches_per_epoch(shard_size: int, batch_size: int) -> tuple[bool, int]:
    """Whether the last batch is dropped, and the optimizer steps per epoch that leaves.

    BatchNorm cannot normalise a batch of one pooled value (PSPNet's and DeepLabV3's pooling
    branches): a last batch of a single sample is dropped."""
    drop_last = shard_size > 1 and shard_size % batch_size == 1
    return drop_last, shard_size // batch_size if drop_last else math.ceil(shard_size / batch_size)


def _resume(trainables: _Trainables, config: TrainConfig, last_path: Path, hashes) -> tuple[list[dict], float, int]:
    """The run's state restored from last.pt, once it is known to be this run's; returns its history, best val IoU
    and the epoch to go on from."""
    if not last_path.is_file():
        raise MarvisError(f"--resume: {last_path} does not exist; start without --resume")
    state = read_checkpoint(last_path)
    _check_same_run(state, config, last_path, hashes)
    if trainables.ema is None:
        trainables.model.load_state_dict(state["model"])
    else:  # "model" holds the average, which is what is validated and scored
        trainables.model.load_state_dict(state["training_model"])
        trainables.ema.module.load_state_dict(state["model"])
        trainables.ema.n_averaged.fill_(state["ema_updates"])
    trainables.optimizer.load_state_dict(state["optimizer"])
    trainables.scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["rng_torch"])
    return state["history"], state["best_val_iou"], state["epoch"] + 1


def _check_same_run(state: dict, config: TrainConfig, last_path: Path, hashes) -> None:
    """Refuses to resume from a checkpoint of other settings, other datasets or another cosine length."""
    check_resumable(config, state["train_config"], last_path, RESUMABLE_CHANGES)
    check_same_datasets(state, last_path, *hashes)
    if config.lr_schedule == "cosine" and state["train_config"]["epochs"] != config.epochs:
        raise MarvisError(
            f"--resume: {last_path} anneals its cosine schedule over {state['train_config']['epochs']} epochs; "
            f"resume with --epochs {state['train_config']['epochs']} or start a new run with another --out"
        )


def _share_rank0_buffers(model, judged) -> None:
    """DDP syncs buffers at the start of a forward, so each rank's last step left its own
    BatchNorm statistics (an EMA's are recounted on every rank alike); every rank validates
    (and rank 0 saves) rank 0's."""
    for buffer in [*model.buffers(), *judged.buffers()]:
        dist.broadcast(buffer, src=0)


def _epoch_payload(
    trainables: _Trainables, features, config: TrainConfig, hashes, epoch, history, best_iou, trained_resolution
) -> dict:
    """The checkpoint after an epoch: the judged weights and all that --resume needs (the raw weights too when
    the judged ones are their average)."""
    manifest_hashes, build_hashes = hashes
    model, ema = trainables.model, trainables.ema
    averaged = {} if ema is None else {
        "training_model": model.state_dict(), "ema_updates": int(ema.n_averaged),
    }  # fmt: skip
    return checkpoint_payload(
        trainables.judged, features, asdict(config), manifest_hashes,
        epoch=epoch, optimizer=trainables.optimizer.state_dict(), scheduler=trainables.scheduler.state_dict(),
        rng_torch=torch.get_rng_state(), history=history, best_val_iou=best_iou,
        trained_resolution=trained_resolution, dataset_build_sha256=build_hashes,
        **averaged,
    )  # fmt: skip


def _report_epoch(out: Path, history: list[dict], writer, epochs: int) -> None:
    """The latest epoch's row into metrics.csv, curves.png, TensorBoard (when installed) and one line on stderr."""
    row = history[-1]
    write_csv(out / "metrics.csv", METRIC_COLUMNS, history)
    _plot_curves(out / "curves.png", history)
    if writer is not None:
        for name, value in row.items():
            writer.add_scalar(name, value, row["epoch"])
        writer.flush()
    print(
        f"epoch {row['epoch']}/{epochs}: train loss {row['train_loss']:.4f} IoU {row['train_iou']:.3f} | "
        f"val loss {row['val_loss']:.4f} IoU {row['val_iou']:.3f} F1 {row['val_f1']:.3f} | "
        f"{row['step_s'] * 1000:.0f} ms/step, {row['data_wait_share']:.0%} waiting for data",
        file=sys.stderr,
    )


def _recount_batchnorm(model, train_samples, device, config: TrainConfig) -> None:
    """BatchNorm statistics of `model` counted afresh over the whole train split (this epoch's augmented
    samples, in order): torch's update_bn, a plain average over the batches."""
    loader = DataLoader(train_samples, config.batch_size, **loader_workers(config.workers),
                        pin_memory=uses_pinned_memory(device))  # fmt: skip
    with autocast(device):
        update_bn((to_device(batch["input"], device) for batch in loader), model)


def _scheduler(optimizer, config: TrainConfig, steps_per_epoch: int):
    """The paper's ExponentialLR, stepped per epoch; or a cosine from lr to 0 over every step of the run."""
    if config.lr_schedule == "exponential":
        return torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=config.lr_gamma)
    total = config.epochs * steps_per_epoch
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: 0.5 * (1 + math.cos(math.pi * step / total)))


def _train_epoch(
    network, loader, optimizer, scaler, loss_function, device, epoch, config, rank, last_path, per_step, ema
) -> dict:
    """One pass over the training shard; times the wait for each batch apart from the step itself.

    per_step: a scheduler stepped after every optimizer step (None: the caller steps per epoch);
    ema: the AveragedModel updated after every step, or None."""
    network.train()
    # A bar redrawn in place only makes sense on a terminal; logs get the epoch line alone.
    show_progress = config.progress and rank == 0 and sys.stderr.isatty()
    counts, sums, steps = PixelCounts(), {"loss": 0.0, "bce": 0.0, "dice": 0.0, "egc": 0.0}, 0
    wait_s = step_s = 0.0
    epoch_start = waited_from = time.perf_counter()
    for step, batch in enumerate(loader, start=1):
        step_start = time.perf_counter()
        wait_s += step_start - waited_from
        x, mask, egc = (to_device(batch[name], device) for name in ("input", "mask", "egc"))
        egc = egc if config.egc_weight > 0 else None
        logits, terms = train_step(network, optimizer, scaler, loss_function, x, mask, egc)
        if not torch.isfinite(terms.total):
            raise MarvisError(
                f"training stopped: the loss is {terms.total.item()} at epoch {epoch}, step {step}; "
                f"the last good checkpoint ({last_path if last_path.is_file() else 'none yet'}) is left as it was"
            )
        if per_step is not None:
            per_step.step()
        if ema is not None:
            ema.update_parameters(network.module if isinstance(network, DistributedDataParallel) else network)
        counts.update(logits.detach() > 0, mask > 0.5)
        for name, value in zip(("loss", "bce", "dice", "egc"), terms, strict=True):
            sums[name] += value.item()
        steps += 1
        waited_from = time.perf_counter()
        step_s += waited_from - step_start
        if show_progress:
            _progress(epoch, config.epochs, step, len(loader), sums["loss"] / steps, counts.iou())
    if show_progress:
        print(file=sys.stderr)
    return {
        **{f"train_{name}": total / steps for name, total in sums.items()},
        "train_iou": counts.iou(),
        "step_s": step_s / steps,
        "data_wait_share": wait_s / (wait_s + step_s),
        "epoch_s": time.perf_counter() - epoch_start,
    }


def train_step(network, optimizer, scaler, loss_function, x, mask, egc):
    """One optimizer step under the device's mixed precision, skipped on a non-finite loss.

    Returns the float32 logits and the loss terms. bench/gpu.py times this same step.
    """
    with autocast(x.device):
        logits = network(x).float()  # losses and metrics in float32
    terms = loss_function(logits, mask, egc)
    if torch.isfinite(terms.total):
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(terms.total).backward()
        scaler.step(optimizer)
        scaler.update()
    return logits, terms


def _progress(epoch: int, epochs: int, step: int, steps: int, loss: float, iou: float) -> None:
    filled = round(20 * step / steps)
    bar = "#" * filled + "." * (20 - filled)
    print(f"\repoch {epoch}/{epochs} [{bar}] {step}/{steps} loss {loss:.4f} IoU {iou:.3f}", end="", file=sys.stderr)


@torch.no_grad()
def _validate(model, val_shard, loss_function, device, config: TrainConfig, world_size: int) -> dict:
    """Val loss and micro metrics over the whole split: each rank scores its shard, then the counts are summed."""
    model.eval()
    counts, loss_sum, samples = PixelCounts(), 0.0, 0
    loader = DataLoader(
        val_shard, config.batch_size, **loader_workers(config.workers), pin_memory=uses_pinned_memory(device)
    )
    for batch in loader:
        x, mask, egc = (to_device(batch[name], device) for name in ("input", "mask", "egc"))
        with autocast(device):
            logits = model(x).float()
        loss_sum += loss_function(logits, mask, egc if config.egc_weight > 0 else None).total.item() * len(x)
        samples += len(x)
        counts.update(logits > 0, mask > 0.5)
    # On the run's device: NCCL reduces CUDA tensors only.
    totals = torch.tensor([*counts.as_list(), loss_sum, samples], dtype=torch.float64, device=device)
    if world_size > 1:
        dist.all_reduce(totals)
    counts = PixelCounts(*(int(v) for v in totals[:4].tolist()))
    metrics = counts.summary()
    return {
        "val_loss": totals[4].item() / totals[5].item(),
        **{f"val_{name}": metrics[name] for name in ("iou", "f1", "precision", "recall")},
    }


def _plot_curves(path: Path, history: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [row["epoch"] for row in history]
    figure, (loss_axes, iou_axes) = plt.subplots(1, 2, figsize=(9, 3.5))
    for split in ("train", "val"):
        loss_axes.plot(epochs, [row[f"{split}_loss"] for row in history], marker="o", label=split)
        iou_axes.plot(epochs, [row[f"{split}_iou"] for row in history], marker="o", label=split)
    loss_axes.set(xlabel="epoch", ylabel="loss (0.8 BCE + 0.1 Dice + 0.1 EGC)")
    iou_axes.set(xlabel="epoch", ylabel="IoU of the virtual class", ylim=(0, 1))
    for axes in (loss_axes, iou_axes):
        axes.grid(alpha=0.3)
        axes.legend()
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=100)
    plt.close(figure)


def _tensorboard_writer(out: Path):
    """A TensorBoard writer when the tensorboard package is installed, else None."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(out / "tensorboard"))


def config_with_overrides(base: dict, **overrides) -> TrainConfig:
    """A TrainConfig from a config file's values and the command line's (those that are not None win)."""
    return settings_with_overrides(TrainConfig, base, **overrides)
