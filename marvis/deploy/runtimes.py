"""Where the network runs: PyTorch, ONNX Runtime or OpenVINO, behind one call.

Every runtime maps the network input (B x C x H x W float32 on the CPU) to logits (B x 1 x H x W
float32 on the CPU), so prediction and the benchmark treat them alike. ONNX Runtime and OpenVINO
run the network exported by marvis/deploy/export.py, in memory; they run on the CPU only. OpenVINO
compiles one static-shape model per input size (a video keeps its size): on a Sapphire Rapids Xeon that
ran the 960x540 network in 39 ms instead of 48 ms with dynamic shapes. Its default precision is
the CPU plugin's: bfloat16 where the CPU has AMX or AVX512-BF16 units, float32 elsewhere; bfloat16
asked of a CPU without them is refused (it would be emulated: marvis/deploy/auto.py). Its
precision int8 runs the network quantised by NNCF (marvis/deploy/quantize.py), calibrated on given inputs
and cached on disk; the ops left unquantised run in the default precision.
"""

import importlib.util
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch._inductor.config as inductor_config
from torch import nn

from marvis.deploy.auto import cpu_features, refuse_emulated
from marvis.deploy.export import INPUT_NAME, onnx_bytes
from marvis.deploy.quantize import cached_int8_model, int8_model, openvino_core
from marvis.device import mixed_precision_dtype
from marvis.errors import MarvisError

CPU = torch.device("cpu")
RUNTIMES = ("torch", "onnxruntime", "openvino")
OPENVINO_PRECISIONS = ("default", "f32", "bf16", "int8")


def installed_runtimes() -> list[str]:
    """The runtimes whose package is importable here (torch always is)."""
    return [name for name in RUNTIMES if name == "torch" or importlib.util.find_spec(name) is not None]


def _require(name: str) -> None:
    if importlib.util.find_spec(name) is None:
        raise MarvisError(f"--runtime {name} needs the {name} package: pip install -e '.[marvis]'")


class TorchRuntime:
    """The PyTorch network: eager or torch.compile with inductor freezing, in float32 or under autocast.

    Freezing (BatchNorm folded into the convolutions, weights made constants) must be on while
    torch.compile compiles, i.e. around the first call; torch.compile(options={"freezing": True})
    did not apply it (docs/marvis.md, Speed). bfloat16 autocast runs on AMX units where the CPU has them.
    """

    def __init__(
        self, network: nn.Module, device: torch.device = CPU, compiled: bool = False,
        autocast_dtype: torch.dtype | None = None,
    ):  # fmt: skip
        self.device = device
        self.network = network.eval().to(device=device, memory_format=torch.channels_last)
        self.compiled = compiled
        self.autocast_dtype = autocast_dtype
        self._forward = torch.compile(self.network) if compiled else self.network
        self._first_call = True
        precision = "float32" if autocast_dtype is None else f"{str(autocast_dtype).removeprefix('torch.')} autocast"
        self.label = f"torch {'compiled' if compiled else 'eager'} {precision}"

    @torch.inference_mode()
    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        x = x.to(self.device).contiguous(memory_format=torch.channels_last)
        precision = torch.autocast(self.device.type, dtype=self.autocast_dtype, enabled=self.autocast_dtype is not None)
        with precision, inductor_config.patch(freezing=self.compiled and self._first_call):
            logits = self._forward(x)
        self._first_call = False
        return logits.float().cpu()


class OnnxRuntime:
    """ONNX Runtime's CPU execution provider with every graph optimisation, on `threads` threads."""

    def __init__(self, model: bytes, threads: int = 1):
        _require("onnxruntime")
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.session = onnxruntime.InferenceSession(model, options, providers=["CPUExecutionProvider"])
        self.label = "onnxruntime float32"

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        array = np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
        return torch.from_numpy(self.session.run(None, {INPUT_NAME: array})[0])


class OpenVinoRuntime:
    """OpenVINO's CPU plugin, latency mode, on `threads` threads; one compiled model per input shape.

    Precision int8 needs `cache_dir`, where the quantised model is kept (quantize.int8_model), and `calibration`,
    network inputs of a train or val split (quantize.SampleInputs), unless a model calibrated so for this network
    is in the cache (quantize.cached_int8_model).
    """

    def __init__(
        self, model: bytes, threads: int = 1, precision: str = "default",
        calibration: Sequence[torch.Tensor] | None = None, cache_dir: str | Path | None = None,
    ):  # fmt: skip
        _require("openvino")
        if precision not in OPENVINO_PRECISIONS:
            raise MarvisError(f"OpenVINO precision {precision!r}: allowed are {', '.join(OPENVINO_PRECISIONS)}")
        cached = None
        if precision == "int8" and cache_dir is not None and calibration is None:
            cached = cached_int8_model(model, cache_dir)
        if precision == "int8" and (cache_dir is None or calibration is None and cached is None):
            raise MarvisError(
                "OpenVINO precision int8 needs calibration inputs (train or val) and a cache directory "
                "(or a model calibrated so for this network in it)"
            )
        if precision != "int8" and (calibration is not None or cache_dir is not None):
            raise MarvisError(
                f"calibration inputs and a cache directory go with OpenVINO precision int8, not {precision!r}"
            )
        self.core = openvino_core()  # one per process: see openvino_core
        if precision == "int8":
            model = str(cached[0] if cached else int8_model(model, calibration, cache_dir))
        self.model = model
        self.config = {"INFERENCE_NUM_THREADS": threads, "NUM_STREAMS": 1, "PERFORMANCE_HINT": "LATENCY"}
        if precision not in ("default", "int8"):
            self.config["INFERENCE_PRECISION_HINT"] = precision
        self.requests = {}
        chosen = precision
        if precision == "default":
            chosen = self.core.get_property("CPU", "INFERENCE_PRECISION_HINT").get_type_name()
        self.precision = {"bf16": "bfloat16", "f32": "float32", "f16": "float16"}.get(chosen, chosen)
        self.label = f"openvino {self.precision}"

    def _request(self, shape: tuple[int, ...]):
        if shape not in self.requests:
            model = self.core.read_model(self.model)
            model.reshape(list(shape))
            self.requests[shape] = self.core.compile_model(model, "CPU", self.config).create_infer_request()
        return self.requests[shape]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        array = np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
        request = self._request(array.shape)
        request.infer({0: array})
        return torch.from_numpy(request.get_output_tensor(0).data.copy())


def make_runtime(
    name: str, network: nn.Module, in_channels: int, device: torch.device = CPU, threads: int = 1,
    precision: str = "default", calibration: Sequence[torch.Tensor] | None = None, cache_dir: str | Path | None = None,
):  # fmt: skip
    """The runtime `name` for a float32 network; ONNX Runtime and OpenVINO get it exported in memory.

    `precision` is OpenVINO's (OPENVINO_PRECISIONS); int8 takes `calibration` and `cache_dir` (OpenVinoRuntime).
    """
    if name not in RUNTIMES:
        raise MarvisError(f"--runtime {name!r}: allowed are {', '.join(RUNTIMES)}")
    if name != "openvino" and precision != "default":
        raise MarvisError(f"--precision {precision} is OpenVINO's: use it with --runtime openvino, not {name}")
    if name == "torch":
        return TorchRuntime(network, device, autocast_dtype=mixed_precision_dtype(device))  # float32 on the CPU
    if device.type != "cpu":
        raise MarvisError(f"--runtime {name} runs on the CPU only; use --device cpu (or --runtime torch on CUDA)")
    _require(name)
    refuse_emulated(cpu_features(), name, precision)
    model = onnx_bytes(network, in_channels)
    if name == "onnxruntime":
        return OnnxRuntime(model, threads)
    return OpenVinoRuntime(model, threads, precision, calibration, cache_dir)
