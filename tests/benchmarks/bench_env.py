"""The benchmarks' own virtualenv: the reference side (YOLOv5, BoxMOT) and traffic-job on one torch.

The reference packages need torchvision, which does not import beside the project's torch 2.13, so the
benchmarks that compare against them build ``$TRAFFIC_JOB_BENCH_VENV`` (default /tmp/traffic-job-bench-venv) once with torch 2.14.1 +
torchvision 0.29.1 (pip takes both from this machine's disk), the ``yolov5`` and ``boxmot`` packages, and
traffic-job itself (editable, with its dependencies), then re-run themselves there with :func:`reexec_inside`.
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
# boxmot wants a huggingface-hub newer than yolov5 declares (yolov5 imports and runs with it): a second pip call;
# and it pip-installs exactly this onnxruntime the first time its ONNX ReID backend loads unless it is there
TRACKER_REQUIREMENTS = ["boxmot==25.0.0", "onnxruntime==1.24.3"]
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


def reexec_inside(script: str, venv: Path = DEFAULT_VENV) -> None:
    """Re-run ``script`` with the current arguments in the benchmark venv, unless this already is that run."""
    if INNER_FLAG in sys.argv:
        sys.argv.remove(INNER_FLAG)
        return
    python = ensure_venv(venv)
    os.execv(str(python), [str(python), script, INNER_FLAG, *sys.argv[1:]])
