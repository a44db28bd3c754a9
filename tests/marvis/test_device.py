"""--device cpu|cuda|auto: auto says which device it picked, cuda without CUDA is a one-line error,
the CPU path stays float32, and (where CUDA exists) CUDA's mixed precision scores like the CPU."""

import json

import pytest
import torch

from marvis.cli import main
from marvis.device import autocast, grad_scaler, mixed_precision_dtype
from marvis.errors import MarvisError
from marvis.nn.model import Marvis, MarvisConfig
from marvis.training.evaluate import evaluate
from marvis.training.train import TrainConfig
from tests.marvis.test_cli import one_line_error

no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="checks the behaviour of a machine without CUDA")
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


@no_cuda
def test_auto_picks_the_cpu_says_so_and_scores_exactly_like_cpu(trained_run, synthetic_dataset, tmp_path, capsys):
    _, result = trained_run
    reports = {}
    for kind in ("auto", "cpu"):
        out = tmp_path / f"{kind}.json"
        argv = ["eval", "--checkpoint", str(result.last_checkpoint), "--data", str(synthetic_dataset)]
        argv += ["--workers", "0", "--cache-dir", str(tmp_path / "cache"), "--device", kind, "--json", str(out)]
        assert main(argv) == 0
        reports[kind] = json.loads(out.read_text())
        stderr = capsys.readouterr().err
        if kind == "auto":
            assert "--device auto: no CUDA device visible to torch, using the CPU" in stderr
        else:
            assert "using" not in stderr
    assert reports["auto"] == reports["cpu"]


@no_cuda
@pytest.mark.parametrize("command", ["train", "eval", "predict", "bench"])
def test_cuda_without_a_cuda_device_is_a_one_line_error(command, trained_run, synthetic_dataset, tmp_path, capsys):
    _, result = trained_run
    argv = {
        "train": ["train", "--data", str(synthetic_dataset), "--out", str(tmp_path / "run")],
        "eval": ["eval", "--checkpoint", str(result.last_checkpoint), "--data", str(synthetic_dataset)],
        "predict": ["predict", "--checkpoint", str(result.last_checkpoint), "--input", str(tmp_path), "--out",
                    str(tmp_path / "p")],
        "bench": ["bench", "--checkpoint", str(result.last_checkpoint)],
    }[command]  # fmt: skip
    message = one_line_error(capsys, [*argv, "--device", "cuda"])
    assert "--device cuda: no CUDA device is visible to torch" in message
    assert not (tmp_path / "run").exists() and not (tmp_path / "p").exists()


def test_an_unknown_device_is_refused_and_auto_is_accepted(synthetic_dataset):
    with pytest.raises(MarvisError, match="allowed are cpu, cuda, auto"):
        TrainConfig(data=(str(synthetic_dataset),), device="tpu")
    assert TrainConfig(data=(str(synthetic_dataset),), device="auto").device == "auto"


def test_the_cpu_path_runs_float32_without_a_scaler():
    """No mixed precision on the CPU: CPU results are the float32 results they always were."""
    cpu = torch.device("cpu")
    assert mixed_precision_dtype(cpu) is None and not grad_scaler(cpu).is_enabled()
    torch.manual_seed(0)
    network = Marvis(MarvisConfig(in_channels=2)).eval()
    x = torch.rand(1, 2, 36, 64)
    with torch.no_grad():
        plain = network(x)
        with autocast(cpu):
            under_context = network(x)
    assert under_context.dtype == torch.float32
    assert torch.equal(plain, under_context)


@needs_cuda
def test_cuda_mixed_precision_scores_like_the_cpu(trained_run, synthetic_dataset, tmp_path):
    _, result = trained_run
    reports = {
        kind: evaluate(result.last_checkpoint, [str(synthetic_dataset)], "test", str(tmp_path / "c"), workers=0,
                       device=kind)
        for kind in ("cpu", "cuda")
    }  # fmt: skip
    for metric in ("iou", "f1", "precision", "recall"):
        assert reports["cuda"]["overall"][metric] == pytest.approx(reports["cpu"]["overall"][metric], abs=0.01)


def test_bench_batches_frame_pairs_and_refuses_too_few_frames(trained_run, capsys):
    _, result = trained_run
    argv = ["bench", "--checkpoint", str(result.last_checkpoint), "--resolution", "96x54", "--no-compile"]
    # Batching is the torch runtime's; every runtime at once is deploy/test_bench.py's.
    assert main([*argv, "--runtime", "torch", "--frames", "5", "--batch", "2"]) == 0
    output = capsys.readouterr().out
    assert "batch 2" in output and "over 4 pairs" in output
    assert float(output.split("FPS")[0].split("=")[-1]) > 0
    assert "--frames >= batch + 1" in one_line_error(capsys, [*argv, "--frames", "2", "--batch", "2"])
