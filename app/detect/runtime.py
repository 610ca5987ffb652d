"""Which backend and arithmetic run the detector network, chosen from the device and what the CPU has.

``detector.backend`` and ``detector.precision`` default to ``auto``:

- CUDA: torch in float16;
- a CPU with bfloat16 instructions (AVX-512 BF16 or AMX): torch in bfloat16 with a float32 Detect head;
- any other CPU (AVX2, or AVX-512 without BF16): float32 on ONNX Runtime (a dependency; an environment without
  it falls back to torch in float32), whose graph optimisations and MLAS kernels beat eager torch at float32
  (docs/performance.md).

An explicit backend or precision is honoured (a combination that cannot run is a ConfigError). The chosen
:class:`Runtime` carries a one-line reason, which ``process`` prints.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.config import DetectorConfig
from app.errors import ConfigError

if TYPE_CHECKING:
    import torch

BACKENDS = ("auto", "torch", "onnx", "onnxruntime")
PRECISIONS = ("float32", "bfloat16", "float16")
BF16_FLAGS = frozenset({"avx512_bf16", "amx_bf16", "amx_tile"})
"""/proc/cpuinfo flags of bfloat16 instructions: where the kernel reports none, the CPU has none."""


@dataclass(frozen=True)
class Runtime:
    """backend: ``torch`` or ``onnx``; precision: the network's arithmetic (a name of :data:`PRECISIONS`);
    reason: why, in a few words."""

    backend: str
    precision: str
    reason: str

    @property
    def dtype(self) -> torch.dtype:
        """The torch dtype of ``precision`` (imports torch)."""
        import torch

        return getattr(torch, self.precision)

    def describe(self) -> str:
        """E.g. ``onnxruntime float32 (auto: no bfloat16 on this CPU (AVX512))``."""
        name = "onnxruntime" if self.backend == "onnx" else "torch"
        return f"{name} {self.precision} ({self.reason})"


def _cpu_flags() -> frozenset[str] | None:
    """The CPU's flags as the Linux kernel reports them, None where there is no /proc/cpuinfo."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    line = next((line for line in text.splitlines() if line.startswith(("flags", "Features"))), "")
    return frozenset(line.partition(":")[2].split())


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX-512 BF16 or AMX tiles), so it is faster, not emulated.

    Asks torch; where the kernel reports no bfloat16 flag at all, the answer is no without importing torch."""
    flags = _cpu_flags()
    if flags is not None and not flags & BF16_FLAGS:
        return False
    import torch

    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in probes)


def cpu_capability() -> str:
    """The vector instructions torch's kernels use here (``AVX2``, ``AVX512``, ``DEFAULT``): torch's own answer
    where torch is loaded; else the same from the kernel's flags (and ``ATEN_CPU_CAPABILITY``), not importing it."""
    torch = sys.modules.get("torch")
    if torch is not None:
        return torch.backends.cpu.get_cpu_capability()
    flags = _cpu_flags() or frozenset()
    if {"avx512f", "avx512bw", "avx512vl", "avx512dq"} <= flags:
        widest = "AVX512"
    elif {"avx2", "fma"} <= flags:
        widest = "AVX2"
    else:
        widest = "DEFAULT"
    order = ("DEFAULT", "AVX2", "AVX512")
    capped = os.environ.get("ATEN_CPU_CAPABILITY", "").upper()
    return capped if capped in order and order.index(capped) < order.index(widest) else widest


def onnxruntime_installed() -> bool:
    return importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None


def choose_runtime(config: DetectorConfig, device: Any, onnx_file: bool = False) -> Runtime:
    """The backend and arithmetic for ``config`` on ``device``; ``onnx_file``: the weights are an exported graph
    (always ONNX Runtime, float32); ``device``: a ``torch.device`` or anything with its ``type``. ConfigError for
    an unknown value or a combination that cannot run."""
    if config.backend not in BACKENDS:
        raise ConfigError(f"detector.backend: {config.backend!r} is not one of auto, torch, onnx")
    if config.precision != "auto" and config.precision not in PRECISIONS:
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
        return Runtime("onnx", "float32", "an exported graph" if onnx_file else "detector.backend")
    if config.precision != "auto":
        on_torch = config.backend == "torch" or config.precision != "float32" or device.type == "cuda"
        backend = "torch" if on_torch else _float32_backend()
        reason = "detector.precision" + (", detector.backend" if config.backend == "torch" else "")
        return Runtime(backend, config.precision, reason)
    if device.type == "cuda":
        return Runtime("torch", "float16", "auto: CUDA")
    if cpu_has_bf16():
        return Runtime("torch", "bfloat16", "auto: this CPU has bfloat16 instructions")
    capability = cpu_capability()
    if config.backend == "torch":
        return Runtime("torch", "float32", f"auto: no bfloat16 on this CPU ({capability}), detector.backend")
    backend = _float32_backend()
    missing = "" if backend == "onnx" else ", onnxruntime not installed"
    return Runtime(backend, "float32", f"auto: no bfloat16 on this CPU ({capability}){missing}")


def _float32_backend() -> str:
    """Float32 on a CPU: ONNX Runtime where it is installed, else torch."""
    return "onnx" if onnxruntime_installed() else "torch"
