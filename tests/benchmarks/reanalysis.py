"""Re-analysis after a zone change against the original run, on an archive of synthetic clips (issue 18).

Renders N clips of one calibrated camera, runs ``process`` with the bundled demo detector (or ``--detections``
made from the ground truth), moves the count line and runs ``process`` again: every video must come back
``re-analysed`` (events from the stored tracks, no detector), with event rows identical to a fresh run with the
new zones. Then a changed tracker setting must re-detect. Prints the wall times and their ratio.

    python tests/benchmarks/reanalysis.py --videos 3 --duration 20
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from datetime import datetime
from pathlib import Path

import duckdb
import yaml
from click.testing import CliRunner

from app.cli import main
from app.video.scene import SceneSpec
from app.video.synthetic import noisy_detections, render_scene

DEMO_WEIGHTS = Path(__file__).resolve().parents[2] / "app" / "detect" / "weights" / "demo_yolov5n_aifi.pt"
EVENTS = ("line_crossings", "zone_visits", "movements", "track_speeds")


def build_archive(root: Path, n: int, duration: float) -> tuple[Path, Path, Path]:
    videos, dets, zones = root / "videos", root / "dets", root / "zones"
    for k in range(n):
        files = render_scene(
            SceneSpec(duration_s=duration, seed=100 + k),
            root / f"render{k}",
            camera="cam1",
            start=datetime(2026, 3, 2, 6 + k),
        )
        videos.mkdir(exist_ok=True)
        shutil.copy(files.video, videos / files.video.name)
        noisy_detections(files.gt, dets / f"{files.video.stem}.txt", drop=0.05, jitter_px=1.0, seed=k)
    zones.mkdir()
    shutil.copy(files.zones, zones / "cam1.yaml")
    return videos, dets, zones


def timed_process(db: Path, videos: Path, zones: Path, detector: list[str], *extra: str) -> tuple[float, dict]:
    started = time.perf_counter()
    result = CliRunner().invoke(
        main, ["process", str(videos), "--db", str(db), "--zones", str(zones), *detector, "--quiet", "--json", *extra]
    )
    wall = time.perf_counter() - started
    if result.exit_code != 0:
        raise SystemExit(f"process failed ({result.exit_code}): {result.output}")
    payload = json.loads(result.output[result.output.index("{") :])
    return wall, {v["status"] for v in payload["videos"]}


def events(db: Path) -> dict[str, list[tuple]]:
    with duckdb.connect(str(db), read_only=True) as con:
        return {t: con.sql(f"SELECT * FROM {t} ORDER BY ALL").fetchall() for t in EVENTS}


def main_benchmark() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=3)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--detections", action="store_true", help="Ground-truth detections instead of the detector.")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="reanalysis-"))
    try:
        videos, dets, zones = build_archive(root, args.videos, args.duration)
        detector = ["--detections", str(dets)] if args.detections else ["--weights", str(DEMO_WEIGHTS)]
        db = root / "t.duckdb"
        first, first_status = timed_process(db, videos, zones, detector)
        camera = yaml.safe_load((zones / "cam1.yaml").read_text())
        for point in camera["lines"][0]["points"]:
            point[0] += 40.0
        new_zones = root / "zones2"
        new_zones.mkdir()
        (new_zones / "cam1.yaml").write_text(yaml.safe_dump(camera))
        second, second_status = timed_process(db, videos, new_zones, detector)
        fresh = root / "fresh.duckdb"
        timed_process(fresh, videos, new_zones, detector)
        identical = events(db) == events(fresh)
        third, third_status = timed_process(db, videos, new_zones, detector, "--kf", "xyah")
        print(f"{args.videos} videos x {args.duration:g} s, {'detections' if args.detections else 'demo detector'}")
        print(f"first run: {first:.2f} s ({', '.join(sorted(first_status))})")
        print(
            f"count line moved: {second:.2f} s ({', '.join(sorted(second_status))}), "
            f"{100 * second / first:.1f} % of the first run; events identical to a fresh run: {identical}"
        )
        print(f"tracker changed (--kf xyah): {third:.2f} s ({', '.join(sorted(third_status))})")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main_benchmark()
