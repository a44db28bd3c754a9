"""`--runtime auto`: the fastest runtime and precision that this CPU runs natively, from what the CPU reports.

The order is measured on the whole 960x540 pipeline, one thread, by bench/marvis_speed.py (docs/benchmarks.md,
MARVIS inference), and not probed again on every run: on CPUs with AMX, OpenVINO in bfloat16 (a 2-core Sapphire
Rapids Xeon, 2026-12-15: 10.12 FPS, its INT8 network 0.91x as fast); elsewhere OpenVINO INT8 (a 2-core AMD EPYC
with AVX512-BF16, 2026-12-21: 11.19 FPS against bfloat16's 9.57 and float32's 6.20; a 2-core Intel Xeon without
it, 2026-12-22: 8.99 against OpenVINO float32's 5.65, ONNX Runtime's 5.20 and eager torch's 3.82); then OpenVINO
in its own precision, ONNX Runtime, eager torch.
bfloat16 is chosen only where the CPU has bfloat16 units (AMX or AVX512-BF16): elsewhere it is emulated, which
took 2.5x float32's time in OpenVINO (OPENVINO_EMULATED_BF16) and 2.6x in torch.compile. INT8 needs NNCF and
calibration on real frames (marvis/deploy/predict.py, int8_calibration).
"""

import importlib.util
from collections.abc import Collection
from dataclasses import dataclass

import torch

from marvis.deploy.quantize import openvino_core
from marvis.errors import MarvisError

#: What emulated bfloat16 cost: bench/marvis_speed.py, 960x540 (2-core Intel Xeon without AVX512-BF16, 2026-12-22).
OPENVINO_EMULATED_BF16 = "OpenVINO's bfloat16 network took 2.5x float32's time (327 against 133 ms)"


@dataclass(frozen=True)
class CpuFeatures:
    """What the CPU reports that decides the runtime: its matrix and dot-product units and OpenVINO's view of it."""

    name: str
    amx: bool  # AMX tiles: bfloat16 and INT8 matrix units
    avx512_bf16: bool
    vnni: bool  # AVX512-VNNI INT8 dot products
    openvino: tuple[str, ...] = ()  # OpenVINO's OPTIMIZATION_CAPABILITIES of the CPU; () without OpenVINO

    @property
    def native_bfloat16(self) -> bool:
        return self.amx or self.avx512_bf16 or "BF16" in self.openvino

    def units(self) -> str:
        """The units that decide, in a few words, e.g. 'avx512_vnni, no avx512_bf16, no AMX'."""
        flags = {"AMX": self.amx, "avx512_bf16": self.avx512_bf16, "avx512_vnni": self.vnni}
        return ", ".join(name if present else f"no {name}" for name, present in reversed(flags.items()))


def cpu_features() -> CpuFeatures:
    """This CPU's features, as torch's cpuinfo and (where installed) OpenVINO's CPU plugin report them."""
    name, capabilities = "the CPU", ()
    if importlib.util.find_spec("openvino") is not None:
        core = openvino_core()
        name = core.get_property("CPU", "FULL_DEVICE_NAME")
        capabilities = tuple(core.get_property("CPU", "OPTIMIZATION_CAPABILITIES"))
    return CpuFeatures(
        name, torch.cpu._is_amx_tile_supported(), torch.cpu._is_avx512_bf16_supported(),
        torch.cpu._is_vnni_supported(), capabilities,
    )  # fmt: skip


@dataclass(frozen=True)
class RuntimeChoice:
    """A runtime and precision as make_runtime takes them, and why they were chosen."""

    runtime: str
    precision: str  # OpenVINO's ("default", "f32", "bf16", "int8"); "default" for the others
    reason: str

    def line(self) -> str:
        precision = {"default": "in its default precision", "f32": "float32", "bf16": "bfloat16", "int8": "int8"}
        label = {"openvino": f"openvino {precision[self.precision]}", "onnxruntime": "onnxruntime float32"}
        return f"runtime auto: {label.get(self.runtime, self.runtime)} ({self.reason})"


def choose_runtime(
    features: CpuFeatures, installed: Collection[str], int8_calibration: str | None, device: str = "cpu",
    int8_missing: str = "no calibration inputs",
) -> RuntimeChoice:  # fmt: skip
    """The fastest installed runtime this CPU runs natively, in the measured order (module docstring).

    `installed` holds the importable packages among torch, onnxruntime, openvino and nncf; `int8_calibration`
    says what calibrates INT8, None where nothing does (and `int8_missing` why).
    """
    if device != "cpu":
        return RuntimeChoice("torch", "default", "on CUDA the network runs in PyTorch; the others run on the CPU only")
    if "openvino" in installed:
        if features.amx:
            return RuntimeChoice(
                "openvino", "bf16", f"{features.units()}: bfloat16 ran fastest on AMX, INT8 0.91x its speed"
            )
        if "nncf" in installed and int8_calibration is not None:
            return RuntimeChoice(
                "openvino", "int8",
                f"{features.units()}: without AMX INT8 ran fastest; calibrated on {int8_calibration}",
            )  # fmt: skip
        without = "nncf is not installed" if "nncf" not in installed else int8_missing
        default = "bfloat16" if features.native_bfloat16 else "float32"
        return RuntimeChoice(
            "openvino", "default", f"{features.units()}: OpenVINO's own precision, {default}; no INT8: {without}"
        )
    if "onnxruntime" in installed:
        return RuntimeChoice("onnxruntime", "default", "OpenVINO is not installed; ONNX Runtime ran 1.3x eager torch")
    return RuntimeChoice("torch", "default", "neither OpenVINO nor ONNX Runtime is installed")


def refuse_emulated(features: CpuFeatures, runtime: str, precision: str) -> None:
    """A MarvisError for OpenVINO bfloat16 on a CPU without bfloat16 units, which would emulate it."""
    if runtime == "openvino" and precision == "bf16" and not features.native_bfloat16:
        raise MarvisError(
            f"--precision bf16: {features.name} has {features.units()}, so bfloat16 would be emulated: "
            f"{OPENVINO_EMULATED_BF16} on a 2-core Intel Xeon without AVX512-BF16 (2026-12-22); "
            f"use --precision f32 or int8, or --runtime auto"
        )


def installed_packages() -> set[str]:
    """torch and whichever of onnxruntime, openvino and nncf are importable: what choose_runtime picks from."""
    return {"torch"} | {name for name in ("onnxruntime", "openvino", "nncf") if importlib.util.find_spec(name)}
