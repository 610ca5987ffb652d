"""The benchmarks' AVX2 position: ``avx2_cpuid.so`` (built from tests/benchmarks/avx2_cpuid.c) hides AVX-512 from
cpuid, in the process, its threads and the programs it starts, so that ONNX Runtime's kernels are capped like
oneDNN's."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "benchmarks"))

import bench_env  # noqa: E402

PROBE = """
import subprocess, sys, threading
seen = {}
def probe():
    import numpy
    features = numpy._core._multiarray_umath.__cpu_features__
    seen["thread"] = (features["AVX512F"], features["AVX2"])
worker = threading.Thread(target=probe)
worker.start()
worker.join()
code = "import numpy; print(numpy._core._multiarray_umath.__cpu_features__['AVX512F'])"
child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
print(seen["thread"][0], seen["thread"][1], child.stdout.strip())
"""


def _probe(env: dict) -> list[str]:
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_avx2_cpuid_hides_avx512_from_threads_and_children(tmp_path, monkeypatch):
    if "avx512f" not in bench_env._cpuinfo()[1]:
        pytest.skip("this CPU has no AVX-512 to hide")
    library = bench_env.avx2_cpuid_library(tmp_path)
    if library is None:
        pytest.skip("needs gcc and a CPU and kernel with CPUID faulting (cpuid_fault in /proc/cpuinfo)")
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    assert _probe(dict(os.environ)) == ["True", "True", "True"]
    monkeypatch.setattr(bench_env, "avx2_cpuid_library", lambda: library)
    env = {**os.environ, **bench_env.avx2_environment()}
    assert env["ONEDNN_MAX_CPU_ISA"] == "AVX2" and env["LD_PRELOAD"] == str(library)
    assert _probe(env) == ["False", "True", "False"]  # AVX2 stays: only AVX-512 is hidden
