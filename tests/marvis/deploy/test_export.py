"""`marvis export`: the ONNX network matches PyTorch in ONNX Runtime and OpenVINO; the sidecar tells the truth."""

import hashlib
import json

import cv2
import numpy as np
import onnx
import onnxruntime
import pytest
import torch

from marvis.cli import main
from marvis.data.features import FeatureExtractor, network_input
from marvis.data.manifest import read_manifest
from marvis.deploy.runtimes import OnnxRuntime, OpenVinoRuntime
from marvis.training.checkpoint import load_model

PARITY = 1e-4  # float32 logits
RESOLUTIONS = ((64, 36), (100, 60))  # the training size, and one that is not a multiple of 32


@pytest.fixture(scope="module")
def exported(trained_run, tmp_path_factory):
    _, result = trained_run
    out = tmp_path_factory.mktemp("export") / "marvis.onnx"
    assert main(["export", "--checkpoint", str(result.last_checkpoint), "--out", str(out)]) == 0
    return result.last_checkpoint, out


def real_inputs(dataset_root, checkpoint, size) -> torch.Tensor:
    """Network inputs of the test sequence's frame pairs, built as prediction builds them, at `size`."""
    _, settings, _ = load_model(checkpoint)
    extractor = FeatureExtractor(settings)
    dataset = read_manifest(dataset_root)
    sequence = next(s for s in dataset.sequences if s.split == "test")
    frames = [cv2.resize(cv2.imread(str(dataset.path(f["cam0"]["rgb"]))), size) for f in sequence.frames]
    grays = [cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) for frame in frames]
    inputs = [
        network_input(extractor.network_image(frame), extractor.lme_of(gray_prev, gray))
        for frame, gray_prev, gray in zip(frames[1:], grays, grays[1:], strict=False)
    ]
    return torch.stack(inputs)


def torch_logits(checkpoint, x: torch.Tensor) -> np.ndarray:
    model, _, _ = load_model(checkpoint)
    with torch.no_grad():
        return model(x).numpy()


def test_the_model_is_valid_onnx_of_opset_17_with_dynamic_size(exported):
    _, path = exported
    model = onnx.load(str(path))
    onnx.checker.check_model(model)
    assert max(entry.version for entry in model.opset_import if entry.domain in ("", "ai.onnx")) >= 17
    dims = model.graph.input[0].type.tensor_type.shape.dim
    assert [d.dim_param or d.dim_value for d in dims] == ["batch", 2, "height", "width"]


def test_the_export_writes_the_logits_resize_as_a_pixel_shuffle_and_norms_without_transposes(exported):
    # The export forms that OpenVINO runs faster (marvis/nn/model.py): the four feature upsamplings stay resizes,
    # the logits' one becomes a phase convolution and DepthToSpace, and no LayerNorm permutes its input.
    _, path = exported
    nodes = onnx.load(str(path)).graph.node
    operators = [node.op_type for node in nodes]
    assert operators.count("Resize") == 4
    assert operators.count("DepthToSpace") == 1
    assert "LayerNormalization" not in operators
    # The exporter transposes F.pad's small 1-D pads tensors; a feature map's transpose has a 4-D permutation.
    transposes = [node for node in nodes if node.op_type == "Transpose"]
    permutations = [list(onnx.helper.get_attribute_value(a)) for node in transposes for a in node.attribute]
    assert all(len(permutation) < 4 for permutation in permutations)


@pytest.mark.parametrize("width, height", RESOLUTIONS)
def test_onnxruntime_matches_pytorch_on_random_and_real_inputs(exported, synthetic_dataset, width, height):
    checkpoint, path = exported
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    random = torch.rand(2, 2, height, width, generator=torch.Generator().manual_seed(width))
    random[:, 1] *= 3  # LME in bits spans about 0 .. 3
    for x in (random, real_inputs(synthetic_dataset, checkpoint, (width, height))):
        expected = torch_logits(checkpoint, x)
        (logits,) = session.run(None, {"input": x.numpy()})
        assert logits.shape == (x.shape[0], 1, height, width)
        np.testing.assert_allclose(logits, expected, atol=PARITY, rtol=0)
        assert np.abs(expected).max() > 10 * PARITY  # the comparison is not between near-zero maps


@pytest.mark.parametrize("width, height", RESOLUTIONS)
def test_openvino_float32_and_the_onnxruntime_runtime_match_pytorch(exported, synthetic_dataset, width, height):
    checkpoint, path = exported
    x = real_inputs(synthetic_dataset, checkpoint, (width, height))
    expected = torch_logits(checkpoint, x)
    for runtime in (OnnxRuntime(path.read_bytes()), OpenVinoRuntime(path.read_bytes(), precision="f32")):
        np.testing.assert_allclose(runtime(x).numpy(), expected, atol=PARITY, rtol=0)


def test_the_sidecar_describes_the_pipeline_and_the_checkpoint(exported, synthetic_dataset, trained_run):
    checkpoint, path = exported
    config, _ = trained_run
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["model"] == path.name and sidecar["opset"] >= 17
    assert sidecar["input"]["channels"] == ["gray", "lme_k7"]
    assert sidecar["input"]["shape"] == ["batch", 2, "height", "width"]
    assert sidecar["flow"]["front_end"] == config.flow == "dis"
    assert sidecar["lme"] == {"windows": [7], "bins": 8, "alpha": 0.5, "beta": 0.5, "magnitude_scale": "max"}
    manifest_hash = hashlib.sha256((synthetic_dataset / "manifest.json").read_bytes()).hexdigest()
    assert sidecar["checkpoint"]["dataset_manifest_sha256"] == [manifest_hash]
    assert sidecar["checkpoint"]["sha256"] == hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    assert sidecar["checkpoint"]["data"] == [str(synthetic_dataset)]
    payload = torch.load(checkpoint, weights_only=True)
    assert sidecar["checkpoint"]["epoch"] == config.epochs == payload["epoch"]
    assert sidecar["checkpoint"]["last_epoch_metrics"]["val_iou"] == payload["history"][-1]["val_iou"]


def test_bad_export_options_get_one_line_errors(trained_run, tmp_path, capsys):
    _, result = trained_run
    for options, expected in (
        (["--out", str(tmp_path / "model.pt")], "must end in .onnx"),
        (["--out", str(tmp_path / "m.onnx"), "--opset", "16"], "opset must be 17"),
    ):
        assert main(["export", "--checkpoint", str(result.last_checkpoint), *options]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], lines
    assert not list(tmp_path.iterdir())  # nothing half-written
    missing = tmp_path / "missing.pt"
    assert main(["export", "--checkpoint", str(missing), "--out", str(tmp_path / "m.onnx")]) == 2
    assert "does not exist" in capsys.readouterr().err
