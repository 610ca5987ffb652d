"""One clip end to end, several of our detector settings against YOLOv5 + ByteTrack, alternating, side by side.

    python tests/benchmarks/clip_speed.py                                 # saoyan, native, 3 repeats
    gcc -O2 -shared -fPIC -o /tmp/avx2_cpuid.so tests/benchmarks/avx2_cpuid.c
    ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 ATEN_CPU_CAPABILITY=avx2 LD_PRELOAD=/tmp/avx2_cpuid.so \
        python tests/benchmarks/clip_speed.py --precision float32         # as on an AVX2-only CPU

Issue 17's measurement: ``process`` at the native rate on ``saoyan_vehiclecounting/test.mp4`` with the imported
yolov5n against the reference YOLOv5 + ByteTrack loop of ``pipeline_speed.py`` (same weights, letterbox 640
rect, confidence 0.25, NMS IoU 0.45, the same one-line camera file). Each repeat runs every one of our variants
(default: ``backend = "torch"`` and ``backend = "auto"``) and then the reference, so load from other processes
hits all of them alike; the speed-up of a variant is the median over repeats of (reference wall / its wall)
within the repeat. Ours is timed from the call to ``process_videos`` to its return (model loading, the ONNX
graph of ``auto`` and the database included), or with ``--variants process`` as a whole new process (imports and
start-up too: issue 29's measure, ``>= 2x`` the reference's frame loop); the reference is timed warm, after its
model is built, and with ``--variants process`` also as a whole new process (``pipeline_speed.run_reference_cli``:
torch, yolov5 and boxmot imported, the model built), for issue 29's ``>= 2.4x`` the reference as a whole process.
ONNX Runtime does not obey the ISA caps (its MLAS kernels choose from cpuid): only ``avx2_cpuid.so`` (built from
avx2_cpuid.c, see there; ``perf_suite.py --isa avx2`` builds and preloads it) caps it, and a capped run without
it says that its ONNX Runtime rows are not capped.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from bench_env import AVX2_CAP, ROOT, cpu_banner, cpu_facts, mlas_uncapped, reexec_inside

CLIP = "saoyan_vehiclecounting/test.mp4"
VARIANTS = ("torch", "auto")


def run(clip: str = CLIP, repeats: int = 3, precision: str = "auto", variants: tuple[str, ...] = VARIANTS) -> dict:
    import numpy as np
    import torch
    from pipeline_speed import Reference, find_named_clips, run_ours, run_ours_cli, run_reference_cli

    facts = cpu_facts()
    print(cpu_banner(facts), flush=True)
    clips = find_named_clips([clip])
    reference = Reference("bytetrack")
    whole = "process" in variants
    sides = (*variants, "reference", *(("reference process",) if whole else ()))
    walls: dict[str, list[float]] = {name: [] for name in sides}
    last: dict[str, dict] = {}
    loads = [Path("/proc/loadavg").read_text().split()[0]]
    with tempfile.TemporaryDirectory(prefix="clip-speed-") as tmp:
        for repeat in range(repeats):
            for backend in variants:
                if backend == "process":  # as a user runs it: a new process, start-up included
                    folder = Path(tmp) / f"process-{repeat}"
                    got = run_ours_cli(ROOT, clips, folder, None, "none")
                    got["detector"] = "backend auto, a new process (start-up included)"
                    got["crossings"] = _crossings(folder / "traffic.duckdb")
                else:
                    got = run_ours(clips, Path(tmp) / f"{backend}-{repeat}", None, "none", backend, 1, precision)
                walls[backend].append(got["wall_s"])
                last[backend] = got
            got = reference.run_night(clips, None)
            walls["reference"].append(got["wall_s"])
            last["reference"] = got
            if whole:  # the reference as a new process too, for the whole-process ratio
                walls["reference process"].append(run_reference_cli(clips, None)["wall_s"])
            loads.append(Path("/proc/loadavg").read_text().split()[0])
            print(f"  repeat {repeat + 1}: " + ", ".join(f"{k} {v[-1]:.1f} s" for k, v in walls.items())
                  + f" (load average {loads[-1]})", flush=True)  # fmt: skip
    capped = bool(facts["isa_caps"])
    ref = np.asarray(walls["reference"])
    rows = []
    for backend in variants:
        ran = last[backend]["detector"]
        row = {
            "variant": f"backend {backend}, precision {precision}", "ran": ran, "frames": last[backend]["frames"],
            "fps": last[backend]["frames"] / float(np.median(walls[backend])), "walls": walls[backend],
            "reference_walls": walls["reference"], "reference_fps": last["reference"]["frames"] / float(np.median(ref)),
            "speedups": (ref / np.asarray(walls[backend])).tolist(),
            "crossings": last[backend]["crossings"], "reference_crossings": last["reference"]["crossings"],
            "isa_capped_for_it": capped and not (ran.startswith("onnxruntime") and mlas_uncapped(facts)),
        }  # fmt: skip
        row["speedup"] = float(np.median(row["speedups"]))
        if backend == "process":
            row["reference_process_walls"] = walls["reference process"]
            row["whole_speedups"] = (np.asarray(walls["reference process"]) / np.asarray(walls[backend])).tolist()
            row["whole_speedup"] = float(np.median(row["whole_speedups"]))
        rows.append(row)
    return {"clip": clip, "repeats": repeats, "torch": torch.__version__, "threads": torch.get_num_threads(),
            "cpu_facts": facts, "loadavg_1min": loads, "rows": rows}  # fmt: skip


def _crossings(database: Path) -> int:
    import duckdb

    with duckdb.connect(str(database), read_only=True) as con:
        return int(con.execute("SELECT count(*) FROM line_crossings").fetchone()[0])


def format_table(results: dict) -> str:
    import numpy as np

    facts = results["cpu_facts"]
    caps = "capped to AVX2" if facts["isa_caps"] else f"full ISA ({facts['torch_cpu_capability']})"
    caps += ", cpuid hides AVX-512" if facts.get("cpuid_hides_avx512") else ""
    lines = [
        f"{results['clip']}, native rate, {caps}, {results['repeats']} alternating repeats, load average "
        f"{' -> '.join(results['loadavg_1min'])}:",
        "",
        "| ours | ran | frames | reference fps | ours fps | speed-up (median) | each repeat | crossings ours / ref |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results["rows"]:
        ran = r["ran"] + ("" if r["isa_capped_for_it"] or not facts["isa_caps"] else ", NOT capped: MLAS uses cpuid")
        each = " ".join(f"{s:.2f}" for s in r["speedups"])
        lines.append(
            f"| {r['variant']} | {ran} | {r['frames']} | {r['reference_fps']:.1f} | {r['fps']:.1f} | "
            f"{r['speedup']:.2f}x | {each} | {r['crossings']} / {r['reference_crossings']} |"
        )
    for r in results["rows"]:
        if "whole_speedup" in r:
            each = " ".join(f"{s:.2f}" for s in r["whole_speedups"])
            ref, ours = np.median(r["reference_process_walls"]), np.median(r["walls"])
            lines += ["", f"Whole processes (the reference a new process too, its imports and model build timed): "
                      f"{r['whole_speedup']:.2f}x (median; each repeat {each}; reference {ref:.1f} s, ours "
                      f"{ours:.1f} s)"]  # fmt: skip
    return "\n".join(lines)


def main() -> None:
    reexec_inside(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", default=CLIP, help="a clip under ../shared/data/videos")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--precision", choices=["auto", "float32", "bfloat16"], default="auto")
    parser.add_argument("--variants", nargs="+", choices=["torch", "onnx", "auto", "process"], default=list(VARIANTS),
                        help="process: ours as a new `traffic-job process`, its start-up (imports, model, the "
                        "ONNX graph from the cache after the first repeat) timed too, against the reference's "
                        "warm frame loop and against the reference as a new process")  # fmt: skip
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    if any(k in os.environ for k in AVX2_CAP) and args.precision == "auto":
        print("note: ISA capped but precision auto; AVX2 rows use --precision float32", flush=True)
    results = run(args.clip, args.repeats, args.precision, tuple(args.variants))
    print("\n" + format_table(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
