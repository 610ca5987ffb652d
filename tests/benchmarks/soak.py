"""Soak run: N tiny generated videos through one ``process`` run, to show that time per video and memory stay
flat as the database grows (no leak across videos, no slowdown from a growing file).

    python tests/benchmarks/soak.py                 # N = 1000
    python tests/benchmarks/soak.py --n 200 --json out.json

A few base clips are rendered (:func:`app.video.synthetic.render_scene`, 320 x 180, 2 s at 10 fps) and copied
N times with a unique tail of bytes after the AVI's RIFF chunk (decoders ignore it), so every copy has its own
content hash, hence its own video id, and is really processed, with precomputed detections (``--detections``)
instead of a neural detector. The run is the job's own :func:`app.job.driver.process_videos`, in this process,
which samples after each video: wall time of the video, resident memory now (``/proc/self/statm``) and its
peak so far (``ru_maxrss``). The report compares the first and the last ``--window`` videos and fits a line
through all of them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.config import load_job  # noqa: E402
from app.job.driver import VideoOutcome, process_videos  # noqa: E402
from app.video.scene import SceneSpec  # noqa: E402
from app.video.synthetic import noisy_detections, render_scene  # noqa: E402

PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mib() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * PAGE / 2**20


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def make_videos(root: Path, n: int, base_clips: int, cameras: int) -> tuple[Path, Path, Path]:
    """``n`` unique clips in root/videos, their det files in root/det and one camera file a camera."""
    videos, det, zones = root / "videos", root / "det", root / "zones"
    for folder in (videos, det, zones):
        folder.mkdir(parents=True, exist_ok=True)
    bases = []
    for k in range(base_clips):
        scratch = root / "scratch"
        files = render_scene(SceneSpec(duration_s=2, width=320, height=180, seed=k), scratch, camera="base")
        noisy_detections(files.gt, scratch / "det.txt", seed=k)
        bases.append((files.video.read_bytes(), (scratch / "det.txt").read_bytes()))
        zones_text = files.zones.read_text()
        shutil.rmtree(scratch)
    for c in range(cameras):
        (zones / f"soak{c}.yaml").write_text(zones_text.replace("camera: base", f"camera: soak{c}"))
    start = datetime(2024, 1, 1)
    for i in range(n):
        video, detections = bases[i % base_clips]
        name = f"soak{i % cameras}_{start + timedelta(minutes=2 * i):%Y%m%dT%H%M%S}"
        (videos / f"{name}.avi").write_bytes(video + f"traffic-job soak {i:08d}".encode().ljust(32, b"\0"))
        (det / f"{name}.txt").write_bytes(detections)
    return videos, det, zones


def summarize(samples: list[dict], window: int) -> dict:
    first, last = samples[:window], samples[-window:]
    index = np.arange(len(samples))
    wall = np.array([s["wall_s"] for s in samples])
    rss = np.array([s["rss_mib"] for s in samples])

    def part(rows: list[dict]) -> dict:
        return {
            "videos": f"{rows[0]['i'] + 1}-{rows[-1]['i'] + 1}",
            "median_s_per_video": round(statistics.median(r["wall_s"] for r in rows), 4),
            "mean_s_per_video": round(statistics.fmean(r["wall_s"] for r in rows), 4),
            "rss_mib_at_end": round(rows[-1]["rss_mib"], 1),
            "peak_rss_mib_at_end": round(rows[-1]["peak_rss_mib"], 1),
        }

    return {
        "first": part(first),
        "last": part(last),
        "slope_ms_per_video_per_1000_videos": round(float(np.polyfit(index, wall, 1)[0]) * 1e6, 2),
        "slope_rss_mib_per_1000_videos": round(float(np.polyfit(index, rss, 1)[0]) * 1e3, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=1000, help="videos in the run (1000)")
    parser.add_argument("--base-clips", type=int, default=8, help="distinct rendered clips (8)")
    parser.add_argument("--cameras", type=int, default=4, help="cameras the videos are spread over (4)")
    parser.add_argument("--window", type=int, default=100, help="videos compared at the start and the end (100)")
    parser.add_argument("--work", type=Path, help="working folder (default: a temporary one, removed after)")
    parser.add_argument("--json", type=Path, help="also write the figures and every sample here")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="traffic-job-soak-"))
    try:
        tick = time.perf_counter()
        videos, det, zones = make_videos(work, args.n, args.base_clips, args.cameras)
        generate_s = time.perf_counter() - tick
        config = load_job(
            None,
            {
                "output": {"database": str(work / "soak.duckdb"), "zones": str(zones)},
                "detector": {"detections_dir": str(det)},
            },
        )
        samples: list[dict] = []

        def sample(outcome: VideoOutcome) -> None:
            if outcome.status != "done":
                raise SystemExit(f"soak: {outcome.video.path} ended {outcome.status}: {outcome.error}")
            samples.append(
                {"i": len(samples), "wall_s": outcome.wall_s, "rss_mib": rss_mib(), "peak_rss_mib": peak_rss_mib()}
            )

        rss_before = rss_mib()
        tick = time.perf_counter()
        report = process_videos(config, [videos], ["soak"], progress=False, on_outcome=sample)
        run_s = time.perf_counter() - tick
        result = {
            "n": args.n,
            "generate_s": round(generate_s, 1),
            "run_s": round(run_s, 1),
            "exit_code": report.exit_code,
            "rss_mib_before_run": round(rss_before, 1),
            "db_mib": round((work / "soak.duckdb").stat().st_size / 2**20, 1),
            **summarize(samples, min(args.window, max(1, len(samples) // 2))),
        }
        print(json.dumps(result, indent=2))
        if args.json:
            args.json.write_text(json.dumps({**result, "samples": samples}, indent=1))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
