"""The performance suite: every speed comparison of traffic-job against its references, in one run, under the
CPU's full instruction set and again capped to AVX2.

    python tests/benchmarks/perf_suite.py --quick --json perf.json     # both ISAs, 20-45 minutes on 2 cores
    python tests/benchmarks/perf_suite.py --json perf.json             # the full run (about two hours)
    python tests/benchmarks/perf_suite.py --isa avx2 --only detector clip demo
    python tests/benchmarks/perf_suite.py --before 676ca96             # and our pipeline before/after a revision

Each ISA runs in a process of its own (the caps are read when the libraries start): ``full`` as the CPU is,
``avx2`` with ``ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 ATEN_CPU_CAPABILITY=avx2`` (bench_env.AVX2_CAP)
and ``detector.precision = "float32"``: the position of a CPU without AVX-512 or bfloat16. ONNX Runtime's
kernels ignore those caps (they pick from cpuid), so where the CPU offers CPUID faulting the avx2 process also
preloads ``avx2_cpuid.so`` (built from avx2_cpuid.c with gcc), under which cpuid itself reports no AVX-512;
where it cannot, every table with an ONNX Runtime row says that row is not capped. Every section prints the CPU
model, its vector flags, torch's kernel capability, whether cpuid hides AVX-512, and the load average.

Sections, each also a script of its own:

- ``detector`` (detector_speed.py): forward only, ours (torch, ONNX Runtime, bfloat16 where the CPU has it)
  against the ``yolov5`` package, at 384x640 and 640x640, batch 1 and 8 (quick: yolov5n, batch 1);
- ``clip`` (clip_speed.py): ``process`` on the saoyan clip at the native rate, our ``torch`` and ``auto``
  backends against YOLOv5 + ByteTrack, alternating (3 repeats, quick 1);
- ``pipeline`` (pipeline_speed.py): the whole ``process`` on the real clips against YOLOv5 + BoxMOT
  (ByteTrack; StrongSORT with the OSNet ONNX) + line counting, at native and 10 fps, and our time split;
- ``demo``: the wall time of ``traffic-job demo`` as a user runs it (a new process);
- ``tracker`` (tracker_speed.py): the tracker alone on KITTI against BoxMOT ByteTrack and OC-SORT;
- ``scaling`` (process_scaling.py): ``process`` time and peak memory against video length.

The suite runs in the benchmarks' virtualenv (bench_env.py: torch 2.14.1 + torchvision, yolov5, boxmot and
traffic-job), so both sides of every comparison share one torch. It prints each section's tables and writes
them all to ``--json``; ``--markdown`` writes the tables as a file too.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_env import INNER_FLAG, ROOT, avx2_environment, cpu_banner, cpu_facts, mlas_uncapped, reexec_inside

SECTIONS = ("detector", "clip", "pipeline", "demo", "tracker", "scaling")
DEFAULT = ("detector", "clip", "pipeline", "demo")
ISAS = ("full", "avx2")


def run_detector(quick: bool, rounds: int = 0) -> tuple[dict, str]:
    import detector_speed

    args = argparse.Namespace(quick=quick, models=["n"] if quick else ["n", "s-aifi"], threads=os.cpu_count() or 1,
                              clock="wall", rounds=rounds, no_onednn=False)  # fmt: skip
    results = detector_speed.run_benchmark(args)
    table = "\n".join([detector_speed.HEADER, *map(detector_speed.format_row, results["rows"])])
    if mlas_uncapped(results["cpu_facts"]):
        table += "\n\n(ours ORT: ONNX Runtime ignores the ISA caps; its MLAS kernels pick from cpuid.)"
    return results, table


def run_demo(precision: str) -> tuple[dict, str]:
    """``traffic-job demo`` as a new process, timed from outside (start-up included)."""
    with tempfile.TemporaryDirectory(prefix="perf-demo-") as tmp:
        command = [sys.executable, "-m", "app", "demo", "--quiet", "--json", "--out", f"{tmp}/demo",
                   "--precision", precision]  # fmt: skip
        started = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"demo failed ({done.returncode}):\n{done.stderr[-2000:]}")
    result = json.loads(done.stdout)
    results = {
        "wall_s": wall,
        "inside_s": result["wall_s"],
        "tracking": result["tracking"],
        "detection_ap50": result["detection_ap50"],
        "count_error": result["count_error"],
        "ran": next((line for line in done.stderr.splitlines() if line.startswith("detector: ")), ""),
    }
    t = result["tracking"]
    ran = results["ran"].removeprefix("detector: ")
    if mlas_uncapped(cpu_facts()) and ran.startswith("onnxruntime"):
        ran += ", NOT capped: MLAS uses cpuid"
    table = (
        "| demo | wall (new process) | inside run_demo | ran | MOTA / IDF1 / HOTA | count error |\n"
        "|---|---|---|---|---|---|\n"
        f"| `traffic-job demo` (60 s clip) | {wall:.1f} s | {result['wall_s']:.1f} s | "
        f"{ran} | {t['MOTA']:.3f} / {t['IDF1']:.3f} / {t['HOTA']:.3f} | "
        f"{100 * result['count_error']:.1f} % |"
    )
    return results, table


def run_section(name: str, quick: bool, before: str | None, precision: str, repeats: int = 0) -> tuple[dict, str]:
    """One section; ``repeats``: the clip section's (0: 3, quick 1)."""
    if name == "detector":
        return run_detector(quick, rounds=7)  # batch 1 rounds are cheap: quick keeps the full run's 7
    if name == "demo":
        return run_demo(precision)
    if name == "clip":
        import clip_speed

        results = clip_speed.run(repeats=repeats or (1 if quick else 3), precision=precision)
        return results, clip_speed.format_table(results)
    if name == "pipeline":
        import pipeline_speed

        results = pipeline_speed.run(quick, before=before, precision=precision)
        return results, pipeline_speed.format_tables(results)
    section = __import__({"tracker": "tracker_speed", "scaling": "process_scaling"}[name])
    results = section.run(quick)
    return results, section.format_tables(results)


def run_isa(
    isa: str, sections: list[str], quick: bool, before: str | None, json_path: Path | None, repeats: int = 0
) -> dict:
    """The sections in this process (started with ISA ``isa``'s environment); prints and writes as it goes."""
    precision = "float32" if isa == "avx2" else "auto"
    results = {"isa": isa, "quick": quick, "cpu_facts": cpu_facts(), "sections": {}, "tables": {}}
    print(f"=== ISA {isa}: {cpu_banner(results['cpu_facts'])}", flush=True)
    for name in sections:
        print(f"== {name} ({isa})", flush=True)
        started = time.perf_counter()
        section, table = run_section(name, quick, before, precision, repeats)
        section["suite_wall_s"] = time.perf_counter() - started
        section["loadavg_after"] = Path("/proc/loadavg").read_text().split()[:3]
        results["sections"][name] = section
        results["tables"][name] = table
        print(f"\n{table}\n", flush=True)
        if json_path:  # after every section, so a long run that dies keeps what it measured
            json_path.write_text(json.dumps(results, indent=1, default=str))
    return results


def main() -> None:
    reexec_inside(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="each section's quick mode")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=list(DEFAULT), help="run these sections")
    parser.add_argument("--isa", nargs="+", choices=ISAS, default=list(ISAS), help="default: both")
    parser.add_argument("--before", metavar="REV", help="pipeline: also compare our side with git revision REV")
    parser.add_argument("--repeats", type=int, default=0, help="clip section: alternating repeats (default 3)")
    parser.add_argument("--json", type=Path, help="write all results here")
    parser.add_argument("--markdown", type=Path, help="write all tables here")
    parser.add_argument("--as-isa", choices=ISAS, help=argparse.SUPPRESS)  # the per-ISA child process
    args = parser.parse_args()
    if args.as_isa:
        run_isa(args.as_isa, args.only, args.quick, args.before, args.json, args.repeats)
        return
    merged: dict = {"quick": args.quick, "isas": {}}
    for isa in args.isa:
        with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as out:
            child_json = Path(out.name)
        command = [
            sys.executable,
            __file__,
            INNER_FLAG,
            "--as-isa",
            isa,
            "--only",
            *args.only,
            "--json",
            str(child_json),
        ]
        command += ["--quick"] * args.quick + (["--before", args.before] if args.before else [])
        command += ["--repeats", str(args.repeats)]
        done = subprocess.run(command, env={**os.environ, **(avx2_environment() if isa == "avx2" else {})})
        if child_json.stat().st_size:
            merged["isas"][isa] = json.loads(child_json.read_text())
        child_json.unlink()
        if args.json:
            args.json.write_text(json.dumps(merged, indent=1, default=str))
        if done.returncode != 0:
            sys.exit(f"the {isa} run failed ({done.returncode})")
    if args.markdown:
        parts = []
        for isa, got in merged["isas"].items():
            parts.append(f"## ISA {isa}: {cpu_banner(got['cpu_facts'])}\n")
            parts += [f"### {name}\n\n{table}\n" for name, table in got["tables"].items()]
        args.markdown.write_text("\n".join(parts))


if __name__ == "__main__":
    main()
