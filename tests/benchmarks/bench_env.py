"""The benchmarks' own virtualenv: the reference side (YOLOv5, BoxMOT) and traffic-job on one torch.

The reference packages need torchvision, which does not import beside the project's torch 2.13, so the
benchmarks that compare against them build ``$TRAFFIC_JOB_BENCH_VENV`` (default /tmp/traffic-job-bench-venv) once
with torch 2.14.1 + torchvision 0.29.1 (pip takes both from this machine's disk), the ``yolov5`` and ``boxmot``
packages, and traffic-job itself (editable, with its dependencies), then re-run themselves there with
:func:`reexec_inside`.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared" / "data"
DEFAULT_VENV = Path(os.environ.get("TRAFFIC_JOB_BENCH_VENV", "/tmp/traffic-job-bench-venv"))
TORCH_PIN = ["torch==2.14.1", "torchvision==0.29.1"]
# setuptools < 81 still has pkg_resources, which the yolov5 package imports
REFERENCE_REQUIREMENTS = [*TORCH_PIN, "yolov5==7.0.14", "setuptools<81"]
# boxmot wants a huggingface-hub newer than yolov5 declares (yolov5 imports and runs with it): a second pip call.
# onnxruntime: the release the project's own install resolves to (uv takes the newest; 1.32.0 since this pin was
# set), so our rows run what a user runs; boxmot's pin of 1.24.3 for its ONNX ReID is relaxed where that loads
# (pipeline_speed.Reference): 1.24.3 ran our float32 detector 5-10 % slower on an AVX2 EPYC
TRACKER_REQUIREMENTS = ["boxmot==25.0.0", "onnxruntime==1.32.0"]
OUR_EXTRAS = ".[onnx]"
MIN_FREE_GB = 8.0
INNER_FLAG = "--inside-bench-venv"


def ensure_venv(venv: Path = DEFAULT_VENV) -> Path:
    """The benchmark virtualenv, built on first use (a few minutes, about 6 GB); returns its python."""
    python = venv / "bin" / "python"
    stamp = venv / ".traffic-job-bench-ready"
    wanted = " ".join([*REFERENCE_REQUIREMENTS, *TRACKER_REQUIREMENTS, OUR_EXTRAS])
    if stamp.is_file() and stamp.read_text() == wanted and python.is_file():
        return python
    free_gb = shutil.disk_usage(venv.parent if venv.parent.exists() else "/").free / 1e9
    if free_gb < MIN_FREE_GB:
        sys.exit(f"{venv.parent}: {free_gb:.1f} GB free, the reference environment needs about {MIN_FREE_GB:.0f} GB")
    print(f"building {venv} ({free_gb:.0f} GB free): {wanted}", flush=True)
    base = getattr(sys, "_base_executable", sys.executable)
    if not python.is_file():
        subprocess.run([base, "-m", "venv", str(venv)], check=True)
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as pins:
        pins.write("\n".join(TORCH_PIN) + "\n")  # traffic-job's own range must not move torch off 2.14.1
    pip = [str(python), "-m", "pip", "install", "-qq", "-c", pins.name]
    try:
        subprocess.run([*pip, *REFERENCE_REQUIREMENTS], check=True)
        subprocess.run([*pip, *TRACKER_REQUIREMENTS], check=True)
        subprocess.run([*pip, "-e", f"{ROOT}{OUR_EXTRAS[1:]}"], check=True, cwd=ROOT)
    finally:
        os.unlink(pins.name)
    stamp.write_text(wanted)
    return python


AVX2_CAP = {"ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_ENABLE_INSTRUCTIONS": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}
"""Caps oneDNN (convolutions), MKL (matmuls) and ATen's own vector kernels to AVX2: a CPU without AVX-512 or
bfloat16. ONNX Runtime's MLAS kernels pick their instruction set from cpuid and have no such switch: for them
:func:`avx2_environment` adds ``avx2_cpuid.so``, which hides AVX-512 from cpuid itself."""
CPUID_SOURCE = Path(__file__).with_name("avx2_cpuid.c")
FLAGS_OF_INTEREST = ("avx2", "fma", "avx512f", "avx512bw", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_tile")


def _cpuinfo() -> tuple[str, set[str]]:
    """The CPU's model name and its flags, from /proc/cpuinfo (what the CPU has, whatever cpuid is made to say)."""
    model, flags = "", set()
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name") and not model:
            model = line.split(":", 1)[1].strip()
        elif line.startswith("flags") and not flags:
            flags = set(line.split(":", 1)[1].split())
    return model, flags


def avx2_cpuid_library(directory: Path | None = None) -> Path | None:
    """``avx2_cpuid.so`` (built from avx2_cpuid.c with gcc on first use, in ``directory``, default this Python's
    prefix) where the CPU and kernel offer CPUID faulting; None where they do not, or there is no gcc."""
    if "cpuid_fault" not in _cpuinfo()[1] or shutil.which("gcc") is None:
        return None
    library = Path(directory or sys.prefix) / "avx2_cpuid.so"
    if not library.is_file() or library.stat().st_mtime < CPUID_SOURCE.stat().st_mtime:
        subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(library), str(CPUID_SOURCE)], check=True)
    return library


def avx2_environment() -> dict[str, str]:
    """The environment of an AVX2-only CPU: :data:`AVX2_CAP`, and ``LD_PRELOAD`` of :func:`avx2_cpuid_library`
    where it can be had, so that ONNX Runtime (and numpy, and anything else that reads cpuid) is capped too."""
    library = avx2_cpuid_library()
    if library is None:
        return dict(AVX2_CAP)
    return {**AVX2_CAP, "LD_PRELOAD": " ".join(filter(None, [str(library), os.environ.get("LD_PRELOAD")]))}


def _cpuid_reports_avx512() -> bool:
    import numpy

    return bool(numpy._core._multiarray_umath.__cpu_features__["AVX512F"])


def cpu_facts() -> dict:
    """This CPU and what runs on it: model (lscpu), its vector flags, torch's kernel capability, the ISA caps set
    in the environment, whether cpuid hides AVX-512 (avx2_cpuid.so), and the load average (other processes skew
    every timing on a 2-core machine)."""
    import torch

    model, flags = _cpuinfo()
    return {
        "cpu": model, "cores": os.cpu_count(), "flags": [f for f in FLAGS_OF_INTEREST if f in flags],
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "isa_caps": {k: os.environ[k] for k in AVX2_CAP if k in os.environ},
        "cpuid_hides_avx512": "avx512f" in flags and not _cpuid_reports_avx512(),
        "loadavg": Path("/proc/loadavg").read_text().split()[:3],
    }  # fmt: skip


def mlas_uncapped(facts: dict) -> bool:
    """True where the ISA is capped but ONNX Runtime's MLAS kernels still see AVX-512 (no avx2_cpuid.so)."""
    return bool(facts["isa_caps"]) and "avx512f" in facts["flags"] and not facts.get("cpuid_hides_avx512")


def cpu_banner(facts: dict | None = None) -> str:
    facts = facts or cpu_facts()
    caps = " ".join(f"{k}={v}" for k, v in facts["isa_caps"].items()) or "none"
    cpuid = "; cpuid hides AVX-512 (avx2_cpuid.so)" if facts.get("cpuid_hides_avx512") else ""
    return (
        f"CPU: {facts['cpu']} ({facts['cores']} cores), flags {' '.join(facts['flags'])}; torch kernels "
        f"{facts['torch_cpu_capability']}; ISA caps: {caps}{cpuid}; load average {' '.join(facts['loadavg'])}"
    )


def reexec_inside(script: str, venv: Path = DEFAULT_VENV) -> None:
    """Re-run ``script`` with the current arguments in the benchmark venv, unless this already is that run."""
    if INNER_FLAG in sys.argv:
        sys.argv.remove(INNER_FLAG)
        return
    python = ensure_venv(venv)
    os.execv(str(python), [str(python), script, INNER_FLAG, *sys.argv[1:]])
