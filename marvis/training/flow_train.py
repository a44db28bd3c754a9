"""Training RAFT-small on AquaSim's exact forward flow: `marvis train-flow`, one function of a FlowTrainConfig.

The project downloads no pretrained RAFT weights, so the network starts from scratch, trained as
RAFT is: by steps rather than epochs, AdamW under a one-cycle schedule, gradients clipped to norm 1,
and the sequence loss over every iterative update (later updates weighted more, by gamma^(N - i)).
Pairs are (frame t, frame t + 1) of one camera with the dataset's flow of frame t (forward, t -> t+1)
as target, from the train split of the chosen scenes and cameras; val EPE is measured on full frames.
The frames are fed exactly as marvis.nn.flow.RAFTSmallFlow feeds them (gray repeated to 3 channels in
[-1, 1], padded with replicated edges), so OUT/raft_small.pt, a plain state_dict, drops into it.

At virtual pixels the dataset's flow is the motion of the water surface point the ray hit, not of the
image seen in it (docs/dataset.md). `virtual` says what to do with it: "surface" trains on it like any
other pixel; "ignore" gives virtual pixels zero loss weight, leaving the network to match what it sees
there (the reflected image's apparent motion, as far as the images tell it), which is the motion a
photometric estimator such as DIS reports. Every val row reports EPE on real and on virtual pixels apart,
so the two choices can be compared.

Every `val_every` steps a row goes to metrics.csv, curves.png is redrawn and last.pt (with optimizer,
scheduler, step and RNG state) is written, each atomically; best.pt and raft_small.pt follow when val EPE
on real pixels improves. A run is reproducible: step s draws its batch order and crops from generators
seeded with (seed, s), so a resumed run takes the same batches as an uninterrupted one, and `stop_at`
can cut a long run into parts (on a machine lent for minutes at a time). Training is in
float32 on every device (RAFT's correlation lookups are sensitive to reduced precision).
"""

import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torchvision.models.optical_flow import raft_small

from marvis import __version__
from marvis.config import check_resumable, check_same_datasets, read_settings_file, settings_with_overrides
from marvis.data.features import read_bgr
from marvis.data.manifest import SPLITS, DatasetIndex, read_manifest
from marvis.device import resolve_device
from marvis.errors import MarvisError
from marvis.files import atomic_path, write_csv
from marvis.nn.flow import RAFT_MIN_SIZE, read_flow_exr

CAMERAS = ("cam0", "cam1")
VIRTUAL_CHOICES = ("surface", "ignore")
FLOW_CHECKPOINT_FORMAT = "marvis.flow_checkpoint"
FLOW_CHECKPOINT_VERSION = 1
WEIGHTS_NAME = "raft_small.pt"
# Fields a resumed run may change; anything else (the schedule's length included) must match last.pt's run.
RESUMABLE_CHANGES = ("out", "device", "threads", "resume", "progress", "stop_at")
METRIC_COLUMNS = [
    "step", "lr", "train_loss", "train_epe", "val_epe", "val_epe_real", "val_epe_virtual",
    "step_s", "elapsed_s",
]  # fmt: skip


@dataclass(frozen=True)
class FlowTrainConfig:
    data: tuple[str, ...] = ()  # dataset roots (each holds manifest.json)
    scenes: tuple[str, ...] = ()  # train and validate on these scenes' sequences only; () = all
    cameras: tuple[str, ...] = CAMERAS
    out: str = "runs/raft_small"
    iterations: int = 20000  # optimizer steps (RAFT is trained by steps, not epochs)
    batch_size: int = 8
    crop: tuple[int, int] = (256, 128)  # (width, height) of the random training crops, multiples of 8, >= 128
    lr: float = 4e-4  # the one-cycle schedule's peak (RAFT's for its small model)
    weight_decay: float = 1e-4
    grad_clip: float = 1.0  # max gradient norm
    train_updates: int = 8  # RAFT iterations per forward pass in training
    eval_updates: int = 12  # and in validation (and marvis.nn.flow.RAFTSmallFlow's default)
    gamma: float = 0.8  # sequence loss weight decay over the updates
    virtual: str = "surface"  # surface: train on the dataset's flow everywhere; ignore: zero weight at virtual pixels
    max_flow: float = 400.0  # pixels whose true flow is longer than this carry no loss (as RAFT does)
    augment: bool = True  # photometric jitter and horizontal flips
    val_every: int = 500  # steps between validations (and metrics rows and last.pt)
    stop_at: int | None = None  # stop after that step (validated and saved); --resume goes on
    device: str = "cpu"  # cpu, cuda, or auto
    threads: int | None = None  # torch threads; None: torch's default (one per core)
    seed: int = 0
    resume: bool = False
    progress: bool = True  # a progress line redrawn on stderr, when stderr is a terminal

    def __post_init__(self):
        object.__setattr__(self, "data", tuple(str(d) for d in self.data))
        object.__setattr__(self, "scenes", tuple(self.scenes))
        object.__setattr__(self, "cameras", tuple(self.cameras))
        object.__setattr__(self, "crop", tuple(self.crop))
        if not self.data:
            raise MarvisError("no dataset given: pass --data DATASET (a directory holding manifest.json)")
        if not self.cameras or len(set(self.cameras)) != len(self.cameras) or set(self.cameras) - set(CAMERAS):
            raise MarvisError(f"cameras must be distinct names among {', '.join(CAMERAS)}, got {self.cameras}")
        counts = {
            "iterations": self.iterations, "batch_size": self.batch_size, "train_updates": self.train_updates,
            "eval_updates": self.eval_updates, "val_every": self.val_every,
            **({"threads": self.threads} if self.threads is not None else {}),
            **({"stop_at": self.stop_at} if self.stop_at is not None else {}),
        }  # fmt: skip
        for name, value in counts.items():
            if not isinstance(value, int) or value < 1:
                raise MarvisError(f"{name} must be an integer >= 1, got {value!r}")
        if len(self.crop) != 2 or not all(
            isinstance(side, int) and side >= RAFT_MIN_SIZE and side % 8 == 0 for side in self.crop
        ):
            raise MarvisError(
                f"crop must be (width, height), each a multiple of 8 and >= {RAFT_MIN_SIZE} "
                f"(RAFT's 1/8 grid and its correlation pyramid), got {self.crop}"
            )
        positive = {"lr": self.lr, "grad_clip": self.grad_clip, "max_flow": self.max_flow}
        for name, value in positive.items():
            if not value > 0:
                raise MarvisError(f"{name} must be > 0, got {value!r}")
        if not self.weight_decay >= 0:
            raise MarvisError(f"weight_decay must be >= 0, got {self.weight_decay!r}")
        if not 0 < self.gamma <= 1:
            raise MarvisError(f"gamma must be in (0, 1], got {self.gamma!r}")
        if self.virtual not in VIRTUAL_CHOICES:
            raise MarvisError(f"virtual {self.virtual!r}: allowed are {', '.join(VIRTUAL_CHOICES)}")
        resolve_device(self.device)  # refuses an unknown kind, and cuda where torch sees none


def read_flow_config_file(path: str | Path) -> dict:
    """FlowTrainConfig fields from a TOML file (keys are the field names)."""
    return read_settings_file(path, FlowTrainConfig, "flow training settings")


def flow_config_with_overrides(base: dict, **overrides) -> FlowTrainConfig:
    """A FlowTrainConfig from a config file's values and the command line's (those that are not None win)."""
    return settings_with_overrides(FlowTrainConfig, base, **overrides)


class FlowPairs:
    """The (t, t+1) pairs of one split's sequences and cameras, decoded once and held in memory.

    Frames are kept once per camera stream (pair t's second frame is pair t+1's first) as 8-bit gray,
    converted from the PNG as marvis converts video frames; flows are float32 and non-finite values
    are zeroed and flagged (they carry no loss and no EPE). The last frame's flow has no successor
    to point at and is not read.
    """

    def __init__(self, datasets: list[DatasetIndex], split: str, scenes=(), cameras=CAMERAS):
        if split not in SPLITS:
            raise MarvisError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
        known_scenes = {sequence.scene for dataset in datasets for sequence in dataset.sequences}
        unknown = sorted(set(scenes) - known_scenes)
        if unknown:
            raise MarvisError(f"scenes {unknown} are not in the datasets; they hold {sorted(known_scenes)}")
        self.frames: list[np.ndarray] = []  # per stream: T x H x W uint8
        self.flows: list[np.ndarray] = []  # per stream: (T-1) x H x W x 2 float32
        self.virtual: list[np.ndarray] = []  # per stream: (T-1) x H x W bool, the mask of frame t
        self.finite: list[np.ndarray] = []  # per stream: (T-1) x H x W bool, where the flow is finite
        self.items: list[tuple[int, int]] = []  # (stream, t)
        for dataset in datasets:
            for sequence in dataset.sequences:
                if sequence.split != split or (scenes and sequence.scene not in scenes) or len(sequence.frames) < 2:
                    continue
                dataset.require(
                    [sequence], tuple((c, layer, "marvis train-flow") for c in cameras for layer in ("flow", "mask"))
                )
                for camera in cameras:
                    self._add_stream(dataset, [frame[camera] for frame in sequence.frames])
        if not self.items:
            roots = ", ".join(str(d.root) for d in datasets)
            among = f" among scenes {', '.join(scenes)}" if scenes else ""
            raise MarvisError(f"no {split} flow pairs in {roots}{among}: no {split} sequence with at least 2 frames")

    def _add_stream(self, dataset: DatasetIndex, views: list[dict]) -> None:
        grays = [cv2.cvtColor(read_bgr(dataset.path(view["rgb"])), cv2.COLOR_BGR2GRAY) for view in views]
        flows, masks = [], []
        for view, gray in zip(views[:-1], grays, strict=False):
            try:
                flow = read_flow_exr(dataset.path(view["flow"]))
            except ValueError as exc:
                raise MarvisError(str(exc)) from None
            mask = cv2.imread(str(dataset.path(view["mask"])), cv2.IMREAD_GRAYSCALE)
            if mask is None:
                raise MarvisError(f"cannot read mask {dataset.path(view['mask'])}")
            if flow.shape[:2] != gray.shape or mask.shape != gray.shape:
                raise MarvisError(
                    f"{dataset.path(view['flow'])} ({flow.shape[1]}x{flow.shape[0]}) and its mask "
                    f"({mask.shape[1]}x{mask.shape[0]}) must match the frame ({gray.shape[1]}x{gray.shape[0]})"
                )
            flows.append(flow)
            masks.append(mask > 127)
        if len({gray.shape for gray in grays}) != 1:
            raise MarvisError(f"the frames of {dataset.path(views[0]['rgb']).parent} do not all have one size")
        flows = np.stack(flows)
        finite = np.isfinite(flows).all(axis=-1)
        stream = len(self.frames)
        self.frames.append(np.stack(grays))
        self.flows.append(np.where(finite[..., None], flows, 0).astype(np.float32))
        self.virtual.append(np.stack(masks))
        self.finite.append(finite)
        self.items.extend((stream, t) for t in range(len(views) - 1))

    def __len__(self) -> int:
        return len(self.items)

    def pair(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Gray t, gray t+1 (H x W uint8), flow t (H x W x 2), virtual t and finite-flow t (H x W bool)."""
        stream, t = self.items[index]
        frames = self.frames[stream]
        return frames[t], frames[t + 1], self.flows[stream][t], self.virtual[stream][t], self.finite[stream][t]


def loss_weights(
    virtual: np.ndarray, finite: np.ndarray, flow: np.ndarray, virtual_mode: str, max_flow: float
) -> np.ndarray:
    """Per-pixel loss weight (H x W float32, 0 or 1): finite flow no longer than max_flow, and real
    pixels only when virtual_mode is "ignore"."""
    weight = finite & (np.linalg.norm(flow, axis=-1) <= max_flow)
    if virtual_mode == "ignore":
        weight &= ~virtual
    return weight.astype(np.float32)


def sequence_loss(
    predictions: list[torch.Tensor], target: torch.Tensor, weight: torch.Tensor, gamma: float
) -> torch.Tensor:
    """RAFT's loss: sum over the N updates i = 1..N of gamma^(N - i) times the weighted mean over pixels of
    |f_i - f_gt|_1 (|du| + |dv|). predictions: N tensors B x 2 x H x W; target B x 2 x H x W; weight B x H x W.
    Pixels of weight 0 contribute nothing, whatever their target holds; no weighted pixel at all gives 0."""
    total_weight = weight.sum().clamp_min(1)
    loss = target.new_zeros(())
    for i, prediction in enumerate(predictions, start=1):
        error = (prediction - target).abs().sum(dim=1)
        loss = loss + gamma ** (len(predictions) - i) * torch.where(weight > 0, error * weight, 0).sum() / total_weight
    return loss


@dataclass(frozen=True)
class FlowAugmentation:
    """Photometric jitter of both frames alike (gain, bias, gamma), independent sensor noise on each,
    and a horizontal flip of frames, flow (u negated) and weights together. Nothing is flipped
    vertically, which would turn the water below the sky upside down."""

    gain: tuple[float, float] = (0.7, 1.3)
    bias: tuple[float, float] = (-0.1, 0.1)
    gamma: tuple[float, float] = (0.7, 1.4)
    noise_std: tuple[float, float] = (0.0, 0.02)
    flip_probability: float = 0.5

    def __call__(self, frames: np.ndarray, flow: np.ndarray, weight: np.ndarray, rng: np.random.Generator):
        """frames 2 x H x W float32 in [0, 1], flow H x W x 2, weight H x W -> the augmented three."""
        frames = np.clip(frames * rng.uniform(*self.gain) + rng.uniform(*self.bias), 0, 1) ** rng.uniform(*self.gamma)
        frames = np.clip(frames + rng.normal(0, rng.uniform(*self.noise_std), frames.shape), 0, 1)
        if rng.random() < self.flip_probability:
            frames, flow, weight = frames[:, :, ::-1], flow[:, ::-1] * np.float32([-1, 1]), weight[:, ::-1]
        return np.ascontiguousarray(frames, dtype=np.float32), np.ascontiguousarray(flow), weight.copy()


def training_sample(
    pairs: FlowPairs, index: int, config: FlowTrainConfig, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    """A random crop of pair `index`: frames (2 x h x w float32 in [0, 1]), flow (2 x h x w), weight (h x w).

    A frame smaller than the crop is padded at the bottom and right with replicated edges (as
    RAFTSmallFlow pads), and the padding carries zero loss weight.
    """
    prev, curr, flow, virtual, finite = pairs.pair(index)
    crop_width, crop_height = config.crop
    height, width = prev.shape
    top = int(rng.integers(0, max(height - crop_height, 0) + 1))
    left = int(rng.integers(0, max(width - crop_width, 0) + 1))
    window = np.s_[top : top + crop_height, left : left + crop_width]
    frames = np.stack([prev[window], curr[window]]).astype(np.float32) / 255
    flow = flow[window]
    weight = loss_weights(virtual[window], finite[window], flow, config.virtual, config.max_flow)
    pad_bottom, pad_right = crop_height - frames.shape[1], crop_width - frames.shape[2]
    if pad_bottom or pad_right:
        frames = np.pad(frames, ((0, 0), (0, pad_bottom), (0, pad_right)), mode="edge")
        flow = np.pad(flow, ((0, pad_bottom), (0, pad_right), (0, 0)))
        weight = np.pad(weight, ((0, pad_bottom), (0, pad_right)))
    if config.augment:
        frames, flow, weight = FlowAugmentation()(frames, flow, weight, rng)
    return {"frames": frames, "flow": np.ascontiguousarray(flow.transpose(2, 0, 1)), "weight": weight}


class BatchOrder:
    """Which pairs step s trains on: every pair once per pass, in an order drawn from (seed, pass)."""

    def __init__(self, size: int, batch_size: int, seed: int):
        self.size, self.batch_size, self.seed = size, batch_size, seed
        self._orders: dict[int, np.ndarray] = {}

    def indices(self, step: int) -> list[int]:
        positions = range((step - 1) * self.batch_size, step * self.batch_size)
        return [int(self._order(position // self.size)[position % self.size]) for position in positions]

    def _order(self, pass_index: int) -> np.ndarray:
        if pass_index not in self._orders:
            self._orders = {pass_index: np.random.default_rng([self.seed, pass_index]).permutation(self.size)}
        return self._orders[pass_index]


def training_batch(pairs: FlowPairs, order: BatchOrder, step: int, config: FlowTrainConfig) -> dict[str, torch.Tensor]:
    """Step `step`'s batch; sample k's crop and augmentation come from a generator seeded (seed, step, k)."""
    samples = [
        training_sample(pairs, index, config, np.random.default_rng([config.seed, step, k]))
        for k, index in enumerate(order.indices(step))
    ]
    return {name: torch.from_numpy(np.stack([s[name] for s in samples])) for name in ("frames", "flow", "weight")}


def network_frames(frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """B x 2 x H x W gray in [0, 1] -> RAFT's two B x 3 x H x W inputs in [-1, 1]."""
    frames = frames * 2 - 1
    return frames[:, :1].expand(-1, 3, -1, -1), frames[:, 1:].expand(-1, 3, -1, -1)


@torch.no_grad()
def validate(network: torch.nn.Module, pairs: FlowPairs, updates: int, device: torch.device) -> dict[str, float]:
    """Mean end-point error of the last update over all, real and virtual pixels of finite true flow, on full
    frames padded as RAFTSmallFlow pads them. At virtual pixels the truth is the water surface's motion."""
    network.eval()
    sums = {"real": [0.0, 0], "virtual": [0.0, 0]}
    for index in range(len(pairs)):
        prev, curr, flow, virtual, finite = pairs.pair(index)
        height, width = prev.shape
        frames = torch.from_numpy(np.stack([prev, curr])[None]).to(device, torch.float32) / 255
        pad_bottom = max(RAFT_MIN_SIZE, height + -height % 8) - height
        pad_right = max(RAFT_MIN_SIZE, width + -width % 8) - width
        frames = F.pad(frames, (0, pad_right, 0, pad_bottom), mode="replicate")
        prediction = network(*network_frames(frames), num_flow_updates=updates)[-1]
        prediction = prediction[0, :, :height, :width].permute(1, 2, 0).cpu().numpy()
        error = np.linalg.norm(prediction - flow, axis=-1)
        for region, where in (("real", finite & ~virtual), ("virtual", finite & virtual)):
            sums[region][0] += float(error[where].sum())
            sums[region][1] += int(where.sum())
    network.train()

    def mean(total: float, count: int) -> float:
        return total / count if count else math.nan

    return {
        "val_epe": mean(sums["real"][0] + sums["virtual"][0], sums["real"][1] + sums["virtual"][1]),
        "val_epe_real": mean(*sums["real"]),
        "val_epe_virtual": mean(*sums["virtual"]),
    }


@dataclass
class FlowTrainResult:
    network: torch.nn.Module  # as it is after the last step
    history: list[dict]
    last_checkpoint: Path
    best_checkpoint: Path
    weights: Path  # the best network's plain state_dict, for marvis.nn.flow.RAFTSmallFlow(weights=...)


def train_flow(config: FlowTrainConfig) -> FlowTrainResult:
    """Train RAFT-small; see the module docstring for what is written.

    best.pt is chosen on val EPE over real pixels: there the dataset's flow is the apparent motion the
    LME must see, under either `virtual` choice, so runs with "surface" and "ignore" are judged on the
    same truth; at virtual pixels the truth is the surface's motion, which an "ignore" run is not asked
    to learn.
    """
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    device = resolve_device(config.device)
    out = Path(config.out)
    last_path, best_path, weights_path = out / "last.pt", out / "best.pt", out / WEIGHTS_NAME
    datasets = [read_manifest(root) for root in config.data]
    hashes = ([dataset.manifest_sha256 for dataset in datasets], [dataset.build_sha256 for dataset in datasets])
    train_pairs = FlowPairs(datasets, "train", config.scenes, config.cameras)
    val_pairs = FlowPairs(datasets, "val", config.scenes, config.cameras)

    torch.manual_seed(config.seed)
    network = raft_small(weights=None, progress=False).to(device).train()
    optimizer, scheduler = _optimizer_and_schedule(network, config)
    history, best_epe, step = [], math.inf, 0
    if config.resume:
        history, best_epe, step = _resume(network, optimizer, scheduler, config, last_path, hashes)

    order = BatchOrder(len(train_pairs), config.batch_size, config.seed)
    show_progress = config.progress and sys.stderr.isatty()
    window = {"loss": 0.0, "epe": 0.0, "steps": 0, "seconds": 0.0}
    run_start, first_step = time.perf_counter(), step + 1
    last_step = config.iterations if config.stop_at is None else min(config.stop_at, config.iterations)
    for step in range(first_step, last_step + 1):
        step_start = time.perf_counter()
        batch = {name: value.to(device) for name, value in training_batch(train_pairs, order, step, config).items()}
        lr = optimizer.param_groups[0]["lr"]
        loss, epe = _optimizer_step(network, optimizer, scheduler, batch, config, step, last_path)
        window["epe"] += epe
        window["loss"] += loss
        window["steps"] += 1
        window["seconds"] += time.perf_counter() - step_start
        seconds_per_step = (time.perf_counter() - run_start) / (step - first_step + 1)
        if show_progress:
            _progress(step, config.iterations, window["loss"] / window["steps"], seconds_per_step)
        if step % config.val_every and step != last_step:
            continue
        row = {
            "step": step,
            "lr": lr,
            "train_loss": window["loss"] / window["steps"],
            "train_epe": window["epe"] / window["steps"],
            **validate(network, val_pairs, config.eval_updates, device),
            "step_s": window["seconds"] / window["steps"],
            "elapsed_s": time.perf_counter() - run_start,
        }
        window = {"loss": 0.0, "epe": 0.0, "steps": 0, "seconds": 0.0}
        history.append(row)
        improved = row["val_epe_real"] < best_epe  # False for NaN (a val split without real pixels)
        best_epe = row["val_epe_real"] if improved else best_epe
        payload = _flow_payload(network, optimizer, scheduler, config, hashes, step, history, best_epe)
        _save(payload, last_path)
        if improved or not best_path.is_file():
            _save(payload, best_path)
            _save({name: value.cpu() for name, value in network.state_dict().items()}, weights_path)
        _report_row(out, history, config.iterations, seconds_per_step, show_progress)
    return FlowTrainResult(network, history, last_path, best_path, weights_path)


def _optimizer_and_schedule(network: torch.nn.Module, config: FlowTrainConfig):
    """RAFT's recipe: AdamW under a linear one-cycle schedule over the run's steps."""
    optimizer = torch.optim.AdamW(network.parameters(), lr=config.lr, weight_decay=config.weight_decay, eps=1e-8)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(
        optimizer, config.lr, total_steps=config.iterations, pct_start=0.05,
        cycle_momentum=False, anneal_strategy="linear",
    )  # fmt: skip
    return optimizer, scheduler


def _resume(network, optimizer, scheduler, config: FlowTrainConfig, last_path: Path, hashes):
    """The run's state restored from last.pt, once it is known to be this run's; returns its history, best val EPE
    on real pixels and the step it ended at."""
    state = _read_flow_checkpoint(last_path)
    check_resumable(config, state["train_config"], last_path, RESUMABLE_CHANGES)
    check_same_datasets(state, last_path, *hashes)
    network.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    torch.set_rng_state(state["rng_torch"])
    return state["history"], state["best_val_epe_real"], state["step"]


def _optimizer_step(network, optimizer, scheduler, batch: dict, config: FlowTrainConfig, step: int, last_path: Path):
    """One step on `batch`, gradients clipped; returns its sequence loss and the last update's mean EPE (weighted)."""
    predictions = network(*network_frames(batch["frames"]), num_flow_updates=config.train_updates)
    loss = sequence_loss(predictions, batch["flow"], batch["weight"], config.gamma)
    if not torch.isfinite(loss):
        raise MarvisError(
            f"training stopped: the loss is {loss.item()} at step {step}; "
            f"the last good checkpoint ({last_path if last_path.is_file() else 'none yet'}) is left as it was"
        )
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(network.parameters(), config.grad_clip)
    optimizer.step()
    scheduler.step()
    with torch.no_grad():
        weight = batch["weight"]
        epe = (torch.linalg.vector_norm(predictions[-1] - batch["flow"], dim=1) * weight).sum()
        mean_epe = (epe / weight.sum().clamp_min(1)).item()
    return loss.item(), mean_epe


def _progress(step: int, iterations: int, loss: float, seconds_per_step: float) -> None:
    print(
        f"\rstep {step}/{iterations} loss {loss:.4f} "
        f"| {seconds_per_step:.2f} s/step, ETA {_duration(seconds_per_step * (iterations - step))}   ",
        end="", file=sys.stderr,
    )  # fmt: skip


def _flow_payload(network, optimizer, scheduler, config: FlowTrainConfig, hashes, step, history, best_epe) -> dict:
    """last.pt's contents at a validation step: the weights and all that --resume needs to go on."""
    manifest_hashes, build_hashes = hashes
    return {
        "format": FLOW_CHECKPOINT_FORMAT, "version": FLOW_CHECKPOINT_VERSION, "architecture": "raft_small",
        "code_version": __version__, "train_config": asdict(config), "dataset_manifest_sha256": manifest_hashes,
        "dataset_build_sha256": build_hashes,
        "model": network.state_dict(), "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
        "step": step, "rng_torch": torch.get_rng_state(), "history": history, "best_val_epe_real": best_epe,
    }  # fmt: skip


def _report_row(out: Path, history: list[dict], iterations: int, seconds_per_step: float, show_progress: bool):
    """The latest validation row into metrics.csv and curves.png, and one line on stderr."""
    row = history[-1]
    write_csv(out / "metrics.csv", METRIC_COLUMNS, history)
    _plot_curves(out / "curves.png", history)
    if show_progress:
        print(file=sys.stderr)
    print(
        f"step {row['step']}/{iterations}: train loss {row['train_loss']:.4f} EPE {row['train_epe']:.3f} | "
        f"val EPE {row['val_epe']:.3f} (real {row['val_epe_real']:.3f}, virtual {row['val_epe_virtual']:.3f}) | "
        f"{row['step_s']:.2f} s/step, ETA {_duration(seconds_per_step * (iterations - row['step']))}",
        file=sys.stderr,
    )


def _duration(seconds: float) -> str:
    minutes = round(seconds / 60)
    return f"{minutes // 60}h {minutes % 60:02d}m" if minutes >= 60 else f"{minutes}m" if minutes else f"{seconds:.0f}s"


def _save(payload: dict, path: Path) -> None:
    with atomic_path(path) as temporary, open(temporary, "wb") as file:
        torch.save(payload, file)


def _read_flow_checkpoint(path: Path) -> dict:
    if not path.is_file():
        raise MarvisError(f"--resume: {path} does not exist; start without --resume")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises UnpicklingError, RuntimeError or EOFError by cause
        raise MarvisError(f"{path} is not a readable weights-only checkpoint ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("format") != FLOW_CHECKPOINT_FORMAT:
        raise MarvisError(f"{path} is not a flow training checkpoint; resume a run of `marvis train-flow`")
    if payload.get("version") != FLOW_CHECKPOINT_VERSION:
        raise MarvisError(
            f"{path} is flow checkpoint version {payload.get('version')!r}; this marvis reads {FLOW_CHECKPOINT_VERSION}"
        )
    return payload


def _plot_curves(path: Path, history: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [row["step"] for row in history]
    figure, (loss_axes, epe_axes) = plt.subplots(1, 2, figsize=(9, 3.5))
    loss_axes.plot(steps, [row["train_loss"] for row in history], marker="o")
    loss_axes.set(xlabel="step", ylabel="train sequence loss", yscale="log")
    for column, label in (("train_epe", "train"), ("val_epe_real", "val, real"), ("val_epe_virtual", "val, virtual")):
        epe_axes.plot(steps, [row[column] for row in history], marker="o", label=label)
    epe_axes.set(xlabel="step", ylabel="end-point error (px)", yscale="log")
    epe_axes.legend()
    for axes in (loss_axes, epe_axes):
        axes.grid(alpha=0.3)
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=100)
    plt.close(figure)
