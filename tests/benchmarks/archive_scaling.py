"""How one DuckDB archive grows: bytes per million track points, landing throughput and the engineers' queries at
1, 10 and 100 camera-days of synthetic trajectories at 10 fps (issue 29).

    python tests/benchmarks/archive_scaling.py                         # 1 and 3 camera-days (~2 min)
    nice -n 10 python tests/benchmarks/archive_scaling.py --sizes 1,10,100 --explain

Generation (vectorised numpy, no video): each camera-day is 24 hourly videos of a 1920 x 1080 camera at 10 fps
with two count lines and an origin and a destination zone. Vehicles arrive as a Poisson process following a
two-peak daily profile (``--vehicles-per-day``, 20,000 by default: a busy urban arterial), each visible for a
log-normal 6 s (1.5-40 s), driving east or west along its lane, of class car 82 %, van 7 %, truck 5 %, bus 3 %,
motorcycle 2 %, unknown 1 %; 15 % more tracks are short spurious ones (0.3-2 s, no event). Every vehicle crosses
the main line (and 40 % the side line) with a speed, visits its origin and destination zones, makes one movement
and has a track speed; 3 % of points are interpolated. The rows are those the job writes: the store's own
Arrow conversion (:func:`app.store.results.result_tables`), landed like ``process`` ingests a result shard:
claim (:func:`app.store.manifest.claim_video`), then :func:`app.store.results.write_video_tables` in one
transaction per video, and the camera's zones by :func:`app.job.cameras.store_camera`.

The archive grows in one file: it is landed up to each size in turn (camera-days in (day, camera) order over
``--cameras`` cameras, as a nightly run lands them), and at each size the file is checkpointed and measured:

- bytes per million points: the whole file (tracks and events included) / track points in millions;
- landing: track points per wall second, and per CPU second of this process (DuckDB's threads included: the
  figure other processes on a shared machine move least), of the size's last camera-day, landed exactly as
  ``process`` lands videos (claim, then write: two transactions, two connections per hourly video; generation
  not counted). The camera-days before it are filled through the same ``write_video_tables``, one transaction
  per camera-day;
- queries through :class:`app.store.database.Database` (a fresh connection each, as the CLI): the 15-minute
  flows of one camera for its latest day (``report_queries.flow_counts``, read through ``counted_crossings``),
  the same rows as ``flow_counts`` asked for them before migration 0009 (``flows(bucket)`` filtered on
  ``interval_start``), a month's speed percentiles of that camera (``speed_stats``: 30 days ending with that
  day), and the HTML flows report of that camera-day (``app.report.write_html(kind="flows")``, plot and table
  included). They alternate within ``--repeats`` rounds; first and median wall and median CPU are printed.

``--explain`` prints DuckDB's EXPLAIN ANALYZE of the flows query at the largest size. ``--prune-half`` ends by
timing ``db prune`` of the older half of the days and the file size after it. Databases go under ``--workdir``
(default: a temporary folder) and are deleted at the end unless ``--keep``. Each hourly video is built and
landed alone, so memory stays at one video's rows (~20 MiB) whatever the size.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pyarrow as pa
import sqlalchemy as sa

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from bench_env import cpu_banner  # noqa: E402

from app.analytics.zones import CameraZones  # noqa: E402
from app.camera_file import parse_zones  # noqa: E402
from app.job.cameras import store_camera  # noqa: E402
from app.store import manifest, report_queries, results  # noqa: E402
from app.store.database import Database  # noqa: E402
from app.values import TrackPoints, TrackSummary, Video, video_id_for  # noqa: E402  # noqa: E402

FPS = 10.0
WIDTH, HEIGHT = 1920, 1080
FIRST_DAY = datetime(2026, 3, 1)
CLASS_P = {0: 0.82, 3: 0.07, 2: 0.05, 1: 0.03, 4: 0.02, -1: 0.01}  # car, van, truck, bus, motorcycle, unknown
BOX_WH = {0: (90, 60), 1: (260, 130), 2: (210, 115), 3: (115, 78), 4: (40, 52), -1: (70, 50)}
HOURLY = np.array([1, 0.6, 0.4, 0.4, 0.6, 1.5, 4, 7.5, 8, 6, 5, 5, 5.5, 5.5, 5.5, 6, 7, 8, 7.5, 5.5, 4, 3, 2.2, 1.5])
HOURLY = HOURLY / HOURLY.sum()


def camera_zones(camera: str) -> CameraZones:
    """A camera file like a real one: a main and a side count line, an origin and a destination polygon."""
    return parse_zones({
        "camera": camera, "frame_size": [WIDTH, HEIGHT],
        "lines": [
            {"id": "main_road", "points": [[960, 300], [960, 1080]], "directions": ["eastbound", "westbound"]},
            {"id": "side_road", "points": [[1500, 300], [1500, 1080]], "directions": ["eastbound", "westbound"]},
        ],
        "polygons": [
            {"id": "west", "points": [[0, 300], [300, 300], [300, 1080], [0, 1080]],
             "roles": ["origin", "destination"]},
            {"id": "east", "points": [[1620, 300], [1920, 300], [1920, 1080], [1620, 1080]],
             "roles": ["origin", "destination"]},
        ],
    }, f"<{camera}>")  # fmt: skip


@dataclass(frozen=True)
class SyntheticVideo:
    record: Video
    summary: TrackSummary
    points: TrackPoints
    events: dict[str, pa.Table]


def _within(counts: np.ndarray) -> np.ndarray:
    """For run lengths (K,), the index 0..n-1 of each element within its run: (sum(counts),)."""
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    return np.arange(int(counts.sum())) - starts


def synthetic_video(camera: str, start: datetime, vehicles_per_day: float, seed: int) -> SyntheticVideo:
    """One hour of one camera: tracks, points and events as the job would store them (see the module docstring)."""
    rng = np.random.default_rng(seed)
    frames_in_video = int(3600 * FPS)
    n_vehicles = int(rng.poisson(vehicles_per_day * HOURLY[start.hour]))
    n_spurious = int(rng.poisson(0.15 * n_vehicles))
    k = n_vehicles + n_spurious
    vehicle = np.arange(k) < n_vehicles
    duration = np.where(vehicle, np.clip(rng.lognormal(np.log(6.0), 0.5, k), 1.5, 40.0), rng.uniform(0.3, 2.0, k))
    first = rng.integers(0, frames_in_video - 15, k)
    order = np.argsort(first, kind="stable")  # the tracker numbers tracks as they are born
    first, duration, vehicle = first[order], duration[order], vehicle[order]
    n_points = np.minimum(np.maximum(np.rint(duration * FPS).astype(np.int64), 3), frames_in_video - first)
    cls = rng.choice(list(CLASS_P), size=k, p=list(CLASS_P.values())).astype(np.int64)
    eastbound = rng.random(k) < 0.5
    lane_y = np.where(eastbound, 760.0, 560.0) + rng.normal(0, 25, k)
    inside = rng.uniform(0, WIDTH, k) * (1 - 2 * eastbound)  # spurious tracks start anywhere on their lane
    x_start = np.where(eastbound, -80.0, WIDTH + 80.0) + np.where(vehicle, 0.0, inside)
    span = np.where(vehicle, WIDTH + 160.0, rng.uniform(60, 240, k)) * np.where(eastbound, 1.0, -1.0)
    track_id = np.arange(1, k + 1, dtype=np.int64)

    idx = _within(n_points)
    per = np.repeat(np.arange(k), n_points)
    frac = idx / np.maximum(n_points[per] - 1, 1)
    cx = x_start[per] + span[per] * frac + rng.normal(0, 2.0, len(idx))
    bottom = lane_y[per] + 30 * (frac - 0.5) + rng.normal(0, 1.5, len(idx))
    wh = np.array([BOX_WH[c] for c in cls], np.float64)[per] * (0.7 + 0.5 * bottom[:, None] / HEIGHT)
    xyxy = np.stack([cx - wh[:, 0] / 2, bottom - wh[:, 1], cx + wh[:, 0] / 2, bottom], axis=1).astype(np.float32)
    frame = first[per] + idx
    conf = np.clip(rng.normal(0.72, 0.12, len(idx)), 0.3, 0.99).astype(np.float32)
    interpolated = rng.random(len(idx)) < 0.03
    points = TrackPoints(track_id[per], frame, frame / FPS, xyxy, conf, cls[per], interpolated)
    mean_conf = (np.add.reduceat(conf.astype(np.float64), np.cumsum(n_points) - n_points) / n_points).astype(np.float32)
    last = first + n_points - 1
    summary = TrackSummary(track_id, cls, first, last, first / FPS, last / FPS, n_points, mean_conf)

    v = np.flatnonzero(vehicle)
    direction = np.where(eastbound[v], "eastbound", "westbound")
    speed = np.clip(rng.normal(46, 9, len(v)), 8, 110)
    cross_frac = np.where(eastbound[v], 1040 / (WIDTH + 160), 1120 / (WIDTH + 160))
    cross_frame = first[v] + np.rint(cross_frac * (n_points[v] - 1)).astype(np.int64)
    side = rng.random(len(v)) < 0.4
    side_frac = np.where(eastbound[v], 1580 / (WIDTH + 160), 500 / (WIDTH + 160))
    side_frame = first[v][side] + np.rint(side_frac[side] * (n_points[v][side] - 1)).astype(np.int64)
    crossings = pa.table({
        "track_id": np.concatenate([track_id[v], track_id[v][side]]),
        "line_id": ["main_road"] * len(v) + ["side_road"] * int(side.sum()),
        "direction": np.concatenate([direction, direction[side]]).tolist(),
        "frame": np.concatenate([cross_frame, side_frame]),
        "ts": np.concatenate([cross_frame, side_frame]) / FPS,
        "class": np.concatenate([cls[v], cls[v][side]]),
        "speed_kmh": np.concatenate([speed, speed[side] + rng.normal(0, 2, int(side.sum()))]),
    })  # fmt: skip
    origin = np.where(eastbound[v], "west", "east")
    destination = np.where(eastbound[v], "east", "west")
    enter_o, exit_d = first[v] / FPS, last[v] / FPS
    in_zone = 0.16 * (n_points[v] - 1) / FPS
    truncated = last[v] == frames_in_video - 1
    visits = pa.table({
        "track_id": np.concatenate([track_id[v], track_id[v]]),
        "zone_id": np.concatenate([origin, destination]).tolist(),
        "enter_ts": np.concatenate([enter_o, exit_d - in_zone]),
        "exit_ts": np.concatenate([enter_o + in_zone, exit_d]),
        "dwell_s": np.concatenate([in_zone, in_zone]),
        "truncated": np.concatenate([np.zeros(len(v), bool), truncated]),
        "class": np.concatenate([cls[v], cls[v]]),
    })  # fmt: skip
    movements = pa.table({
        "track_id": track_id[v], "from_zone": origin.tolist(), "to_zone": destination.tolist(),
        "start_ts": enter_o, "end_ts": exit_d, "class": cls[v],
    })  # fmt: skip
    seconds = (n_points[v] - 1) / FPS
    speeds = pa.table({
        "track_id": track_id[v], "class": cls[v], "mean_speed_kmh": speed,
        "distance_m": speed / 3.6 * seconds, "duration_s": seconds,
    })  # fmt: skip
    name = f"{camera}_{start:%Y%m%dT%H%M%S}.mp4"
    sha256 = hashlib.sha256(name.encode()).hexdigest()
    record = Video(
        video_id=video_id_for(sha256), camera_id=camera, path=f"/archive/{camera}/{name}", sha256=sha256,
        size_bytes=600_000_000, recorded_at=start, start_source="filename", model_sha256="synthetic",
        config_hash="synthetic", fps=FPS, frame_count=frames_in_video, width=WIDTH, height=HEIGHT,
        frames_decoded=frames_in_video, owner_pid=os.getpid(), owner_host="archive-benchmark",
    )  # fmt: skip
    events = {"line_crossings": crossings, "zone_visits": visits, "movements": movements, "track_speeds": speeds}
    return SyntheticVideo(record, summary, points, events)


def camera_day(index: int, cameras: int) -> tuple[str, datetime]:
    """The index-th camera-day of the archive: days in order, every camera each day."""
    return f"cam{index % cameras:03d}", FIRST_DAY + timedelta(days=index // cameras)


def camera_day_videos(index: int, args: argparse.Namespace):
    """The 24 hourly videos of the index-th camera-day, generated one at a time."""
    camera, day = camera_day(index, args.cameras)
    for hour in range(24):
        yield synthetic_video(camera, day + timedelta(hours=hour), args.vehicles_per_day, seed=index * 24 + hour)


def write_video(connection, run_id: int, video: SyntheticVideo) -> None:
    """Replace a video's rows as the job's ingest does (:func:`app.store.results.write_video_tables`)."""
    tables = results.result_tables(video.record, video.summary, video.points, video.events)
    results.write_video_tables(connection, video.record, tables, run_id)


def land(db: Database, run_id: int, video: SyntheticVideo) -> None:
    """What ``process`` does with a finished video: claim it in one transaction, store its rows in the next."""
    db.run(manifest.claim_video, video.record, run_id, False, lambda *a: True)
    db.run(write_video, run_id, video)


def file_bytes(path: Path) -> int:
    wal = path.with_name(path.name + ".wal")
    return path.stat().st_size + (wal.stat().st_size if wal.exists() else 0)


def measure_queries(db: Database, camera: str, day: datetime, out: Path, repeats: int) -> dict[str, dict]:
    """Each query's first and median wall seconds and median CPU seconds (all threads) over ``repeats`` rounds;
    the queries alternate within each round, so load from other processes falls on all of them alike."""
    from app.report import write_html

    next_day = day + timedelta(days=1)
    month = next_day - timedelta(days=30)
    queries = {
        "flows 15 min, 1 camera-day": lambda: db.run(report_queries.flow_counts, 15, camera, day, next_day),
        "same, flows(bucket) filtered": lambda: db.run(flows_filtered, camera, day, next_day),
        "speed percentiles, 30 days": lambda: db.run(report_queries.speed_stats, camera, month, next_day),
        "HTML flows report, 1 day": lambda: write_html(db, out, kind="flows", camera=camera, start=day.isoformat(),
                                                       end=(next_day - timedelta(microseconds=1)).isoformat()),
    }  # fmt: skip
    wall: dict[str, list[float]] = {name: [] for name in queries}
    cpu: dict[str, list[float]] = {name: [] for name in queries}
    for _ in range(repeats):
        for name, work in queries.items():
            started, cpu_started = time.perf_counter(), time.process_time()
            work()
            wall[name].append(time.perf_counter() - started)
            cpu[name].append(time.process_time() - cpu_started)
    return {name: {"first_s": wall[name][0], "median_s": statistics.median(wall[name]),
                   "cpu_median_s": statistics.median(cpu[name])} for name in queries}  # fmt: skip


FLOWS_FILTERED = """SELECT * FROM flows(to_minutes(15)) AS f
    WHERE f.camera_id = ? AND f.interval_start >= ? AND f.interval_start < ?
    ORDER BY camera_id, line_id, direction, interval_start, class"""
"""The flows of one camera and period as ``flow_counts`` asked for them before migration 0009."""

FLOWS_IN = """SELECT * FROM flows_in(to_minutes(15), ?, ?) AS f WHERE f.camera_id = ?
    ORDER BY camera_id, line_id, direction, interval_start, class"""


def flows_filtered(connection, camera: str, start: datetime, end: datetime) -> list[tuple]:
    return connection.connection.driver_connection.execute(FLOWS_FILTERED, [camera, start, end]).fetchall()


def explain_flows(db: Database, camera: str, day: datetime) -> str:
    """EXPLAIN ANALYZE of the flows of one camera-day, as ``flow_counts`` reads them and as it did before 0009
    (whose rows must be the same)."""
    end = day + timedelta(days=1)
    with db.transaction() as connection:
        raw = connection.connection.driver_connection
        if raw.execute(FLOWS_IN, [day, end, camera]).fetchall() != flows_filtered(connection, camera, day, end):
            raise SystemExit("flows_in and flows(bucket) filtered disagree")
        plans = [raw.execute("EXPLAIN ANALYZE " + FLOWS_IN, [day, end, camera]).fetchall()[0][1],
                 raw.execute("EXPLAIN ANALYZE " + FLOWS_FILTERED, [camera, day, end]).fetchall()[0][1]]  # fmt: skip
    return "\n".join(f"{name}:\n" + _plan_summary(plan) for name, plan in zip(
        ("flows_in (flow_counts)", "flows(bucket) filtered (before 0009)"), plans))  # fmt: skip


def _plan_summary(plan: str) -> str:
    """The lines of a DuckDB plan that say what was read: total time, tables, row groups scanned, filters."""
    keep = ("Total Time", "Table:", "Row Groups", "Filters:", "ts>=", "ts<")
    cells = [cell.strip(" │┃") for line in plan.splitlines() for cell in line.split("│")]
    return "\n".join(f"  {cell}" for cell in cells if any(k in cell for k in keep))


def counts(db: Database) -> dict[str, int]:
    with db.transaction() as connection:
        return {t: connection.execute(sa.text(f"SELECT count(*) FROM {t}")).scalar_one()
                for t in ("videos", "tracks", "track_points", "line_crossings")}  # fmt: skip


def checkpoint(db: Database) -> None:
    with db.transaction() as connection:
        connection.execute(sa.text("CHECKPOINT"))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--sizes", default="1,3", help="Camera-days to measure at, ascending (default 1,3).")
    parser.add_argument("--cameras", type=int, default=3, help="Cameras the camera-days are spread over.")
    parser.add_argument("--vehicles-per-day", type=float, default=20_000.0, help="Vehicles per camera per day.")
    parser.add_argument("--repeats", type=int, default=3, help="Runs of each query (first and median printed).")
    parser.add_argument("--workdir", type=Path, help="Folder for the database (default: a temporary one).")
    parser.add_argument("--keep", action="store_true", help="Keep the database.")
    parser.add_argument("--explain", action="store_true", help="EXPLAIN ANALYZE the flows query at the largest size.")
    parser.add_argument("--prune-half", action="store_true", help="End with `db prune` of the older half of the days.")
    parser.add_argument("--json", type=Path, help="Also write the figures to this JSON file.")
    parser.add_argument(
        "--parquet",
        action="store_true",
        help="With --queries-on: also export the archive to Parquet shards and time flows on them.",
    )
    parser.add_argument(
        "--queries-on",
        type=Path,
        metavar="DB",
        help="Only time the queries (and --explain) on an archive a --keep run left.",
    )
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    if sizes != sorted(sizes) or sizes[0] < 1:
        parser.error("--sizes must be ascending positive camera-day counts")

    print(cpu_banner(), flush=True)
    if args.queries_on is not None:
        queries_on(Database(args.queries_on), args)
        return
    print(f"{args.vehicles_per_day:,.0f} vehicles per camera-day, {args.cameras} cameras, {FPS:g} fps, "
          f"sizes {sizes} camera-days", flush=True)  # fmt: skip
    if args.workdir is not None:
        args.workdir.mkdir(parents=True, exist_ok=True)
    root = Path(tempfile.mkdtemp(prefix="archive-scaling-", dir=args.workdir))
    db = Database(root / "archive.duckdb")
    rows, landed = [], 0
    try:
        db.ensure_schema()
        run_id = db.run(manifest.begin_run, sys.argv, "{}", "archive-benchmark")
        for c in range(args.cameras):
            camera, _ = camera_day(c, args.cameras)
            store_camera(db, camera, WIDTH, HEIGHT, camera_zones(camera))
        for size in sizes:
            while landed < size - 1:  # filled a camera-day per transaction: the same rows, fewer commits
                with db.transaction() as connection:
                    for video in camera_day_videos(landed, args):
                        write_video(connection, run_id, video)
                landed += 1
            checkpoint(db)
            points_before = counts(db)["track_points"]
            land_s = land_cpu_s = 0.0
            for video in camera_day_videos(landed, args):  # the last camera-day exactly as `process` lands it
                started, cpu_started = time.perf_counter(), time.process_time()
                land(db, run_id, video)
                land_s += time.perf_counter() - started
                land_cpu_s += time.process_time() - cpu_started
            landed += 1
            checkpoint(db)
            n = counts(db)
            camera, day = camera_day(size - 1, args.cameras)
            queries = measure_queries(db, camera, day, root / "flows.html", args.repeats)
            row = {
                "camera_days": size, **n, "db_bytes": file_bytes(db.path),
                "bytes_per_million_points": file_bytes(db.path) / (n["track_points"] / 1e6),
                "landing_points_per_s": (n["track_points"] - points_before) / land_s,
                "landing_points_per_cpu_s": (n["track_points"] - points_before) / land_cpu_s,
                "queries": queries,
                "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            }  # fmt: skip
            rows.append(row)
            print(f"\n{size} camera-days: {n['videos']:,} videos, {n['tracks']:,} tracks, "
                  f"{n['track_points']:,} points, {n['line_crossings']:,} crossings; "
                  f"file {row['db_bytes'] / 2**20:,.0f} MiB "
                  f"= {row['bytes_per_million_points'] / 2**20:.1f} MiB per million points; landing "
                  f"{row['landing_points_per_s'] / 1e6:.2f} M points/s ({row['landing_points_per_cpu_s'] / 1e6:.2f} "
                  "per CPU-s); "
                  f"peak RSS {row['max_rss_mib']:.0f} MiB", flush=True)  # fmt: skip
            print_queries(queries)
        if args.explain:
            camera, day = camera_day(sizes[-1] - 1, args.cameras)
            print("\nEXPLAIN ANALYZE flows(15 min), one camera-day, largest size:\n" + explain_flows(db, camera, day))
        if args.prune_half:
            prune_half(db, sizes[-1], args.cameras, rows)
        print("\n" + table(rows))
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1, default=str))
    finally:
        if args.keep:
            print(f"kept {root}")
        else:
            shutil.rmtree(root, ignore_errors=True)


def queries_on(db: Database, args: argparse.Namespace) -> None:
    """The queries of the newest camera-day of an existing archive, with its counts and size."""
    db.ensure_schema()
    with db.transaction() as connection:
        camera, recorded = connection.execute(
            sa.text("SELECT camera_id, recorded_at FROM videos ORDER BY recorded_at DESC, camera_id DESC LIMIT 1")
        ).one()
    day = datetime(recorded.year, recorded.month, recorded.day)
    n = counts(db)
    print(f"{db.path}: {n['videos']:,} videos ({n['videos'] / 24:.0f} camera-days), {n['track_points']:,} points, "
          f"{n['line_crossings']:,} crossings, {file_bytes(db.path) / 2**20:,.0f} MiB; camera {camera}, {day:%Y-%m-%d}",
          flush=True)  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="archive-queries-") as out:
        print_queries(measure_queries(db, camera, day, Path(out) / "flows.html", args.repeats))
    if args.explain:
        print("\nEXPLAIN ANALYZE flows(15 min), one camera-day:\n" + explain_flows(db, camera, day))
    if args.parquet:
        parquet_comparison(db, camera, day, args.repeats)


def parquet_comparison(db: Database, camera: str, day: datetime, repeats: int) -> None:
    """The archive as Parquet shards (zstd) partitioned by camera and day, as DuckDB would read them past one
    file: bytes per million points (of one camera-day), and the 15-minute flows of one camera-day read from the
    shards of every day's crossings (reviews are not applied here)."""
    with tempfile.TemporaryDirectory(prefix="archive-parquet-", dir=db.path.parent) as out, \
            db.transaction() as connection:  # fmt: skip
        raw = connection.connection.driver_connection
        # the points of one camera-day (their bytes per row are the archive's), the crossings of all of them
        for table, where in (("track_points", f"v.camera_id = '{camera}' AND CAST(v.recorded_at AS DATE) = ?"),
                             ("line_crossings", "? IS NOT NULL")):  # fmt: skip
            started = time.perf_counter()
            rows = raw.execute(
                f"""COPY (SELECT t.*, v.camera_id, CAST(v.recorded_at AS DATE) AS day
                                   FROM {table} AS t JOIN videos AS v USING (video_id) WHERE {where})
                                   TO '{out}/{table}' (FORMAT parquet, COMPRESSION zstd,
                                                       PARTITION_BY (camera_id, day))""",
                [day.date()],
            ).fetchone()[0]
            seconds = time.perf_counter() - started
            size = sum(f.stat().st_size for f in Path(out, table).rglob("*.parquet"))
            files = len(list(Path(out, table).rglob("*.parquet")))
            print(f"parquet {table}: {files} files, {size / 2**20:,.0f} MiB = {size / (rows / 1e6) / 2**20:.1f} MiB "
                  f"per million rows (export {seconds:.0f} s)", flush=True)  # fmt: skip
        sql = f"""SELECT camera_id, line_id, direction, class, time_bucket(INTERVAL 15 MINUTE, ts) AS interval_start,
                         count(*) AS vehicles
                  FROM read_parquet('{out}/line_crossings/*/*/*.parquet', hive_partitioning = true)
                  WHERE camera_id = ? AND day = ? GROUP BY ALL ORDER BY ALL"""
        times = []
        for _ in range(repeats):
            started = time.perf_counter()
            raw.execute(sql, [camera, day.date()]).fetchall()
            times.append(time.perf_counter() - started)
        median = statistics.median(times)
        print(f"flows 15 min, 1 camera-day, from the Parquet shards: median {median:.3f} s", flush=True)


def prune_half(db: Database, size: int, cameras: int, rows: list[dict]) -> None:
    from app.store.prune import prune_points

    cutoff = FIRST_DAY + timedelta(days=max(1, size // cameras // 2))
    before = file_bytes(db.path)
    started = time.perf_counter()
    with db.transaction() as connection:
        pruned = prune_points(connection, cutoff)
    seconds = time.perf_counter() - started
    checkpoint(db)
    rows[-1]["prune"] = {"before": str(cutoff), "videos": pruned.videos, "points": pruned.points, "seconds": seconds,
                         "bytes_before": before, "bytes_after": file_bytes(db.path)}  # fmt: skip
    print(f"\nprune before {cutoff:%Y-%m-%d}: {pruned.points:,} points of {pruned.videos} videos in {seconds:.1f} s; "
          f"file {before / 2**20:,.0f} -> {file_bytes(db.path) / 2**20:,.0f} MiB", flush=True)  # fmt: skip


def print_queries(queries: dict[str, dict]) -> None:
    for name, q in queries.items():
        print(f"  {name:<30} first {q['first_s']:7.3f} s   median {q['median_s']:7.3f} s   "
              f"CPU {q['cpu_median_s']:7.3f} s", flush=True)  # fmt: skip


def table(rows: list[dict]) -> str:
    names = list(rows[0]["queries"])
    head = "| camera-days | track points | file MiB | MiB / M points | landing M points/s (per CPU-s) | " + " | ".join(
        f"{name}: wall (CPU) s" for name in names) + " |"  # fmt: skip
    lines = [head, "|" + "---|" * (5 + len(names))]
    for r in rows:
        lines.append(
            f"| {r['camera_days']} | {r['track_points'] / 1e6:,.1f} M | {r['db_bytes'] / 2**20:,.0f} | "
            f"{r['bytes_per_million_points'] / 2**20:.1f} | {r['landing_points_per_s'] / 1e6:.2f} "
            f"({r['landing_points_per_cpu_s'] / 1e6:.2f}) | "
            + " | ".join(f"{r['queries'][q]['median_s']:.2f} ({r['queries'][q]['cpu_median_s']:.2f})" for q in names)
            + " |"
        )  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    main()
