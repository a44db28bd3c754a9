"""Optical flow front ends: one call, several estimators, and the dataset's ground truth as an oracle.

Every front end is called as front_end(gray_prev, gray_curr, flow_exr=None) with two grayscale
frames of one camera at t-1 and t (uint8, or float in [0, 1]), and returns the forward flow from t-1 to t
on the pixel grid of frame t-1: H x W x 2 float32 in pixels, u right and v down, so a point at
(x, y) in frame t-1 is at (x + u, y + v) in frame t. This is the direction the paper feeds to
the LME layer (flow between t - dt and t) and the direction the dataset stores: cam0/flow/NNNNNN.exr
is the forward flow from frame NNNNNN to the next, so the oracle for the pair (t-1, t) reads the
file of frame t-1. Only the oracle reads `flow_exr`; the estimators accept it so that a caller
can treat every front end alike.

Besides DIS, Farneback and RAFT-small, opencv-contrib's optflow module gives DeepFlow, DualTVL1, RLOF and
PCAFlow; `marvis flow-eval` (marvis/studies/flow_eval.py) measures them all against the dataset's flow.
"""

import warnings
from pathlib import Path

import cv2
import numpy as np
import OpenEXR
import torch
import torch.nn.functional as F
from torchvision.models.optical_flow import raft_small

from marvis.errors import MarvisError

RAFT_MIN_SIZE = 128
#: PCAFlow and RLOF track sparse points through image pyramids; on frames with a side below this OpenCV 4.11's
#: contrib code corrupts the heap and aborts the process (PCAFlow below about 64 rows, RLOF at 32 px and below),
#: so they refuse such frames with an error instead.
CONTRIB_MIN_SIDE = 64
DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


def as_gray_uint8(frame: np.ndarray, name: str) -> np.ndarray:
    """The frame as a contiguous 8-bit grayscale image; floats are read as [0, 1]."""
    frame = np.asarray(frame)
    if frame.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D grayscale image (H x W), got shape {frame.shape}; "
            "convert colour with cv2.cvtColor(..., cv2.COLOR_RGB2GRAY)"
        )
    if frame.dtype == np.uint8:
        return np.ascontiguousarray(frame)
    if np.issubdtype(frame.dtype, np.floating):
        return np.ascontiguousarray(np.clip(np.rint(frame * 255), 0, 255).astype(np.uint8))
    raise ValueError(f"{name} must be uint8 (0..255) or floating point (0..1), got {frame.dtype}")


def _check_pair(gray_prev: np.ndarray, gray_curr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    prev, curr = as_gray_uint8(gray_prev, "gray_prev"), as_gray_uint8(gray_curr, "gray_curr")
    if prev.shape != curr.shape:
        raise ValueError(f"gray_prev and gray_curr must have the same size, got {prev.shape} and {curr.shape}")
    return prev, curr


class DISFlow:
    """OpenCV's Dense Inverse Search: the default, fast enough for real time on one CPU core.

    The preset fixes the patch search; the variational refinement that smooths its patch flow can be
    changed on top of it (None keeps the preset's: 0 iterations at ultrafast, 5 at fast and medium;
    alpha 20, delta 5, gamma 10), so "medium with more refinement" is a preset plus one number.
    """

    def __init__(
        self,
        preset: str = "fast",
        refinement_iterations: int | None = None,
        refinement_alpha: float | None = None,
        refinement_delta: float | None = None,
        refinement_gamma: float | None = None,
    ):
        if preset not in DIS_PRESETS:
            raise ValueError(f"unknown DIS preset {preset!r}; choose one of {sorted(DIS_PRESETS)}")
        if refinement_iterations is not None and refinement_iterations < 0:
            raise ValueError(f"refinement_iterations must be >= 0, got {refinement_iterations}")
        weights = {"alpha": refinement_alpha, "delta": refinement_delta, "gamma": refinement_gamma}
        negative = [f"refinement_{name}={value}" for name, value in weights.items() if value is not None and value < 0]
        if negative:
            raise ValueError(f"the variational refinement weights must be >= 0, got {', '.join(negative)}")
        self.preset = preset
        self._dis = cv2.DISOpticalFlow_create(DIS_PRESETS[preset])
        if refinement_iterations is not None:
            self._dis.setVariationalRefinementIterations(refinement_iterations)
        for name, value in weights.items():
            if value is not None:
                getattr(self._dis, f"setVariationalRefinement{name.capitalize()}")(value)

    @property
    def refinement(self) -> dict:
        """The variational refinement OpenCV runs: iterations and the alpha, delta, gamma weights."""
        return {
            "iterations": self._dis.getVariationalRefinementIterations(),
            "alpha": self._dis.getVariationalRefinementAlpha(),
            "delta": self._dis.getVariationalRefinementDelta(),
            "gamma": self._dis.getVariationalRefinementGamma(),
        }

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        return self._dis.calc(prev, curr, None)


class FarnebackFlow:
    """OpenCV's Farneback polynomial-expansion flow, a classical dense baseline."""

    def __init__(
        self,
        pyr_scale: float = 0.5,
        levels: int = 3,
        winsize: int = 15,
        iterations: int = 3,
        poly_n: int = 5,
        poly_sigma: float = 1.2,
    ):
        self.parameters = (pyr_scale, levels, winsize, iterations, poly_n, poly_sigma, 0)

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        return cv2.calcOpticalFlowFarneback(prev, curr, None, *self.parameters)


def _check_min_side(frame: np.ndarray, name: str) -> None:
    if min(frame.shape) < CONTRIB_MIN_SIDE:
        raise ValueError(
            f"{name} needs frames of at least {CONTRIB_MIN_SIDE}x{CONTRIB_MIN_SIDE} pixels, got "
            f"{frame.shape[1]}x{frame.shape[0]} (OpenCV's {name} crashes the process on small frames)"
        )


def _optflow():
    """cv2.optflow, which only opencv-contrib builds have."""
    optflow = getattr(cv2, "optflow", None)
    if optflow is None:
        raise MarvisError(
            f"this OpenCV ({cv2.__version__}) has no optflow module; DeepFlow, DualTVL1, RLOF and PCAFlow need "
            "opencv-contrib-python-headless (the project's pinned OpenCV: pip install -e .)"
        )
    return optflow


class DeepFlow:
    """opencv-contrib's DeepFlow (Weinzaepfel et al. 2013): variational flow, accurate and slow."""

    def __init__(self):
        self._flow = _optflow().createOptFlow_DeepFlow()

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        return self._flow.calc(prev, curr, None)


class DualTVL1Flow:
    """opencv-contrib's TV-L1 flow (Zach et al. 2007): robust to outliers, one of the slowest on a CPU."""

    def __init__(self):
        self._flow = _optflow().DualTVL1OpticalFlow_create()

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        return self._flow.calc(prev, curr, None)


class RLOFFlow:
    """opencv-contrib's dense Robust Local Optical Flow (Senst et al.): sparse RLOF on a 6 px grid, EPIC-interpolated.

    Frames need both sides >= CONTRIB_MIN_SIDE pixels.
    """

    def __init__(self):
        self._flow = _optflow().DenseRLOFOpticalFlow_create()

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        _check_min_side(prev, "RLOF")
        # RLOF accepts only 3-channel 8-bit frames; the gray frame three times is the same signal.
        flow = self._flow.calc(cv2.cvtColor(prev, cv2.COLOR_GRAY2BGR), cv2.cvtColor(curr, cv2.COLOR_GRAY2BGR), None)
        # On small frames it can return NaN, over whole frames at 96x64 (not seen from 128x72 up): no estimate,
        # so no motion, rather than a NaN that would spread through the LME.
        return np.nan_to_num(flow, nan=0.0, posinf=0.0, neginf=0.0)


class PCAFlow:
    """opencv-contrib's PCAFlow (Wulff and Black 2015): sparse matches fitted by a basis of smooth flows, fast.

    Frames need both sides >= CONTRIB_MIN_SIDE pixels.
    """

    def __init__(self):
        self._flow = _optflow().createOptFlow_PCAFlow()

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        _check_min_side(prev, "PCAFlow")
        return self._flow.calc(prev, curr, None)


class RAFTSmallFlow:
    """torchvision's RAFT-small (the paper's flow network), with weights from a file.

    The project downloads nothing at run time, so without `weights` the network is untrained
    and its flow is meaningless until it is trained (e.g. on AquaSim's ground-truth flow through
    `network`, a plain torch module); a warning says so.
    """

    def __init__(self, weights: str | Path | None = None, flow_updates: int = 12, device: str = "cpu"):
        if flow_updates < 1:
            raise ValueError(f"flow_updates must be >= 1, got {flow_updates}")
        self.network = raft_small(weights=None, progress=False)
        if weights is None:
            warnings.warn(
                "RAFTSmallFlow without weights is an UNTRAINED network: its flow is noise. "
                "Pass weights=<state_dict file> or train `network` on ground-truth flow first.",
                stacklevel=2,
            )
        else:
            path = Path(weights)
            if not path.is_file():
                raise ValueError(f"RAFT-small weights file {path} does not exist")
            self.network.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        self.network.eval().to(device)
        self.flow_updates = flow_updates
        self.device = device

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, curr = _check_pair(gray_prev, gray_curr)
        height, width = prev.shape
        # RAFT wants 3 channels in [-1, 1], sizes divisible by 8 (its 1/8 feature grid) and at
        # least 128 pixels (its correlation pyramid halves that grid three times).
        frames = torch.from_numpy(np.stack([prev, curr])).to(self.device, torch.float32) / 127.5 - 1
        pad_bottom = max(RAFT_MIN_SIZE, height + -height % 8) - height
        pad_right = max(RAFT_MIN_SIZE, width + -width % 8) - width
        frames = F.pad(frames[:, None], (0, pad_right, 0, pad_bottom), mode="replicate").expand(-1, 3, -1, -1)
        with torch.inference_mode():
            flow = self.network(frames[:1], frames[1:], num_flow_updates=self.flow_updates)[-1]
        return flow[0, :, :height, :width].permute(1, 2, 0).cpu().numpy().astype(np.float32)


def read_flow_exr(path: str | Path) -> np.ndarray:
    """A dataset flow EXR (channels u and v, pixels) as H x W x 2 float32."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"flow file {path} does not exist")
    with OpenEXR.File(str(path), separate_channels=True) as exr:
        channels = exr.channels()
        if "u" not in channels or "v" not in channels:
            raise ValueError(f"{path} has channels {sorted(channels)}; a flow EXR needs channels 'u' and 'v'")
        return np.stack([channels["u"].pixels, channels["v"].pixels], axis=-1).astype(np.float32)


class GroundTruthFlow:
    """The oracle: the renderer's exact flow, for ablations that remove flow error from the study.

    Call it with the pair and `flow_exr`, the dataset's flow file of frame t-1 (forward, t-1 -> t).
    Note that at virtual pixels it is the motion of the water surface point, not of the image
    seen in it (see docs/dataset.md).
    """

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, _ = _check_pair(gray_prev, gray_curr)
        if flow_exr is None:
            raise ValueError("the ground-truth front end needs flow_exr, the dataset's flow file of frame t-1")
        flow = read_flow_exr(flow_exr)
        if flow.shape[:2] != prev.shape:
            raise ValueError(
                f"{flow_exr} holds a {flow.shape[1]}x{flow.shape[0]} flow "
                f"but the frames are {prev.shape[1]}x{prev.shape[0]}"
            )
        return flow


class ZeroFlow:
    """No motion at all: the reference an estimator must beat. Its EPE is the mean length of the true flow,
    which in small, slow frames (192x108: a median of 0.17 px a frame) is already a fraction of a pixel."""

    def __call__(self, gray_prev: np.ndarray, gray_curr: np.ndarray, flow_exr: str | Path | None = None) -> np.ndarray:
        prev, _ = _check_pair(gray_prev, gray_curr)
        return np.zeros((*prev.shape, 2), dtype=np.float32)


FRONT_ENDS = {
    "zero": ZeroFlow,
    "dis": DISFlow,
    "farneback": FarnebackFlow,
    "deepflow": DeepFlow,
    "dualtvl1": DualTVL1Flow,
    "rlof": RLOFFlow,
    "pcaflow": PCAFlow,
    "raft_small": RAFTSmallFlow,
    "ground_truth": GroundTruthFlow,
}


def make_flow_front_end(name: str, **options):
    """A flow front end by name (a key of FRONT_ENDS: "dis", "farneback", the contrib "deepflow", "dualtvl1",
    "rlof", "pcaflow", "raft_small", "ground_truth") and its options."""
    if name not in FRONT_ENDS:
        raise ValueError(f"unknown flow front end {name!r}; choose one of {sorted(FRONT_ENDS)}")
    return FRONT_ENDS[name](**options)
