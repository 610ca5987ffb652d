"""Detector forward latency: ours (torch, ONNX Runtime) against the reference YOLOv5 on this CPU (SPEC section 8).

    python tests/benchmarks/detector_speed.py            # full run (a few minutes on 2 cores)
    python tests/benchmarks/detector_speed.py --quick    # fewer repeats, batch 1 only
    python tests/benchmarks/detector_speed.py --threads 1 --clock cpu   # compute cost, robust to other load

The reference is the ``yolov5`` PyPI package, which needs torchvision; torchvision does not import beside the
project's torch, so the script re-runs itself in the benchmarks' own virtual environment (``bench_env.py``,
``$TRAFFIC_JOB_BENCH_VENV``, default ``/tmp/traffic-job-bench-venv``), so both sides run on one torch in one process.

Models: ``n`` uses the official yolov5n.pt from ../shared (imported by us, the same tensors loaded into the
reference model); ``s`` and ``s-aifi`` use random weights, against the reference yolov5s built from yolov5s.yaml
(the reference has no AIFI). Both sides fused and in eval mode, timed under ``torch.inference_mode`` on the same
input, without letterbox or NMS: the reference's forward, whose Detect head decodes every row, against ours as
the job runs it, the network to the head's raw maps and then the decoding of the rows above confidence 0.25
(:func:`app.detect.decode.candidate_rows`), on a real frame (saoyan frame 300, as the reference letterboxed it),
so that there are as many such rows as in the job (the random-weight models give whatever they give). Each
round times every contender once, back to back, so load from other processes on a shared machine hits all of
them alike; the table gives the median time over rounds and the speedup as the median over rounds of
(reference time / our time) in the same round.
Where the CPU has bfloat16 instructions (AVX-512 BF16 or AMX), a third contender is our torch backend with a
bfloat16 network and a float32 Detect head (``detector.precision``, the job's default there). Each timed call
starts after a 50 ms pause, so ONNX Runtime's spinning threads from the call before do not slow the next one.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path

from bench_env import cpu_banner, cpu_facts, reexec_inside

ROOT = Path(__file__).resolve().parents[2]
SHARED_WEIGHTS = ROOT.parent / "shared" / "data" / "weights" / "yolov5n-coco"
INPUTS = [(640, 640), (384, 640)]  # (height, width)


# --------------------------------------------------------------------------- inside the venv


def matmul_gflops(torch, n: int = 2048, repeats: int = 5) -> float:
    a, b = torch.rand(n, n), torch.rand(n, n)
    torch.mm(a, b)
    best = min(_timed(lambda: torch.mm(a, b)) for _ in range(repeats))
    return 2 * n**3 / best / 1e9


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
_clock = time.perf_counter


def _timed(fn) -> float:
    start = _clock()
    fn()
    return _clock() - start


def gflops(torch, model, x) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        model(x)
    return counter.get_total_flops() / 1e9


def reference_model(torch, size: str, our_state: dict | None):
    """The reference YOLOv5 (pip package) from the shared yaml, with our imported tensors for ``n``."""
    import contextlib
    import io
    import logging

    from yolov5.models.yolo import Model

    logging.getLogger("yolov5").setLevel(logging.WARNING)  # its model summary tables (set up by its import)

    cfg = SHARED_WEIGHTS / f"yolov5{size}.yaml"
    with contextlib.redirect_stdout(io.StringIO()):
        model = Model(str(cfg), ch=3, nc=80)
    if our_state is not None:
        theirs = model.state_dict()
        mapped = {}
        for key, value in our_state.items():
            ref_key = "model." + key[len("layers.") :]
            if ref_key.endswith(".anchors"):  # the reference keeps anchors in grid units of each level's stride
                value = value / model.stride.view(-1, 1, 1)
            mapped[ref_key] = value
        missing = set(theirs) - set(mapped)
        if missing:
            raise SystemExit(f"reference model has tensors we lack: {sorted(missing)[:5]}")
        model.load_state_dict(mapped)
    model.eval()
    with contextlib.redirect_stdout(io.StringIO()):
        model = model.fuse()
    return model.eval()


def our_models(torch, size: str):
    """(name, our unfused checkpoint state or None, fused torch model) for a benchmark row."""
    from app.detect.checkpoint import build_model_from_checkpoint
    from app.detect.model import build_model
    from app.detect.weights_file import read_weights

    if size == "n":
        weights = SHARED_WEIGHTS / "yolov5n.pt"
        checkpoint = read_weights(weights)
        model = build_model_from_checkpoint(checkpoint, weights)
        return {k: v.clone() for k, v in checkpoint.state_dict.items()}, model
    torch.manual_seed(0)
    return None, build_model(f"yolov5{size}", 80).eval()


def run_benchmark(args) -> dict:
    import numpy as np
    import torch

    global _clock
    _clock = CLOCKS[args.clock]
    torch.set_num_threads(args.threads)
    from app.detect.backends import TorchBackend
    from app.detect.decode import candidate_rows
    from app.detect.onnx_backend import OnnxBackend
    from app.detect.runtime import cpu_has_bf16

    bf16 = cpu_has_bf16() and "ONEDNN_MAX_CPU_ISA" not in os.environ  # capped: no bfloat16 contender
    from app.detect.onnx_export import export_model_onnx

    batches = [1] if args.quick else [1, 8]
    rounds = args.rounds or (3 if args.quick else 7)
    results = {
        "torch": torch.__version__, "threads": args.threads, "clock": args.clock, "cpu": _cpu_name(), "rounds": rounds,
        "matmul_gflops": matmul_gflops(torch), "rows": [], "cpu_facts": cpu_facts(),
    }  # fmt: skip
    print(cpu_banner(results["cpu_facts"]), flush=True)
    print(
        f"torch {torch.__version__}, {args.threads} threads, {args.clock} clock, {results['cpu']}: "
        f"float32 matmul {results['matmul_gflops']:.0f} GFLOP/s",
        flush=True,
    )
    for size in args.models:
        state, ours = our_models(torch, size)
        ref_size = size.replace("-aifi", "")
        reference = reference_model(torch, ref_size, state if size == "n" else None)
        plain = copy.deepcopy(ours).fuse()  # BatchNorm folded, stock kernels: for FLOP counting and the ONNX export
        torch_backend = TorchBackend(
            copy.deepcopy(ours), torch.device("cpu"), channels_last=True, onednn=not args.no_onednn
        )
        bf16_backend = (
            TorchBackend(ours, torch.device("cpu"), channels_last=True, dtype=torch.bfloat16) if bf16 else None
        )
        onnx_backend = OnnxBackend(export_model_onnx(plain, 640, {}), torch.device("cpu"), args.threads)
        ours_params = sum(p.numel() for p in plain.parameters())
        ref_params = sum(p.numel() for p in reference.parameters())
        for h, w in INPUTS:
            x1 = _frame(torch, h, w)
            flops_ours, flops_ref = gflops(torch, plain, x1), gflops(torch, reference, x1)
            if size == "n":  # same weights: the two must agree before their speed means anything
                with torch.inference_mode():
                    diff = np.abs(torch_backend.raw(x1.numpy()) - reference(x1)[0].numpy()).max()
                print(f"  yolov5n {h}x{w}: ours vs reference max |diff| {diff:.2e}", flush=True)
            for batch in batches:
                x = x1.repeat(batch, 1, 1, 1)
                x_np = x.numpy()
                ours = {"ours_torch": torch_backend, "ours_onnxruntime": onnx_backend, "ours_torch_bf16": bf16_backend}
                contenders = {"reference": lambda reference=reference, x=x: reference(x)}
                for name, backend in ours.items():
                    if backend is not None:
                        contenders[name] = lambda b=backend, x_np=x_np: candidate_rows(b.maps(x_np), b.geometry, 0.25)
                times = {name: [] for name in contenders}
                with torch.inference_mode():
                    for fn in contenders.values():  # warm-up: allocator, oneDNN primitive caches, ORT arenas
                        fn()
                        fn()
                    for _ in range(rounds):
                        for name, fn in contenders.items():
                            time.sleep(0.05)  # ONNX Runtime's threads spin a while after a run: let them stop
                            times[name].append(_timed(fn))
                row = {
                    "model": f"yolov5{size}", "reference": f"yolov5{ref_size}", "input": f"{h}x{w}", "batch": batch,
                    "params_ours": ours_params, "params_reference": ref_params,
                    "gflops_ours": flops_ours * batch, "gflops_reference": flops_ref * batch,
                    **{f"{name}_ms": 1000 * float(np.median(t)) for name, t in times.items()},
                    **{f"{name}_min_ms": 1000 * float(np.min(t)) for name, t in times.items()},
                }  # fmt: skip
                ref = np.asarray(times["reference"])  # ratios within a round: load from others hits both alike
                row["speedup_torch"] = float(np.median(ref / np.asarray(times["ours_torch"])))
                row["speedup_onnxruntime"] = float(np.median(ref / np.asarray(times["ours_onnxruntime"])))
                if bf16_backend is not None:
                    row["speedup_torch_bf16"] = float(np.median(ref / np.asarray(times["ours_torch_bf16"])))
                results["rows"].append(row)
                print(format_row(row), flush=True)
    return results


def _frame(torch, h: int, w: int):
    """The saoyan frame 300 as the reference letterboxed it, ``(1, 3, h, w)`` RGB in [0, 1]: a real road scene,
    so our decoding handles as many rows above the threshold as in the job (about 140)."""
    import cv2

    case = {(384, 640): "rect640", (640, 640): "square640"}[(h, w)]
    bgr = cv2.imread(str(SHARED_WEIGHTS / "reference" / f"saoyan_test_frame300_{case}_input.png"))
    return torch.from_numpy(bgr[:, :, ::-1].transpose(2, 0, 1).copy()).float().div(255).unsqueeze(0)


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip() + f" ({os.cpu_count()} cores)"
    except OSError:
        pass
    return f"{os.cpu_count()} cores"


HEADER = (
    "| model (vs reference) | input | batch | params ours / ref | GFLOPs ours / ref | reference ms | ours torch ms "
    "| ours ORT ms | ours torch bf16 ms | speedup torch | speedup ORT | speedup bf16 |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def format_row(r: dict) -> str:
    bf16_ms = f"{r['ours_torch_bf16_ms']:.1f}" if "ours_torch_bf16_ms" in r else "-"
    bf16_x = f"{r['speedup_torch_bf16']:.2f}x" if "speedup_torch_bf16" in r else "-"
    return (
        f"| {r['model']} ({r['reference']}) | {r['input']} | {r['batch']} | {r['params_ours'] / 1e6:.2f}M / "
        f"{r['params_reference'] / 1e6:.2f}M | {r['gflops_ours']:.1f} / {r['gflops_reference']:.1f} | "
        f"{r['reference_ms']:.1f} | {r['ours_torch_ms']:.1f} | {r['ours_onnxruntime_ms']:.1f} | {bf16_ms} | "
        f"{r['speedup_torch']:.2f}x | {r['speedup_onnxruntime']:.2f}x | {bf16_x} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="batch 1 only, 3 rounds")
    parser.add_argument("--models", nargs="+", default=["n", "s", "s-aifi"], choices=["n", "s", "s-aifi", "m"])
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="wall: latency (the target); cpu: process CPU time, steadier on a loaded machine "
        "with --threads 1 (with more threads it counts OpenMP spin-waiting)",
    )
    parser.add_argument("--rounds", type=int, default=0, help="timed rounds per case (default 7, quick 3)")
    parser.add_argument("--no-onednn", action="store_true", help="our torch backend without the fused oneDNN kernels")
    parser.add_argument("--json", type=Path, help="also write the results here")
    reexec_inside(__file__)
    args = parser.parse_args()
    if not (SHARED_WEIGHTS / "yolov5n.pt").is_file():
        sys.exit(f"needs the shared weights at {SHARED_WEIGHTS}")
    results = run_benchmark(args)
    print("\n" + HEADER)
    for row in results["rows"]:
        print(format_row(row))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
