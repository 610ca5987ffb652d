"""Scale-out: videos per hour serial, with local worker processes and on a Ray cluster, and the shard-ingest rate.

    python tests/benchmarks/scale_out.py                 # 12 x 10 s synthetic clips, --detections
    python tests/benchmarks/scale_out.py --reid resnet36     # the same with the demo ReID model (torch-bound)
    python tests/benchmarks/scale_out.py --clips 24 --duration 20 --json

Every mode processes the same folder into a new database and must store the same rows (checked table by table).
Ray runs on a one-node cluster of its own (2 CPUs) in a loopback-only network namespace
(tests/scale/scale_ray_session.py), so the Ray figure includes starting no cluster, only connecting to it.
The ingest rate is the driver's side alone: a shard of ``--ingest-points`` track points read from Parquet and
stored in one transaction, which is what bounds a cluster once enough workers compute shards.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "reliability"))

from rel_support import make_archive, snapshot  # noqa: E402

from app.config import ScaleConfig, load_job  # noqa: E402
from app.job.driver import process_videos  # noqa: E402
from app.job.shards import read_shard, write_shard  # noqa: E402
from app.store import Database, manifest, results  # noqa: E402
from app.store.results import result_tables  # noqa: E402
from app.values import TrackPoints, TrackSummary, Video, video_id_for  # noqa: E402  # noqa: E402

SESSION = ROOT / "tests" / "scale" / "scale_ray_session.py"


DEMO_EMBEDDER = ROOT / "app" / "reid" / "weights" / "demo_resnet36.pt"


def _overrides(archive, db: Path, reid: str) -> dict:
    overrides = {
        "output": {"database": str(db), "zones": str(archive.zones)},
        "detector": {"detections_dir": str(archive.detections)},
    }
    if reid != "none":
        overrides["tracker"] = {"reid": reid, "reid_weights": str(DEMO_EMBEDDER)}
    return overrides


def _local_run(archive, db: Path, scale: ScaleConfig, reid: str) -> float:
    overrides = _overrides(archive, db, reid)
    started = time.perf_counter()
    config = replace(load_job(None, overrides), scale=scale)
    report = process_videos(config, [archive.videos], ["bench"], progress=False)
    wall = time.perf_counter() - started
    assert report.exit_code == 0, [o.error for o in report.outcomes if o.error]
    return wall


def _ray_run(archive, root: Path, reid: str) -> float:
    spec = {
        "videos": str(archive.videos),
        "zones": str(archive.zones),
        "detections": str(archive.detections),
        "overrides": _overrides(archive, root / "ray.duckdb", reid),
        "scenarios": {"ray": {"db": str(root / "ray.duckdb"), "staging": str(root / "staging")}},
    }
    (root / "spec.json").write_text(json.dumps(spec))
    command = f"ip link set lo up && exec {sys.executable} {SESSION} {root / 'spec.json'} {root / 'ray.json'}"
    subprocess.run(["unshare", "--net", "--", "sh", "-c", command], check=True, capture_output=True, timeout=1800)
    scenario = json.loads((root / "ray.json").read_text())["scenarios"]["ray"]
    assert scenario["exit_code"] == 0, scenario["outcomes"]
    return scenario["wall_s"]


def _same(db: Path, reference: dict, mode: str) -> None:
    differing = sorted(name for name, value in snapshot(db).items() if reference.get(name) != value)
    if differing:
        raise AssertionError(f"{mode} stored other rows than the serial run in {', '.join(differing)}")


def ingest_rate(root: Path, n_points: int, n_tracks: int = 2000) -> dict:
    """Rows per second of the driver's shard ingest: read the Parquet shard, store it in one transaction."""
    rng = np.random.default_rng(0)
    sha = "ab" * 32
    record = Video(
        path=Path("/bench.mp4"),
        video_id=video_id_for(sha),
        camera_id="bench",
        sha256=sha,
        size_bytes=1,
        recorded_at=__import__("datetime").datetime(2026, 1, 1),
        start_source="filename",
        model_sha256="m" * 64,
        config_hash="c" * 64,
        fps=10.0,
        frame_count=n_points,
        width=1920,
        height=1080,
        frames_decoded=n_points,
    )
    track_id = np.sort(rng.integers(0, n_tracks, n_points))
    points = TrackPoints(
        track_id=track_id,
        frame=np.arange(n_points),
        t_seconds=np.arange(n_points) / 10.0,
        xyxy=rng.uniform(0, 1000, (n_points, 4)).astype(np.float32),
        conf=rng.uniform(0.5, 1, n_points).astype(np.float32),
        cls=rng.integers(0, 4, n_points),
    )
    ids = np.unique(track_id)
    summary = TrackSummary(
        track_id=ids,
        cls=np.zeros(len(ids), np.int64),
        first_frame=ids,
        last_frame=ids + 1,
        first_t=ids / 10.0,
        last_t=ids / 10.0 + 0.1,
        n_points=np.ones(len(ids), np.int64),
        mean_conf=np.ones(len(ids), np.float32),
    )
    tables = result_tables(record, summary, points, {})
    started = time.perf_counter()
    write_shard(str(root / "ingest-staging"), record, tables)
    write_s = time.perf_counter() - started
    db = Database(root / "ingest.duckdb")
    db.ensure_schema()
    run_id = db.run(manifest.begin_run, ["bench"], "{}", "bench")
    started = time.perf_counter()
    shard, shard_tables = read_shard(str(root / "ingest-staging"), record)
    read_s = time.perf_counter() - started
    db.run(results.write_video_tables, record, shard_tables, run_id)
    total_s = time.perf_counter() - started
    rows = sum(shard.rows.values())
    return {"rows": rows, "shard_write_s": write_s, "read_s": read_s, "ingest_s": total_s, "rows_per_s": rows / total_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=int, default=12)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--ingest-points", type=int, default=1_000_000)
    parser.add_argument("--no-ray", action="store_true")
    parser.add_argument(
        "--reid",
        choices=["none", "resnet36"],
        default="none",
        help="resnet36: the demo appearance model in the tracker (torch work in every worker)",
    )
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--keep", action="store_true", help="Keep the scratch folder (printed) for inspection.")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="scale_out_"))
    try:
        half = args.clips // 2
        archive = make_archive(root / "archive", {"camA": half, "camB": args.clips - half}, args.duration, seed=100)
        walls = {"serial": _local_run(archive, root / "serial.duckdb", ScaleConfig(), args.reid)}
        walls["workers2"] = _local_run(archive, root / "w2.duckdb", ScaleConfig(workers=2), args.reid)
        reference = snapshot(root / "serial.duckdb")
        _same(root / "w2.duckdb", reference, "--workers 2")
        if not args.no_ray:
            walls["ray"] = _ray_run(archive, root, args.reid)
            _same(root / "ray.duckdb", reference, "--executor ray")
        ingest = ingest_rate(root, args.ingest_points)
        result = {
            "clips": args.clips,
            "clip_s": args.duration,
            "modes": {
                m: {"wall_s": w, "videos_per_hour": args.clips * 3600 / w, "speed_up": walls["serial"] / w}
                for m, w in walls.items()
            },
            "ingest": ingest,
        }
        if args.json:
            print(json.dumps(result, indent=2))
            return
        print(f"{args.clips} clips of {args.duration:g} s, --detections, --reid {args.reid}, on this machine")
        for mode, r in result["modes"].items():
            print(f"  {mode:<9} {r['wall_s']:7.1f} s  {r['videos_per_hour']:8.0f} videos/h  x{r['speed_up']:.2f}")
        print(
            f"  shard ingest: {ingest['rows']:,} rows in {ingest['ingest_s']:.2f} s "
            f"({ingest['rows_per_s']:,.0f} rows/s; Parquet read {ingest['read_s']:.2f} s, "
            f"shard write by the worker {ingest['shard_write_s']:.2f} s)"
        )
    finally:
        if args.keep:
            print(f"scratch folder kept: {root}", file=sys.stderr)
        else:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
