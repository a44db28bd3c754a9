"""Training and evaluation samples: cached features read back by DataLoader workers, augmentation.

Flow, LME and EGC cost far more than a training step, so each sample's features are computed once,
written to a cache directory keyed by the settings that produced them and the dataset's build
(manifest and scene.json files). The baselines and ablations read the same samples with RGB instead
of gray, or with no LME maps at all (then no flow is computed).
"""

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from marvis.data.features import (
    FeatureExtractor,
    FeatureSettings,
    compute_features,
    features_input,
)
from marvis.data.manifest import SPLITS, DatasetIndex, SequenceEntry
from marvis.errors import MarvisError
from marvis.files import atomic_path, write_text


def loader_workers(workers: int) -> dict:
    """DataLoader arguments for `workers` worker processes, started by a fork server.

    A plain fork copies the parent's threads' locks mid-use: after ONNX Runtime, OpenVINO or inductor have run
    in the process (marvis bench, predict, tests), a forked worker can crash the run. The fork server starts
    clean and forks workers from there.
    """
    return {"num_workers": workers, "multiprocessing_context": "forkserver" if workers > 0 else None}


@dataclass(frozen=True)
class Augmentation:
    """Photometric jitter, noise and blur of the image channels, and a horizontal flip of every map together.

    Flow, LME and EGC are computed once from the clean frames (they are cached), so the jitter touches only the
    network's image input (gain, bias and gamma alike on every colour channel). A flip is applied to gray, LME, mask
    and EGC alike: the LME of a mirrored flow is the mirrored LME (magnitudes are kept and the 8 angle sectors map
    onto each other), and an EGC value stays with its keypoint. Nothing is flipped vertically or swapped between
    cameras, which would break the water-sky layout and the stereo geometry.
    """

    gain: tuple[float, float] = (0.8, 1.2)
    bias: tuple[float, float] = (-0.1, 0.1)
    gamma: tuple[float, float] = (0.8, 1.25)
    noise_std: tuple[float, float] = (0.0, 0.03)
    blur_probability: float = 0.3
    blur_sigma: tuple[float, float] = (0.3, 1.2)
    flip_probability: float = 0.5

    def __call__(self, sample: dict, rng: np.random.Generator) -> dict:
        image = sample["image"].astype(np.float32) / 255  # C x H x W
        if rng.random() < self.blur_probability:
            sigma = rng.uniform(*self.blur_sigma)
            image = np.stack([cv2.GaussianBlur(channel, (0, 0), sigma) for channel in image])
        image = np.clip(image * rng.uniform(*self.gain) + rng.uniform(*self.bias), 0, 1) ** rng.uniform(*self.gamma)
        image = np.clip(image + rng.normal(0, rng.uniform(*self.noise_std), image.shape), 0, 1).astype(np.float32)
        out = dict(sample, image=image)
        if rng.random() < self.flip_probability:
            # copy(), not ascontiguousarray(): an empty array (no LME maps) counts as contiguous, so
            # ascontiguousarray would hand back the flipped view with its negative stride.
            out = {name: np.flip(value, axis=-1).copy() for name, value in out.items()}
        return out


def _write_npz_atomically(path: Path, arrays: dict) -> None:
    # atomic_path's names are unique: DataLoader workers and DDP ranks may build the same sample at once.
    with atomic_path(path) as temporary, open(temporary, "wb") as file:
        np.savez(file, **arrays)


def check_share(share: float) -> None:
    """Refuse a train_share outside (0, 1] in one line."""
    if not 0.0 < share <= 1.0:
        raise MarvisError(f"train_share must be in (0, 1] (1 = every training sequence), got {share!r}")


def share_of_sequences(sequences: list[SequenceEntry], share: float) -> list[int]:
    """Positions in `sequences` of `share` of them, taken per scene and camera placement (share * n rounded half
    up, at least one), so a smaller training set keeps the mix of looks and views. Each group is ordered by the
    SHA-256 of the ids, not by a training seed: every seed of one share trains on the same sequences, and a
    smaller share's are a subset of a larger one's (a learning curve over nested sets)."""
    check_share(share)
    groups: dict[tuple[str, str], list[int]] = {}
    for position, sequence in enumerate(sequences):
        groups.setdefault((sequence.scene, sequence.camera), []).append(position)
    kept = []
    for positions in groups.values():
        ordered = sorted(positions, key=lambda k: hashlib.sha256(sequences[k].id.encode()).hexdigest())
        kept += ordered[: max(1, math.floor(share * len(ordered) + 0.5))]
    return sorted(kept)


def _layers_read(settings: FeatureSettings) -> tuple[tuple[str, str, str], ...]:
    """(camera, layer, what needs it) of every layer a sample reads besides cam0's rgb (docs/dataset.md#levels)."""
    flow = (("cam0", "flow", "--flow ground_truth"),) if settings.flow == "ground_truth" and settings.uses_flow else ()
    egc = "the EGC term of training (--egc-weight 0 trains without it)"
    stereo = (("cam1", "rgb", egc), ("cam1", "calibration", egc)) if settings.egc else ()
    return (("cam0", "mask", "scoring and training"), *flow, *stereo)


@dataclass
class MarvisSamples(torch.utils.data.Dataset):
    """The (t-1, t) cam0 samples of one split over several datasets, with features cached on disk.

    split "all" takes every sequence; a non-empty `scenes` keeps only those scenes' sequences
    (the unseen-domain test trains on some scene families and tests on others).
    Items are dicts: input ((channels + windows) x H x W), mask (1 x H x W, 1 = virtual), egc (1 x H x W)
    and index. With an augmentation, sample i of epoch e is augmented by a generator seeded with
    (seed, e, i), so a run is reproducible whatever the number of workers, and a resumed run
    matches an uninterrupted one. Set `epoch` before iterating each epoch.
    """

    datasets: list[DatasetIndex]
    split: str
    settings: FeatureSettings
    cache_root: Path
    augmentation: Augmentation | None = None
    seed: int = 0
    scenes: tuple[str, ...] = ()
    share: float = 1.0  # of each scene's and camera placement's sequences (share_of_sequences)
    epoch: int = 0
    items: list[tuple[int, int, int]] = field(init=False)
    settings_key: str = field(init=False)  # settings.key() once: it hashes RAFT weights, a file read per call

    def __post_init__(self):
        self.cache_root = Path(self.cache_root)
        self.settings_key = self.settings.key()
        self.scenes = tuple(self.scenes)
        if self.split not in (*SPLITS, "all"):
            raise MarvisError(f"split must be one of {', '.join(SPLITS)} or all, got {self.split!r}")
        known_scenes = {sequence.scene for dataset in self.datasets for sequence in dataset.sequences}
        unknown = sorted(set(self.scenes) - known_scenes)
        if unknown:
            raise MarvisError(f"scenes {unknown} are not in the datasets; they hold {sorted(known_scenes)}")
        chosen = [
            (dataset_index, sequence_index)
            for dataset_index, dataset in enumerate(self.datasets)
            for sequence_index, sequence in enumerate(dataset.sequences)
            if self.split in ("all", sequence.split) and (not self.scenes or sequence.scene in self.scenes)
        ]
        kept = share_of_sequences([self.datasets[d].sequences[k] for d, k in chosen], self.share)
        for dataset_index, sequence_index in (chosen[position] for position in kept):
            dataset = self.datasets[dataset_index]
            dataset.require([dataset.sequences[sequence_index]], _layers_read(self.settings))
        self.items = [
            (dataset_index, sequence_index, t)
            for dataset_index, sequence_index in (chosen[position] for position in kept)
            for t in range(1, len(self.datasets[dataset_index].sequences[sequence_index].frames))
        ]
        if not self.items:
            roots = ", ".join(str(d.root) for d in self.datasets)
            among = f" among scenes {', '.join(self.scenes)}" if self.scenes else ""
            raise MarvisError(
                f"no {self.split} samples in {roots}{among}: no {self.split} sequence with at least 2 frames "
                f"(splits are per sequence; render 3 or more sequences to get train, val and test)"
            )
        self._extractor = None

    def __len__(self) -> int:
        return len(self.items)

    def __getstate__(self) -> dict:
        # The extractor holds OpenCV state that cannot be pickled; each worker builds its own.
        return dict(self.__dict__, _extractor=None)

    def sequence_of(self, index: int) -> SequenceEntry:
        dataset_index, sequence_index, _ = self.items[index]
        return self.datasets[dataset_index].sequences[sequence_index]

    def cache_path(self, index: int) -> Path:
        dataset_index, sequence_index, t = self.items[index]
        dataset = self.datasets[dataset_index]
        name = dataset.sequences[sequence_index].id.replace("/", "__")
        return self.cache_root / self.settings_key / dataset.build_sha256[:16] / f"{name}_{t:06d}.npz"

    def features(self, index: int) -> dict:
        """The sample's cached arrays, computed and written on first use."""
        path = self.cache_path(index)
        if path.is_file():
            with np.load(path) as arrays:
                return {name: arrays[name] for name in arrays.files}
        if self._extractor is None:
            self._extractor = FeatureExtractor(self.settings)
        dataset_index, sequence_index, t = self.items[index]
        dataset = self.datasets[dataset_index]
        arrays = compute_features(dataset, dataset.sequences[sequence_index], t, self._extractor)
        path.parent.mkdir(parents=True, exist_ok=True)
        settings_file = path.parent.parent / "settings.json"
        if not settings_file.is_file():
            write_text(settings_file, json.dumps(asdict(self.settings), indent=2))
        _write_npz_atomically(path, arrays)
        return arrays

    def __getitem__(self, index: int) -> dict:
        arrays = self.features(index)
        if self.augmentation is not None:
            arrays = self.augmentation(arrays, np.random.default_rng([self.seed, self.epoch, index]))
        return {
            "input": features_input(arrays),
            "mask": torch.from_numpy(arrays["mask"]).float()[None],
            "egc": torch.from_numpy(arrays["egc"]).float()[None],
            "index": index,
        }
