"""The performance suite: every speed comparison of traffic-job against its references, in one run.

    python tests/benchmarks/perf_suite.py --quick --json perf.json     # about 10 minutes on 2 cores
    python tests/benchmarks/perf_suite.py --json perf.json             # the full run (about an hour)
    python tests/benchmarks/perf_suite.py --before 676ca96             # and our pipeline before/after a revision
    python tests/benchmarks/perf_suite.py --only pipeline tracker      # some sections

Sections, each also a script of its own with the same ``--quick``:

- ``detector`` (detector_speed.py): forward only, ours (torch, ONNX Runtime) against the ``yolov5`` package,
  at 384x640 and 640x640, batch 1 and 8 (quick: batch 1);
- ``pipeline`` (pipeline_speed.py): the whole ``process`` on the real clips against YOLOv5 + BoxMOT
  (ByteTrack; StrongSORT with the OSNet ONNX) + line counting, at native and 10 fps, and our time split;
- ``tracker`` (tracker_speed.py): the tracker alone on KITTI against BoxMOT ByteTrack and OC-SORT, and its
  cost at 10, 50 and 200 objects;
- ``scaling`` (process_scaling.py): ``process`` time and peak memory against video length, detector time
  against resolution.

The suite runs in the benchmarks' virtualenv (bench_env.py: torch 2.14.1 + torchvision, yolov5, boxmot and
traffic-job), so both sides of every comparison share one torch. It prints each section's tables and writes
them all to ``--json``; ``--markdown`` writes the tables as a file too.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from bench_env import reexec_inside

SECTIONS = ("detector", "pipeline", "tracker", "scaling")


def run_detector(quick: bool) -> tuple[dict, str]:
    import detector_speed

    args = argparse.Namespace(quick=quick, models=["n", "s-aifi"], threads=os.cpu_count() or 1, clock="wall",
                              rounds=0, no_onednn=False)  # fmt: skip
    results = detector_speed.run_benchmark(args)
    table = "\n".join([detector_speed.HEADER, *map(detector_speed.format_row, results["rows"])])
    return results, table


def run_section(name: str, quick: bool, before: str | None) -> tuple[dict, str]:
    if name == "detector":
        return run_detector(quick)
    module = {"pipeline": "pipeline_speed", "tracker": "tracker_speed", "scaling": "process_scaling"}[name]
    section = __import__(module)
    results = section.run(quick, before=before) if name == "pipeline" else section.run(quick)
    return results, section.format_tables(results)


def main() -> None:
    reexec_inside(__file__)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="each section's quick mode")
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS), help="run these sections")
    parser.add_argument("--before", metavar="REV", help="pipeline: also compare our side with git revision REV")
    parser.add_argument("--json", type=Path, help="write all results here")
    parser.add_argument("--markdown", type=Path, help="write all tables here")
    args = parser.parse_args()
    results, tables = {"quick": args.quick, "sections": {}}, []
    for name in args.only:
        print(f"== {name}", flush=True)
        started = time.perf_counter()
        section, table = run_section(name, args.quick, args.before)
        section["suite_wall_s"] = time.perf_counter() - started
        results["sections"][name] = section
        tables.append(f"## {name}\n\n{table}\n")
        print(f"\n{table}\n", flush=True)
        if args.json:  # after every section, so a long run that dies keeps what it measured
            args.json.write_text(json.dumps(results, indent=1, default=str))
    if args.markdown:
        args.markdown.write_text("\n".join(tables))


if __name__ == "__main__":
    main()
