"""What a rerun costs as a whole process (start-up included), this tree against an earlier revision, alternating.

    python tests/benchmarks/rerun_startup.py --before dad0246                  # reruns, 5 alternating repeats
    python tests/benchmarks/rerun_startup.py --before dad0246 --native 3       # and the saoyan clip at its native rate

On the saoyan clip (``../shared``) with the official yolov5n, each side first processes the clip into its own
database (at 2 fps, to be quick), then every repeat times, as a new ``python -m app process`` process measured
from outside: a rerun that skips the video (nothing changed), and one that re-analyses it (the count line moved:
events from the stored tracks). ``--native N`` also times N alternating whole runs at the native rate (``--force``,
so each detects again) and checks both sides store the same tracks. Each side has its own ONNX cache folder, kept
across its repeats as a user's would be. Medians of the wall and of the CPU seconds (user + system) of each
process; prints the CPU and torch's kernel capability, and the load average, since other processes skew every
timing on a small machine.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import duckdb
import yaml
from bench_env import ROOT, SHARED, cpu_banner

CLIP = SHARED / "videos" / "saoyan_vehiclecounting" / "test.mp4"
WEIGHTS = SHARED / "weights" / "yolov5n-coco" / "yolov5n.pt"
CAMERA = SHARED / "counts" / "saoyan.yaml"


def tree_of(revision: str | None, folder: Path) -> Path:
    """This checkout, or ``revision`` of it extracted into ``folder`` (its ``app`` package goes first on the path)."""
    if revision is None:
        return ROOT
    folder.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", revision], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def timed(tree: Path, cache: Path, *args: str) -> tuple[tuple[float, float], dict]:
    """(wall seconds, CPU seconds: user + system) of ``python -m app process ARGS --json`` as a new process run
    from ``tree``, and its summary. On a loaded machine the CPU seconds of this single-threaded start-up are
    closer to what it takes on a quiet one than the wall seconds."""
    env = {**os.environ, "PYTHONPATH": str(tree), "TRAFFIC_JOB_CACHE_DIR": str(cache)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "app", "process", *args, "--json"], cwd=tree, env=env,
                          capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"process failed ({done.returncode}) in {tree}:\n{done.stderr[-2000:]}")
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return (wall, cpu), json.loads(done.stdout)


def tracks(db: Path) -> list[tuple]:
    with duckdb.connect(str(db), read_only=True) as con:
        return con.sql("SELECT track_id, frame, x1, y1, x2, y2 FROM track_points ORDER BY ALL").fetchall()


def run(before: str, repeats: int = 5, native: int = 0) -> dict:
    facts_line = cpu_banner()
    print(facts_line, flush=True)
    work = Path(tempfile.mkdtemp(prefix="rerun-startup-"))
    try:
        videos, zones, moved = work / "videos", work / "zones", work / "moved"
        for folder in (videos, zones, moved):
            folder.mkdir()
        (videos / "saoyan_20261212T060000.mp4").symlink_to(CLIP)
        shutil.copy(CAMERA, zones / "saoyan.yaml")
        camera = yaml.safe_load(CAMERA.read_text())
        for point in camera["lines"][0]["points"]:
            point[1] += 20.0
        (moved / "saoyan.yaml").write_text(yaml.safe_dump(camera))
        sides = {"before": tree_of(before, work / "before"), "after": ROOT}
        kinds = ("skip", "re-analyse", "native")
        walls: dict[str, dict[str, list[float]]] = {side: {kind: [] for kind in kinds} for side in sides}
        cpus: dict[str, dict[str, list[float]]] = {side: {kind: [] for kind in kinds} for side in sides}
        base = [str(videos), "--weights", str(WEIGHTS), "--quiet"]
        for side, tree in sides.items():
            timed(tree, work / f"cache-{side}", *base, "--db", str(work / f"{side}.duckdb"), "--zones", str(zones),
                  "--sample-fps", "2")  # fmt: skip
        statuses: dict[str, set] = {side: set() for side in sides}
        for repeat in range(repeats):
            for side, tree in sides.items():
                args = [*base, "--db", str(work / f"{side}.duckdb"), "--sample-fps", "2"]
                folder = moved if repeat % 2 == 0 else zones  # each re-analysing rerun sees a changed camera file
                for kind, camera_files in (("skip", zones if repeat % 2 == 0 else moved), ("re-analyse", folder)):
                    (wall, cpu), got = timed(tree, work / f"cache-{side}", *args, "--zones", str(camera_files))
                    walls[side][kind].append(wall)
                    cpus[side][kind].append(cpu)
                    statuses[side] |= {(kind, v["status"]) for v in got["videos"]}
            cells = ", ".join(
                f"{side} skip {w['skip'][-1]:.2f} s re-analyse {w['re-analyse'][-1]:.2f} s" for side, w in walls.items()
            )
            load = Path("/proc/loadavg").read_text().split()[0]
            print(f"  repeat {repeat + 1}: {cells} (load average {load})", flush=True)
        same_tracks = None
        for repeat in range(native):
            for side, tree in sides.items():
                db = work / f"native-{side}.duckdb"
                (wall, cpu), _ = timed(tree, work / f"cache-{side}", *base, "--db", str(db), "--zones", str(zones),
                                       "--force")  # fmt: skip
                walls[side]["native"].append(wall)
                cpus[side]["native"].append(cpu)
            same_tracks = tracks(work / "native-before.duckdb") == tracks(work / "native-after.duckdb")
            print(f"  native {repeat + 1}: " + ", ".join(f"{s} {w['native'][-1]:.1f} s" for s, w in walls.items())
                  + f" (load average {Path('/proc/loadavg').read_text().split()[0]})", flush=True)  # fmt: skip
    finally:
        shutil.rmtree(work, ignore_errors=True)
    medians = {side: {k: statistics.median(v) for k, v in w.items() if v} for side, w in walls.items()}
    cpu_medians = {side: {k: statistics.median(v) for k, v in c.items() if v} for side, c in cpus.items()}
    return {"cpu": facts_line, "before": before, "repeats": repeats, "walls": walls, "medians": medians,
            "cpu_seconds": cpus, "cpu_medians": cpu_medians, "same_tracks": same_tracks,
            "statuses": {side: sorted(s) for side, s in statuses.items()}}  # fmt: skip


def format_tables(results: dict) -> str:
    lines = [
        f"{results['cpu']}",
        f"saoyan clip, yolov5n, whole `python -m app process` processes, {results['repeats']} alternating repeats "
        f"(medians; {results['before']} = before):",
        "",
        "| run | wall before | wall after | after / before | CPU before | CPU after |",
        "|---|---|---|---|---|---|",
    ]
    before, after = results["medians"]["before"], results["medians"]["after"]
    cpu_before, cpu_after = results["cpu_medians"]["before"], results["cpu_medians"]["after"]
    for kind in ("skip", "re-analyse", "native"):
        if kind in after:
            lines.append(f"| {kind} | {before[kind]:.2f} s | {after[kind]:.2f} s | {after[kind] / before[kind]:.2f} | "
                         f"{cpu_before[kind]:.2f} s | {cpu_after[kind]:.2f} s |")  # fmt: skip
    lines.append(f"\nstatuses: {results['statuses']}")
    if results["same_tracks"] is not None:
        lines.append(f"native runs store the same track points before and after: {results['same_tracks']}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", required=True, help="git revision to compare with (e.g. the merge base)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--native", type=int, default=0, help="also N whole runs at the native rate")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    if not CLIP.is_file() or not WEIGHTS.is_file():
        raise SystemExit(f"needs the shared clip and weights under {SHARED}")
    results = run(args.before, args.repeats, args.native)
    print("\n" + format_tables(results))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
