"""Which backend and arithmetic run the detector network, chosen from the device and what the CPU has.

``detector.backend`` and ``detector.precision`` default to ``auto``:

- CUDA: torch in float16;
- a CPU with bfloat16 instructions (AVX-512 BF16 or AMX): torch in bfloat16 with a float32 Detect head;
- any other CPU (AVX2, or AVX-512 without BF16): float32 on ONNX Runtime (a dependency; an environment without
  it falls back to torch in float32), whose graph optimisations and MLAS kernels beat eager torch at float32
  (README, issue 17 tables).

An explicit backend or precision is honoured (a combination that cannot run is a ConfigError). The chosen
:class:`Runtime` carries a one-line reason, which ``process`` prints.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import torch

from app.config import DetectorConfig
from app.errors import ConfigError

BACKENDS = ("auto", "torch", "onnx", "onnxruntime")
DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16, "float16": torch.float16}


@dataclass(frozen=True)
class Runtime:
    """backend: ``torch`` or ``onnx``; dtype: the network's arithmetic; reason: why, in a few words."""

    backend: str
    dtype: torch.dtype
    reason: str

    def describe(self) -> str:
        """E.g. ``onnxruntime float32 (auto: no bfloat16 on this CPU (AVX512))``."""
        name = "onnxruntime" if self.backend == "onnx" else "torch"
        return f"{name} {str(self.dtype).removeprefix('torch.')} ({self.reason})"


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX-512 BF16 or AMX tiles), so it is faster, not emulated."""
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in probes)


def onnxruntime_installed() -> bool:
    return importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None


def choose_runtime(config: DetectorConfig, device: torch.device, onnx_file: bool = False) -> Runtime:
    """The backend and arithmetic for ``config`` on ``device``; ``onnx_file``: the weights are an exported graph
    (always ONNX Runtime, float32). ConfigError for an unknown value or a combination that cannot run."""
    if config.backend not in BACKENDS:
        raise ConfigError(f"detector.backend: {config.backend!r} is not one of auto, torch, onnx")
    if config.precision != "auto" and config.precision not in DTYPES:
        raise ConfigError(f"detector.precision: {config.precision!r} is not one of auto, float32, bfloat16, float16")
    if config.precision == "float16" and device.type != "cuda":
        raise ConfigError(f"detector.precision: float16 needs a CUDA device, detector.device is {config.device!r}")
    wants_onnx = onnx_file or config.backend in ("onnx", "onnxruntime")
    if wants_onnx and config.precision not in ("auto", "float32"):
        raise ConfigError(f"detector.precision: {config.precision} runs on the torch backend only; ONNX Runtime "
                          "runs float32 (set detector.backend = \"torch\" or precision = \"float32\")")  # fmt: skip
    if wants_onnx and not onnxruntime_installed():
        raise ConfigError("detector.backend: ONNX Runtime is not installed (pip install onnx onnxruntime)")
    if wants_onnx:
        return Runtime("onnx", torch.float32, "an exported graph" if onnx_file else "detector.backend")
    if config.precision != "auto":
        on_torch = config.backend == "torch" or config.precision != "float32" or device.type == "cuda"
        backend = "torch" if on_torch else _float32_backend()
        reason = "detector.precision" + (", detector.backend" if config.backend == "torch" else "")
        return Runtime(backend, DTYPES[config.precision], reason)
    if device.type == "cuda":
        return Runtime("torch", torch.float16, "auto: CUDA")
    if cpu_has_bf16():
        return Runtime("torch", torch.bfloat16, "auto: this CPU has bfloat16 instructions")
    capability = torch.backends.cpu.get_cpu_capability()
    if config.backend == "torch":
        return Runtime("torch", torch.float32, f"auto: no bfloat16 on this CPU ({capability}), detector.backend")
    backend = _float32_backend()
    missing = "" if backend == "onnx" else ", onnxruntime not installed"
    return Runtime(backend, torch.float32, f"auto: no bfloat16 on this CPU ({capability}){missing}")


def _float32_backend() -> str:
    """Float32 on a CPU: ONNX Runtime where it is installed, else torch."""
    return "onnx" if onnxruntime_installed() else "torch"
