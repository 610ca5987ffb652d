"""Peak memory of ``process --detections`` on day-long videos: does it grow with the video's length?

    nice -n 10 python tests/benchmarks/long_video_memory.py --hours 1 6        # then, once, --hours 24
    python tests/benchmarks/long_video_memory.py --hours 1 --json out.json --work /tmp/lvm   # keep the files

For each length, a synthetic recording is made in ``--work``: a tiny video (160 x 90, 10 fps, grey MJPG frames,
only there so that the job decodes the right number of frames at the right times), its det file and a camera
file with one count line across the road and one dwell zone. The det file is a road scene: vehicles arrive at
random (``--rate`` a second on average) on four lanes, two each way, cross the frame in 4 to 9 s, with
1 px of box jitter, 8 % of the detections missed at random, and one vehicle in 25 hidden for 0.4 to 1.5 s (so
the online tracker fragments it and the batch refinement links it). Then one ``traffic-job process`` child
runs per length, with the counting preset at 10 fps, and the report gives its peak resident memory
(``ru_maxrss`` of that child, from ``os.wait4``), the most it held while analysing (its ``VmRSS`` sampled every
0.25 s until the video's result shard is complete), the seconds from then to its exit (landing the shard in
DuckDB), its wall time, and the rows it stored. A length whose files are already in ``--work`` is not generated
again.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import cv2
import duckdb
import numpy as np

FPS = 10
WIDTH, HEIGHT = 160, 90
CAMERA = """camera: longday
frame_size: [160, 90]
anchor: bottom_center
lines:
  - id: across
    points: [[80, 0], [80, 90]]
    directions: [eastbound, westbound]
polygons:
  - id: kerb
    points: [[100, 20], [150, 20], [150, 40], [100, 40]]
    roles: [dwell]
"""


def write_video(path: Path, frames: int) -> None:
    """A grey MJPG AVI of ``frames`` frames at :data:`FPS`."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (WIDTH, HEIGHT))
    if not writer.isOpened():
        raise SystemExit(f"long_video_memory: OpenCV cannot write {path}")
    image = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
    for _ in range(frames):
        writer.write(image)
    writer.release()


def vehicle_rows(rng: np.random.Generator, start_frame: int, lane: int) -> np.ndarray:
    """(K, 7) rows ``frame, x, y, w, h, score, class`` of one vehicle crossing the frame on ``lane`` (0-3)."""
    seconds = rng.uniform(4.0, 9.0)
    n = int(seconds * FPS)
    w, h = rng.uniform(14, 22), rng.uniform(9, 13)
    y = 12 + 20 * lane + rng.normal(0, 1)
    x0, x1 = (-w, WIDTH) if lane % 2 == 0 else (WIDTH, -w)
    k = np.arange(n)
    x = x0 + (x1 - x0) * k / max(n - 1, 1) + rng.normal(0, 1, n)
    keep = rng.random(n) > 0.08
    if rng.random() < 0.04:  # hidden for a while: the online tracker loses it
        gap_start, gap = rng.integers(n // 4, n // 2), int(rng.uniform(0.4, 1.5) * FPS)
        keep[gap_start : gap_start + gap] = False
    cls = 0 if rng.random() < 0.85 else int(rng.choice([1, 2]))
    rows = np.stack(
        [
            start_frame + 1 + k,
            x,
            y + rng.normal(0, 1, n),
            np.full(n, w) + rng.normal(0, 0.5, n),
            np.full(n, h) + rng.normal(0, 0.5, n),
            rng.uniform(0.55, 0.95, n),
            np.full(n, cls),
        ],
        axis=1,
    )
    return rows[keep]


def write_detections(path: Path, frames: int, rate: float, seed: int) -> int:
    """The det file of a ``frames``-frame recording, rows in frame order; returns its number of rows.

    Written an hour at a time; a vehicle that arrives late in an hour reaches into the next, so rows past the
    hour's end wait for the next hour's rows (sorted together) to keep the file in frame order."""
    rng = np.random.default_rng(seed)
    fmt = "%d,-1,%.2f,%.2f,%.2f,%.2f,%.3f,%d,-1,-1"
    n_rows = 0
    carry = np.zeros((0, 7))
    hour = 3600 * FPS
    with path.open("w") as out:
        for start in range(0, frames, hour):
            end = min(start + hour, frames)
            arrivals = start + np.sort(rng.integers(0, end - start, rng.poisson(rate * (end - start) / FPS)))
            data = np.concatenate([carry, *(vehicle_rows(rng, int(a), int(rng.integers(0, 4))) for a in arrivals)])
            data = data[(data[:, 0] <= frames) & (data[:, 1] + data[:, 3] > 0) & (data[:, 1] < WIDTH)]
            data = data[np.argsort(data[:, 0], kind="stable")]
            ready = data[:, 0] <= end
            np.savetxt(out, data[ready], fmt=fmt)
            n_rows += int(ready.sum())
            carry = data[~ready]
        np.savetxt(out, carry, fmt=fmt)
    return n_rows + len(carry)


def make_recording(work: Path, hours: float, rate: float) -> tuple[Path, Path, Path, int]:
    """The video, det folder and zones folder of an ``hours``-long recording (made once per length)."""
    root = work / f"{hours:g}h"
    videos, det, zones = root / "videos", root / "det", root / "zones"
    name = f"longday_{datetime(2026, 6, 1, 0, 0):%Y%m%dT%H%M%S}"
    frames = int(round(hours * 3600 * FPS))
    done = root / "made.json"
    if done.exists():
        return videos, det, zones, json.loads(done.read_text())["rows"]
    for folder in (videos, det, zones):
        folder.mkdir(parents=True, exist_ok=True)
    (zones / "longday.yaml").write_text(CAMERA)
    write_video(videos / f"{name}.avi", frames)
    rows = write_detections(det / f"{name}.txt", frames, rate, seed=int(hours * 1000))
    done.write_text(json.dumps({"frames": frames, "rows": rows}))
    return videos, det, zones, rows


def _command(videos: Path, det: Path, zones: Path, db: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "app",
        "process",
        str(videos),
        "--detections",
        str(det),
        "--zones",
        str(zones),
        "--db",
        str(db),
        "--sample-fps",
        str(FPS),
        "--quiet",
        "--json",
    ]


def _child(command: list[str], log: Path, staging: Path | None = None) -> tuple[float, int, float | None, int]:
    """Run ``command`` to its end: wall seconds, peak RSS KiB, seconds until ``staging`` held a complete shard
    (None: never seen, or not watched) and the most RSS (KiB) sampled until then."""
    tick = time.perf_counter()
    analysis_kib, landing_s = 0, None
    with log.open("wb") as sink:
        child = subprocess.Popen(command, stdout=sink, stderr=sink, cwd=Path(__file__).resolve().parents[2])
        while True:
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            if staging is not None and landing_s is None:
                if _shard_finished(staging):  # the analysis is over, the landing in DuckDB begins
                    landing_s = time.perf_counter() - tick
                else:
                    analysis_kib = max(analysis_kib, _rss_kib(child.pid))
            time.sleep(0.25)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"long_video_memory: process failed: {log.read_text()[-2000:]}")
    return time.perf_counter() - tick, usage.ru_maxrss, landing_s, analysis_kib  # Linux reports KiB


def run_process(work: Path, hours: float, videos: Path, det: Path, zones: Path) -> dict:
    """One ``traffic-job process`` child on the recording (its peak RSS, wall time and stored rows), then one
    with the count line moved, which re-analyses the stored tracks (its peak RSS and wall time)."""
    db = work / f"{hours:g}h" / "run.duckdb"
    db.unlink(missing_ok=True)
    wall_s, peak_kib, landing_s, analysis_kib = _child(
        _command(videos, det, zones, db), db.with_suffix(".log"), Path(f"{db}.staging")
    )
    with duckdb.connect(str(db), read_only=True) as connection:
        points = connection.execute("select count(*) from track_points").fetchone()[0]
        tracks = connection.execute("select count(*) from tracks").fetchone()[0]
        crossings = connection.execute("select count(*) from line_crossings").fetchone()[0]
    moved = zones.with_name("zones-moved")
    moved.mkdir(exist_ok=True)
    (moved / "longday.yaml").write_text(CAMERA.replace("[[80, 0], [80, 90]]", "[[60, 0], [60, 90]]"))
    reanalysis_s, reanalysis_kib, _, _ = _child(_command(videos, det, moved, db), db.with_suffix(".moved.log"))
    if '"re-analysed"' not in db.with_suffix(".moved.log").read_text():
        raise SystemExit("long_video_memory: the run with the moved line did not re-analyse the video")
    with duckdb.connect(str(db), read_only=True) as connection:
        recrossings = connection.execute("select count(*) from line_crossings").fetchone()[0]
    return {
        "hours": hours,
        "wall_s": round(wall_s, 1),
        "tracks": tracks,
        "points": points,
        "crossings": crossings,
        "analysis_rss_mib": round(analysis_kib / 1024, 1),
        "landing_s": None if landing_s is None else round(wall_s - landing_s, 1),  # None: no shard was seen
        "peak_rss_mib": round(peak_kib / 1024, 1),
        "reanalysis_s": round(reanalysis_s, 1),
        "reanalysis_peak_rss_mib": round(reanalysis_kib / 1024, 1),
        "reanalysis_crossings": recrossings,
    }


def _rss_kib(pid: int) -> int:
    """Resident memory of a process now, KiB (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            return next((int(line.split()[1]) for line in status if line.startswith("VmRSS:")), 0)
    except OSError:
        return 0


def _shard_finished(staging: Path) -> bool:
    """Whether the video's result shard is complete (renamed into place: the job is landing it)."""
    try:
        return any(not p.name.startswith(".tmp-") for p in staging.iterdir())
    except OSError:
        return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hours", type=float, nargs="+", default=[1.0, 6.0], help="video lengths (1 6)")
    parser.add_argument("--rate", type=float, default=0.5, help="vehicles arriving per second (0.5)")
    parser.add_argument("--work", type=Path, help="folder for the recordings (default: a temporary one)")
    parser.add_argument("--json", type=Path, help="also write the table here")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="traffic-job-long-video-"))
    rows = []
    for hours in args.hours:
        tick = time.perf_counter()
        videos, det, zones, detections = make_recording(work, hours, args.rate)
        made_s = time.perf_counter() - tick
        result = {**run_process(work, hours, videos, det, zones), "detections": detections, "made_s": round(made_s, 1)}
        rows.append(result)
        print(json.dumps(result), flush=True)
    print(
        f"{'hours':>6} {'detections':>11} {'points':>10} {'tracks':>8} {'wall s':>8} {'landing s':>10} "
        f"{'RSS analysing MiB':>18} {'peak RSS MiB':>13} {'re-analysis s':>14} {'its peak MiB':>13}"
    )
    for r in rows:
        landing = "-" if r["landing_s"] is None else r["landing_s"]
        print(
            f"{r['hours']:>6g} {r['detections']:>11} {r['points']:>10} {r['tracks']:>8} {r['wall_s']:>8} "
            f"{landing:>10} {r['analysis_rss_mib']:>18} {r['peak_rss_mib']:>13} {r['reanalysis_s']:>14} "
            f"{r['reanalysis_peak_rss_mib']:>13}"
        )
    if any(r["landing_s"] is None for r in rows):
        print("landing s '-': the job's result shard was never seen complete (landed within a 0.25 s poll), so the")
        print("RSS while analysing is that of the whole run")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
