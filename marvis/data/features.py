"""Per-sample network inputs: flow, LME and EGC maps computed from a sequence's frames.

A sample is the pair (t-1, t) of cam0: the network sees gray (or RGB) t and the LME of the forward
flow t-1 -> t, and optionally motion cues of the same flow (CUES); training adds the EGC map of the stereo pair
(cam0 t, cam1 t).
"""

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from marvis.data.manifest import DatasetIndex, SequenceEntry
from marvis.errors import MarvisError
from marvis.nn.cues import flow_residual, homography_flow, magnitude
from marvis.nn.egc import LOWE_RATIO, SATURATION_PX, epipolar_error_map
from marvis.nn.flow import DISFlow, RAFTSmallFlow, make_flow_front_end, read_flow_exr
from marvis.nn.lme import LocalMotionEntropy, parse_magnitude_scale

IMAGE_KINDS = ("gray", "rgb")
FEATURE_CODE_VERSION = 3  # bump when compute_features changes what it writes, so old caches are not reused
FLOW_FRONT_ENDS = ("dis", "farneback", "deepflow", "dualtvl1", "rlof", "pcaflow", "raft_small", "ground_truth")
#: Motion cues of the pair's flow a network may see beside the LME, each a map in [0, 1): the flow's length, and the
#: length of what a homography fitted to the flow (RANSAC: the camera turning, or one plane) leaves unexplained.
#: Alone, on the unseen looks of studies/cues, their ROC AUC for "virtual" is 0.63 (0.89 and 0.84 from above
#: looking down) against the LME's 0.51.
CUES = ("flow_magnitude", "homography_residual")
CUE_SCALE_PX = 1.0  # a cue's length in pixels at the network's resolution maps to tanh(length / CUE_SCALE_PX)


@dataclass(frozen=True)
class FeatureSettings:
    """Everything that decides a sample's cached features; its hash names the cache directory."""

    flow: str = "dis"  # a FLOW_FRONT_ENDS name: raft_small with flow_weights; ground_truth is the oracle
    dis_preset: str = "fast"
    flow_weights: str | None = None  # raft_small's state_dict file; the cache key holds its sha256, not its path
    image: str = "gray"  # the frame channel(s) the network sees: gray (MARVIS) or rgb (the paper's baselines)
    lme_windows: tuple[int, ...] = (7,)  # () for no motion input
    lme_bins: int = 8
    lme_scale: str = "max"  # the LME's magnitude normalisation (marvis/nn/lme.py): max, pNN, px:V, width:F, log:F
    # The image width lme_windows are sized for: at another width they scale with it (windows_at). None: the
    # windows are fixed in pixels at every width.
    lme_window_width: int | None = None
    egc: bool = True  # compute the stereo epipolar error map (training's EGC term)
    egc_ratio: float = LOWE_RATIO
    egc_saturation_px: float = SATURATION_PX
    resolution: tuple[int, int] | None = None  # (width, height) the frames are resized to; None: as rendered
    cues: tuple[str, ...] = ()  # CUES names: motion maps of the flow beside the LME

    def __post_init__(self):
        object.__setattr__(self, "lme_windows", tuple(self.lme_windows))
        object.__setattr__(self, "cues", tuple(self.cues))
        if any(cue not in CUES for cue in self.cues) or len(set(self.cues)) != len(self.cues):
            raise MarvisError(f"cues must be distinct names among {', '.join(CUES)}, got {list(self.cues)}")
        if self.resolution is not None:
            object.__setattr__(self, "resolution", tuple(self.resolution))
        if self.flow not in FLOW_FRONT_ENDS:
            raise MarvisError(f"flow must be one of {FLOW_FRONT_ENDS}, got {self.flow!r}")
        if self.image not in IMAGE_KINDS:
            raise MarvisError(f"image must be one of {IMAGE_KINDS}, got {self.image!r}")
        if any(not isinstance(w, int) or w < 1 or w % 2 == 0 for w in self.lme_windows):
            raise MarvisError(f"lme_windows must be odd sizes >= 1 (or empty for no LME), got {self.lme_windows}")
        if not isinstance(self.lme_bins, int) or self.lme_bins < 2:
            raise MarvisError(f"lme_bins must be a whole number >= 2, got {self.lme_bins!r}")
        if self.lme_window_width is not None and (
            not isinstance(self.lme_window_width, int) or self.lme_window_width < 1
        ):
            raise MarvisError(f"lme_window_width must be a width in pixels >= 1 or None, got {self.lme_window_width!r}")
        try:
            parse_magnitude_scale(self.lme_scale)
        except ValueError as exc:
            raise MarvisError(f"lme_scale: {exc}") from None
        if (self.flow == "raft_small") != (self.flow_weights is not None):
            raise MarvisError(
                "flow_weights (a RAFT-small state_dict from marvis train-flow) goes with flow raft_small and only "
                f"with it; got flow {self.flow!r} and flow_weights {self.flow_weights!r}"
            )
        if self.flow_weights is not None and not Path(self.flow_weights).is_file():
            raise MarvisError(f"flow_weights: {self.flow_weights} does not exist (a state_dict from marvis train-flow)")

    @property
    def image_channels(self) -> int:
        return 3 if self.image == "rgb" else 1

    @property
    def in_channels(self) -> int:
        return self.image_channels + len(self.lme_windows) + len(self.cues)

    @property
    def uses_flow(self) -> bool:
        return bool(self.lme_windows or self.cues)

    def windows_at(self, width: int) -> tuple[int, ...]:
        """The LME windows for an image `width` pixels wide: lme_windows, or with lme_window_width each scaled by
        width / lme_window_width to the nearest odd size (ties up, at least 1), so a window covers the same part
        of the scene at any resolution."""
        if self.lme_window_width is None or width == self.lme_window_width:
            return self.lme_windows
        factor = width / self.lme_window_width
        return tuple(max(1, 2 * math.floor((window * factor - 1) / 2 + 0.5) + 1) for window in self.lme_windows)

    def key(self) -> str:
        features = asdict(self)
        if self.lme_window_width is None:  # settings from before the field existed keep their caches
            del features["lme_window_width"]
        if not self.cues:
            del features["cues"]
        if self.flow_weights is not None:  # the same weights anywhere on disk give the same features
            features["flow_weights"] = hashlib.sha256(Path(self.flow_weights).read_bytes()).hexdigest()
        text = json.dumps({"features": features, "code": FEATURE_CODE_VERSION}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def make_lme(self, width: int | None = None) -> LocalMotionEntropy | None:
        """The LME layer these settings describe for images `width` wide (windows_at; None: lme_windows as given);
        None for a model without motion input."""
        if not self.lme_windows:
            return None
        windows = self.lme_windows if width is None else self.windows_at(width)
        return LocalMotionEntropy(windows=windows, bins=self.lme_bins, magnitude_scale=self.lme_scale)

    def make_flow_front_end(self):
        """The flow estimator of these settings; ground truth, which a video lacks, falls back to DIS."""
        if self.flow == "raft_small":
            return RAFTSmallFlow(weights=self.flow_weights)
        if self.flow in ("dis", "ground_truth"):
            return DISFlow(self.dis_preset)
        return make_flow_front_end(self.flow)


class FeatureExtractor:
    """Frames -> network input: flow t-1 -> t, its LME maps, and frame t; one per process (OpenCV state)."""

    def __init__(self, settings: FeatureSettings):
        self.settings = settings
        self.lme = settings.make_lme()
        self._lme_by_width = {}  # with lme_window_width: one layer per image width seen
        self.flow_front_end = settings.make_flow_front_end() if settings.uses_flow else None

    def resize(self, image: np.ndarray, interpolation: int = cv2.INTER_AREA) -> np.ndarray:
        """`image` at the settings' resolution. Area averaging shrinks; enlarging with it would copy pixels into
        blocks (OpenCV's INTER_AREA upscales like nearest), so colour is enlarged bilinearly."""
        if self.settings.resolution is None or image.shape[1::-1] == self.settings.resolution:
            return image
        if interpolation == cv2.INTER_AREA and self.settings.resolution[0] > image.shape[1]:
            interpolation = cv2.INTER_LINEAR
        return cv2.resize(image, self.settings.resolution, interpolation=interpolation)

    def motion_entropy(self, flow: np.ndarray) -> np.ndarray:
        """LME maps (windows x H x W float32) of an H x W x 2 flow."""
        if self.lme is None:
            return np.zeros((0, *flow.shape[:2]), dtype=np.float32)
        lme = self.lme
        if self.settings.lme_window_width is not None:
            width = flow.shape[1]
            lme = self._lme_by_width.setdefault(width, self.settings.make_lme(width))
        with torch.inference_mode():
            return lme(torch.from_numpy(flow).permute(2, 0, 1)[None])[0].numpy()

    def motion_cues(self, flow: np.ndarray) -> np.ndarray:
        """The settings' CUES maps (cues x H x W float32 in [0, 1)) of an H x W x 2 flow."""
        maps = []
        for cue in self.settings.cues:
            vectors = flow if cue == "flow_magnitude" else flow_residual(flow, homography_flow(flow))
            maps.append(np.tanh(magnitude(vectors) / CUE_SCALE_PX))
        return np.stack(maps).astype(np.float32) if maps else np.zeros((0, *flow.shape[:2]), np.float32)

    def estimate_flow(self, gray_prev: np.ndarray, gray_curr: np.ndarray) -> np.ndarray:
        return self.flow_front_end(gray_prev, gray_curr)

    def lme_of(self, gray_prev: np.ndarray, gray_curr: np.ndarray) -> np.ndarray:
        """LME maps of the flow gray_prev -> gray_curr; no flow is estimated when there are no LME windows."""
        if self.lme is None:
            return np.zeros((0, *gray_curr.shape), dtype=np.float32)
        return self.motion_entropy(self.estimate_flow(gray_prev, gray_curr))

    def read_frame(self, path: Path) -> tuple[np.ndarray, np.ndarray]:
        """A frame file resized to the settings' resolution, as BGR and as gray (both ways the same pixels)."""
        bgr = self.resize(read_bgr(path))
        return bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)

    def network_image(self, bgr: np.ndarray) -> np.ndarray:
        """The network's image channels (C x H x W uint8, C = 1 gray or 3 RGB) of a BGR frame."""
        if self.settings.image == "rgb":
            return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).transpose(2, 0, 1))
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)[None]

    def pair_features(
        self,
        previous: np.ndarray | None,
        current: np.ndarray,
        flow: np.ndarray | None = None,
        right: np.ndarray | None = None,
        calibration: dict | None = None,
    ) -> dict[str, np.ndarray]:
        """What the network sees of frame t, from BGR frames t-1 and t of any size, at the settings' resolution:
        image (C x H x W uint8), lme (windows x H x W float16, the precision the feature cache keeps), cues (the
        settings' motion cues, cues x H x W float16) and egc (H x W float16, zeros without EGC or without `right`,
        cam1's frame t, and the rig's `calibration`).

        The LME is of `flow`, the renderer's t-1 -> t on t-1's grid (resized, its vectors scaled), or else of
        the flow estimated between the gray frames (`previous` is then needed). Training and eval (through
        compute_features and the cache), predict and bench's runtime probe all build the network's input here,
        so that no two of them can prepare the same frames differently.
        """
        bgr = self.resize(current)
        gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        height, width = gray.shape
        lme = np.zeros((0, height, width), dtype=np.float16)
        cues = np.zeros((0, height, width), dtype=np.float16)
        if self.settings.uses_flow:
            if flow is None:
                flow = self.estimate_flow(cv2.cvtColor(self.resize(previous), cv2.COLOR_BGR2GRAY), gray)
            else:
                scale = np.float32([width / flow.shape[1], height / flow.shape[0]])
                flow = self.resize(flow, cv2.INTER_LINEAR) * scale
            flow = np.ascontiguousarray(flow, dtype=np.float32)
            if self.lme is not None:
                lme = self.motion_entropy(flow).astype(np.float16)
            cues = self.motion_cues(flow).astype(np.float16)
        egc = np.zeros((height, width), dtype=np.float16)
        if self.settings.egc and right is not None:
            # K is scaled by the resize from the frames' own size to the settings' resolution.
            scale_x, scale_y = width / current.shape[1], height / current.shape[0]
            egc = epipolar_error_map(
                gray,
                cv2.cvtColor(self.resize(right), cv2.COLOR_BGR2GRAY),
                _scaled_intrinsics(calibration["K0"], scale_x, scale_y),
                _scaled_intrinsics(calibration["K1"], scale_x, scale_y),
                np.array(calibration["T_cam1_cam0"]),
                ratio=self.settings.egc_ratio,
                saturation_px=self.settings.egc_saturation_px,
                D0=calibration.get("D0"),  # lens distortion: absent for pinholes, and unchanged by resizing
                D1=calibration.get("D1"),
            ).astype(np.float16)
        return {"image": self.network_image(bgr), "lme": lme, "cues": cues, "egc": egc}


def network_input(
    image: np.ndarray | torch.Tensor, lme_maps: np.ndarray | torch.Tensor, cues: np.ndarray | torch.Tensor | None = None
) -> torch.Tensor:
    """(channels + windows + cues) x H x W: the image (C x H x W, or H x W gray) in [0, 1], the LME maps, then the
    motion cues (none where None: features cached before cues existed hold none).

    uint8 images are divided by 255; float ones are taken as already in [0, 1].
    """
    image = torch.as_tensor(image)
    image = image.float().div(255) if image.dtype == torch.uint8 else image.float()
    parts = [image[None] if image.ndim == 2 else image, torch.as_tensor(lme_maps).float()]
    if cues is not None:
        parts.append(torch.as_tensor(cues).float())
    return torch.cat(parts)


def features_input(features: dict) -> torch.Tensor:
    """network_input of pair_features' (or the feature cache's) arrays."""
    return network_input(features["image"], features["lme"], features.get("cues"))


def read_bgr(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise MarvisError(f"cannot read image {path}")
    return image


def _scaled_intrinsics(K: list, scale_x: float, scale_y: float) -> np.ndarray:
    """K for an image resized by (scale_x, scale_y), with OpenCV's pixel-centre convention."""
    K = np.array(K, dtype=np.float64)
    K[0, 0] *= scale_x
    K[1, 1] *= scale_y
    K[0, 2] = (K[0, 2] + 0.5) * scale_x - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * scale_y - 0.5
    return K


def compute_features(dataset: DatasetIndex, sequence: SequenceEntry, t: int, extractor: FeatureExtractor) -> dict:
    """The cached arrays of sample (t-1, t): pair_features of its cam0 frames (with the renderer's flow for
    ground_truth, and cam1's frame t for the EGC map) and mask t (0/1 uint8) at the settings' resolution."""
    settings = extractor.settings
    previous, current = sequence.frames[t - 1]["cam0"], sequence.frames[t]["cam0"]
    flow = None
    if settings.uses_flow and settings.flow == "ground_truth":
        # The dataset's flow of frame t-1 is the forward flow t-1 -> t on t-1's grid.
        flow = read_flow_exr(dataset.path(previous["flow"]))
    estimated = settings.uses_flow and flow is None  # only an estimated flow needs frame t-1
    right = (sequence.frames[t].get("cam1") or {}).get("rgb") if settings.egc else None
    arrays = extractor.pair_features(
        read_bgr(dataset.path(previous["rgb"])) if estimated else None,
        read_bgr(dataset.path(current["rgb"])),
        flow=flow,
        right=read_bgr(dataset.path(right)) if right else None,
        calibration=sequence.calibration,
    )
    mask = cv2.imread(str(dataset.path(current["mask"])), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise MarvisError(f"cannot read mask {dataset.path(current['mask'])}")
    return {**arrays, "mask": (extractor.resize(mask, cv2.INTER_NEAREST) > 127).astype(np.uint8)}
