"""INT8 OpenVINO (marvis/deploy/quantize.py): close to float32 on held-out samples, cached by network and data, refused
on the test split and without calibration inputs or a cache; a process that used OpenVINO still takes signals."""

import subprocess
import sys

import pytest
import torch

from marvis.data.manifest import read_manifest
from marvis.data.samples import MarvisSamples
from marvis.deploy.export import onnx_bytes
from marvis.deploy.quantize import MODEL_FILE, SampleInputs, dataset_calibration, int8_model
from marvis.deploy.runtimes import OpenVinoRuntime, make_runtime
from marvis.errors import MarvisError
from marvis.nn.metrics import PixelCounts
from marvis.training.checkpoint import load_model


@pytest.fixture(scope="module")
def network(trained_run):
    """The briefly trained network, its feature settings and its float32 ONNX bytes."""
    model, settings, _ = load_model(trained_run[1].last_checkpoint)
    return model, settings, onnx_bytes(model, settings.in_channels)


def split(dataset, settings, name, tmp_path_factory) -> MarvisSamples:
    return MarvisSamples([read_manifest(dataset)], name, settings, tmp_path_factory.getbasetemp() / "int8_features")


def test_int8_probabilities_and_iou_stay_close_to_float32(network, synthetic_dataset, tmp_path_factory):
    model, settings, _ = network
    features = tmp_path_factory.getbasetemp() / "int8_features"
    calibration = dataset_calibration([synthetic_dataset], settings, features, "train", count=6)
    assert len(calibration) == 6 and calibration[0].shape == (1, settings.in_channels, 36, 64)
    cache = tmp_path_factory.mktemp("int8_cache")
    int8 = make_runtime("openvino", model, settings.in_channels, precision="int8", calibration=calibration,
                        cache_dir=cache)  # fmt: skip
    float32 = make_runtime("openvino", model, settings.in_channels, precision="f32")
    assert int8.precision == "int8" and float32.precision == "float32"
    test = split(synthetic_dataset, settings, "test", tmp_path_factory)
    counts, counts_float, differences, probabilities, flipped = PixelCounts(), PixelCounts(), [], [], 0
    for index in range(len(test)):
        sample = test[index]
        p_int8, p_float = (torch.sigmoid(runtime(sample["input"][None]))[0] for runtime in (int8, float32))
        differences.append((p_int8 - p_float).abs().flatten())
        probabilities.append(p_float.flatten())
        counts.update(p_int8 > 0.5, sample["mask"] > 0.5)
        counts_float.update(p_float > 0.5, sample["mask"] > 0.5)
        flipped += ((p_int8 > 0.5) != (p_float > 0.5)).sum().item()
    differences, spread = torch.cat(differences), torch.cat(probabilities).std()
    # An INT8 network that lost the signal would differ from float32 by about the probabilities' spread.
    assert differences.mean() < 0.1 * spread, (differences.mean().item(), spread.item())
    # Each 8-bit quantiser rounds to half a step, 1/510 of its calibrated range; a dozen of them along the
    # network make a few percent of a logit's range, which the sigmoid (slope at most 1/4) shrinks further.
    assert differences.max().item() < 0.05, differences.max().item()
    # A mask pixel changes only where a probability near 0.5 crosses it: few of them, and the IoU with them.
    # Measured: 1.06% of the pixels on an AMD EPYC (VNNI kernels), under 1% on a Sapphire Rapids core (AMX).
    assert flipped / len(differences) < 0.02, flipped / len(differences)
    # This two-epoch model predicts a fifth of the virtual pixels, so those flips move its IoU: by 0.019 on the AMD
    # EPYC (0.176 against 0.194), by less than 0.01 on the Sapphire Rapids core.
    assert abs(counts.iou() - counts_float.iou()) < 0.03, (counts.iou(), counts_float.iou())


def test_the_calibrated_model_is_cached_by_network_and_calibration_data(network, synthetic_dataset, tmp_path_factory):
    _, settings, _ = network
    train = split(synthetic_dataset, settings, "train", tmp_path_factory)
    cache = tmp_path_factory.mktemp("int8_reuse")
    # Networks of one convolution calibrate in a fraction of MARVIS's time; the cache treats any network alike.
    onnx = onnx_bytes(torch.nn.Conv2d(settings.in_channels, 1, 3, padding=1), settings.in_channels)
    first = int8_model(onnx, SampleInputs(train, count=2), cache)
    written = first.stat()
    again = OpenVinoRuntime(onnx, precision="int8", calibration=SampleInputs(train, count=2), cache_dir=cache)
    assert again.model == str(first)
    assert (first.stat().st_ino, first.stat().st_mtime_ns) == (written.st_ino, written.st_mtime_ns)  # not rewritten
    other_data = int8_model(onnx, SampleInputs(train, count=3), cache)
    other_network = int8_model(onnx_bytes(torch.nn.Conv2d(settings.in_channels, 1, 1), settings.in_channels),
                               SampleInputs(train, count=2), cache)  # fmt: skip
    assert len({first.parent, other_data.parent, other_network.parent}) == 3
    assert sorted(path.name for path in cache.iterdir()) == sorted(
        path.parent.name for path in (first, other_data, other_network)
    )  # no temporary folder left behind
    assert all((path.parent / MODEL_FILE).with_suffix(".bin").is_file() for path in (first, other_data, other_network))


def test_int8_is_refused_without_calibration_or_on_the_test_split(network, synthetic_dataset, tmp_path_factory):
    model, settings, onnx = network
    with pytest.raises(MarvisError, match="never the test split"):
        SampleInputs(split(synthetic_dataset, settings, "test", tmp_path_factory))
    with pytest.raises(MarvisError, match="int8 needs calibration inputs"):
        OpenVinoRuntime(onnx, precision="int8", calibration=SampleInputs(split(synthetic_dataset, settings, "train",
                                                                           tmp_path_factory)))  # fmt: skip
    with pytest.raises(MarvisError, match="go with OpenVINO precision int8, not 'f32'"):
        OpenVinoRuntime(onnx, precision="f32", cache_dir=tmp_path_factory.getbasetemp())
    with pytest.raises(MarvisError, match="--precision int8 is OpenVINO's"):
        make_runtime("onnxruntime", model, settings.in_channels, precision="int8")


# Two OpenVINO runtimes, one INT8 (NNCF runs its own engine while calibrating) and one float32, the first made
# released first, then a signal with a Python handler: the process must take it.
RUNTIMES_THEN_A_SIGNAL = """
import os, signal, sys
import torch
from marvis.deploy.export import onnx_bytes
from marvis.deploy.runtimes import OpenVinoRuntime
model = onnx_bytes(torch.nn.Conv2d(2, 1, 3, padding=1), 2)
inputs = [torch.randn(1, 2, 16, 16, generator=torch.Generator().manual_seed(i)) for i in range(3)]
int8 = OpenVinoRuntime(model, precision="int8", calibration=inputs, cache_dir=sys.argv[1])
float32 = OpenVinoRuntime(model, precision="f32")
int8(inputs[0]), float32(inputs[0])
del int8
del float32
handled = []
signal.signal(signal.SIGUSR1, lambda *_: handled.append(True))
os.kill(os.getpid(), signal.SIGUSR1)
sys.exit(0 if handled else 3)
"""


def test_a_process_takes_signals_after_openvino_runtimes_are_released_in_the_order_they_were_made(tmp_path):
    """Each OpenVINO CPU plugin instance swaps in an alternate signal stack of its own and, released while another
    one is current, leaves that one to put back a stack already unmapped: the next handled signal (Ctrl-C, torch
    DataLoader's SIGCHLD) then killed the process with SIGSEGV. Run in a process of its own so that a regression
    fails this test alone."""
    done = subprocess.run(
        [sys.executable, "-c", RUNTIMES_THEN_A_SIGNAL, str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
