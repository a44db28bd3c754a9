"""Flow front ends: known translations recovered in the documented direction, RAFT weights, the EXR oracle."""

import cv2
import numpy as np
import OpenEXR
import pytest
import torch
from torchvision.models.optical_flow import raft_small

from marvis.errors import MarvisError
from marvis.nn.flow import (
    CONTRIB_MIN_SIDE,
    DeepFlow,
    DISFlow,
    DualTVL1Flow,
    FarnebackFlow,
    GroundTruthFlow,
    PCAFlow,
    RAFTSmallFlow,
    RLOFFlow,
    make_flow_front_end,
    read_flow_exr,
)


def textured_frame(height: int = 120, width: int = 160, seed: int = 0) -> np.ndarray:
    noise = np.random.default_rng(seed).random((height, width))
    return cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 2.0), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def translated(frame: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The frame with its content moved by (dx, dy): content at (x, y) lands at (x + dx, y + dy)."""
    shift = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(frame, shift, frame.shape[::-1], flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize(
    "front_end",
    [
        DISFlow("fast"),
        DISFlow("medium"),
        DISFlow("medium", refinement_iterations=25),
        FarnebackFlow(),
        DeepFlow(),
        DualTVL1Flow(),
        RLOFFlow(),
        PCAFlow(),
    ],
    ids=["dis-fast", "dis-medium", "dis-medium-refined", "farneback", "deepflow", "dualtvl1", "rlof", "pcaflow"],
)
@pytest.mark.parametrize("dx, dy", [(2.5, -1.25), (-1.0, 3.0)])
def test_recovers_a_known_translation_as_forward_flow(front_end, dx, dy):
    prev = textured_frame()
    flow = front_end(prev, translated(prev, dx, dy))
    assert flow.shape == (120, 160, 2) and flow.dtype == np.float32
    interior = flow[20:-20, 20:-20].reshape(-1, 2)
    np.testing.assert_allclose(np.median(interior, axis=0), [dx, dy], atol=0.15)


def test_dis_refinement_settings_reach_opencv_and_change_the_flow():
    refined = DISFlow("medium", refinement_iterations=25, refinement_alpha=10, refinement_delta=2, refinement_gamma=5)
    assert refined.refinement == {"iterations": 25, "alpha": 10.0, "delta": 2.0, "gamma": 5.0}
    assert DISFlow("medium").refinement == {"iterations": 5, "alpha": 20.0, "delta": 5.0, "gamma": 10.0}  # the preset's
    prev = textured_frame()
    curr = translated(prev, 1.5, 0.5)
    assert not np.array_equal(DISFlow("medium", refinement_iterations=0)(prev, curr), DISFlow("medium")(prev, curr))
    with pytest.raises(ValueError, match="refinement_iterations must be >= 0"):
        DISFlow(refinement_iterations=-1)
    with pytest.raises(ValueError, match="refinement_gamma=-1"):
        DISFlow(refinement_gamma=-1)


@pytest.mark.parametrize("front_end, name", [(PCAFlow(), "PCAFlow"), (RLOFFlow(), "RLOF")])
def test_contrib_estimators_refuse_frames_that_crash_opencv(front_end, name):
    small = textured_frame(CONTRIB_MIN_SIDE - 1, 160)
    with pytest.raises(ValueError, match=f"{name} needs frames of at least 64x64 pixels, got 160x63"):
        front_end(small, small)


def test_a_missing_contrib_build_is_one_line(monkeypatch):
    monkeypatch.delattr(cv2, "optflow")
    with pytest.raises(MarvisError, match="no optflow module; .* need opencv-contrib-python-headless"):
        DeepFlow()


def test_float_frames_in_unit_range_match_uint8_frames():
    prev = textured_frame()
    curr = translated(prev, 1.5, 0.5)
    dis = DISFlow()
    np.testing.assert_array_equal(dis(prev / 255.0, curr / 255.0), dis(prev, curr))


@pytest.mark.parametrize(
    "prev, curr, message",
    [
        (np.zeros((10, 10, 3), np.uint8), np.zeros((10, 10, 3), np.uint8), "2-D grayscale"),
        (np.zeros((10, 10), np.uint8), np.zeros((10, 12), np.uint8), "same size"),
        (np.zeros((10, 10), np.int16), np.zeros((10, 10), np.int16), "uint8"),
    ],
)
def test_bad_frames_are_refused_with_a_clear_message(prev, curr, message):
    with pytest.raises(ValueError, match=message):
        DISFlow()(prev, curr)


def test_front_ends_are_made_by_name():
    assert isinstance(make_flow_front_end("dis", preset="ultrafast"), DISFlow)
    assert isinstance(make_flow_front_end("ground_truth"), GroundTruthFlow)
    assert isinstance(make_flow_front_end("dis", preset="medium", refinement_iterations=25), DISFlow)
    for name, kind in (("deepflow", DeepFlow), ("dualtvl1", DualTVL1Flow), ("rlof", RLOFFlow), ("pcaflow", PCAFlow)):
        assert isinstance(make_flow_front_end(name), kind)
    with pytest.raises(ValueError, match="farneback"):
        make_flow_front_end("lucas_kanade")
    with pytest.raises(ValueError, match="ultrafast"):
        DISFlow("slow")


def test_raft_small_without_weights_warns_that_it_is_untrained():
    with pytest.warns(UserWarning, match="UNTRAINED"):
        raft = RAFTSmallFlow(flow_updates=1)
    prev = textured_frame(100, 120)
    flow = raft(prev, translated(prev, 1, 1))
    assert flow.shape == (100, 120, 2) and flow.dtype == np.float32 and np.isfinite(flow).all()


def test_raft_small_loads_weights_from_a_file(tmp_path, recwarn):
    torch.manual_seed(123)
    trained = raft_small(weights=None)
    path = tmp_path / "raft_small.pt"
    torch.save(trained.state_dict(), path)
    raft = RAFTSmallFlow(weights=path, flow_updates=1)
    assert not [w for w in recwarn if "UNTRAINED" in str(w.message)]
    loaded = raft.network.state_dict()
    for name, tensor in trained.state_dict().items():
        assert torch.equal(loaded[name], tensor), name
    with pytest.raises(ValueError, match="does not exist"):
        RAFTSmallFlow(weights=tmp_path / "missing.pt")


def write_flow_exr(path, u: np.ndarray, v: np.ndarray) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"u": u, "v": v}) as exr:
        exr.write(str(path))


def test_ground_truth_reads_the_dataset_flow_exactly(tmp_path):
    rng = np.random.default_rng(5)
    u, v = (rng.normal(0, 3, (30, 40)).astype(np.float32) for _ in range(2))
    path = tmp_path / "000000.exr"
    write_flow_exr(path, u, v)
    frames = np.zeros((30, 40), np.uint8), np.zeros((30, 40), np.uint8)
    flow = GroundTruthFlow()(*frames, flow_exr=path)
    assert flow.dtype == np.float32
    np.testing.assert_array_equal(flow[..., 0], u)
    np.testing.assert_array_equal(flow[..., 1], v)
    with pytest.raises(ValueError, match="40x30 flow"):
        GroundTruthFlow()(np.zeros((20, 40), np.uint8), np.zeros((20, 40), np.uint8), flow_exr=path)
    with pytest.raises(ValueError, match="flow_exr"):
        GroundTruthFlow()(*frames)


def test_flow_exr_without_u_and_v_is_refused(tmp_path):
    path = tmp_path / "depth.exr"
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"Z": np.ones((4, 4), np.float32)}) as exr:
        exr.write(str(path))
    with pytest.raises(ValueError, match="'u' and 'v'"):
        read_flow_exr(path)
    with pytest.raises(ValueError, match="does not exist"):
        read_flow_exr(tmp_path / "missing.exr")
