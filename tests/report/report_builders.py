"""A small traffic database with hand-built events whose reports can be worked out by hand.

Camera ``c010`` has one two-hour video (07:00 to 09:00 on 2024-05-06) with crossings of ``main_road`` (see
:data:`CROSSINGS`), zone visits and movements; camera ``c020`` a one-hour video (07:00 to 08:00) with one crossing,
so that camera filters have something to leave out.
"""

from __future__ import annotations

import hashlib
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pyarrow as pa

from app.analytics.zones import CameraZones
from app.camera_file import parse_zones, zone_rows, zones_hash
from app.job.event_rows import event_tables
from app.store import Database, cameras, manifest, results
from app.values import TrackPoints, TrackSummary, Video, video_id_for

DAY = datetime(2024, 5, 6)
START = DAY.replace(hour=7)

ZONES = {
    "camera": "c010",
    "frame_size": [640, 360],
    "lines": [
        {"id": "main_road", "points": [[20, 200], [620, 200]], "directions": ["southbound", "northbound"]},
    ],
    "polygons": [
        {
            "id": "car_park",
            "points": [[400, 250], [600, 250], [600, 350], [400, 350]],
            "roles": ["dwell", "origin", "destination"],
        },
        {"id": "north", "points": [[0, 0], [200, 0], [200, 60], [0, 60]], "roles": ["origin"]},
        {"id": "south", "points": [[0, 300], [200, 300], [200, 360], [0, 360]], "roles": ["destination"]},
    ],
}

CROSSINGS: list[tuple[str, int, str]] = [
    # (direction, minutes after 07:00, class)
    ("southbound", 2, "car"),
    ("southbound", 5, "car"),
    ("southbound", 10, "bus"),  # 07:00  3
    ("southbound", 20, "truck"),  # 07:15  1
    # 07:30 none southbound
    ("southbound", 50, "van"),
    ("southbound", 55, "car"),  # 07:45  2
    ("southbound", 61, "car"),
    ("southbound", 63, "car"),
    ("southbound", 67, "car"),
    ("southbound", 74, "car"),  # 08:00  4
    ("southbound", 76, "car"),
    ("southbound", 88, "car"),  # 08:15  2
    ("southbound", 91, "car"),
    ("southbound", 95, "unknown"),  # 08:30  2
    # 08:45 none
    ("northbound", 40, "car"),
    ("northbound", 80, "bus"),
]
CROSSING_SPEEDS: list[float | None] = [
    # km/h of each crossing above, in order; the car crossing at 07:40 has no speed (no usable points)
    30.0,
    40.0,
    50.0,
    45.0,
    35.0,
    55.0,
    60.0,
    52.0,
    48.0,
    44.0,
    58.0,
    62.0,
    41.0,
    39.0,
    None,
    33.0,
]
SOUTHBOUND_15MIN = [3, 1, 0, 2, 4, 2, 2, 0]
"""Southbound totals per quarter hour from 07:00 to 08:45."""

DWELL: list[tuple[str, float, bool]] = [
    # (class, dwell_s, truncated)
    ("car", 10.0, False),
    ("car", 20.0, False),
    ("car", 30.0, False),
    ("car", 40.0, False),
    ("car", 100.0, True),
    ("bus", 60.0, False),
]
MOVEMENTS: list[tuple[str, str, str]] = [
    ("north", "car_park", "car"),
    ("north", "car_park", "car"),
    ("north", "car_park", "car"),
    ("north", "south", "car"),
    ("north", "south", "car"),
    ("north", "south", "bus"),
]


def at(minutes: float) -> datetime:
    """The time ``minutes`` after :data:`START`."""
    return START + timedelta(minutes=minutes)


def camera_zones() -> CameraZones:
    return parse_zones(ZONES, "test zones")


def video_record(
    name: str,
    camera: str,
    recorded_at: datetime,
    seconds: float,
    path: str | None = None,
    fps: float = 10.0,
    width: int = 640,
    height: int = 360,
    sha256: str | None = None,
) -> Video:
    """A video whose sha256 derives from ``name`` (unless given), ``seconds`` long at ``fps``."""
    sha256 = sha256 or hashlib.sha256(name.encode()).hexdigest()
    return Video(
        video_id=video_id_for(sha256),
        camera_id=camera,
        path=path or f"/videos/{name}",
        sha256=sha256,
        size_bytes=1,
        recorded_at=recorded_at,
        start_source="filename",
        fps=fps,
        frame_count=int(round(seconds * fps)),
        width=width,
        height=height,
    )


def tracks_moving_down(n: int, t0_s: float = 0.0, fps: float = 10.0) -> tuple[TrackSummary, TrackPoints]:
    """``n`` cars driving straight down the image at x = 100, 150, ..., 20 points each."""
    parts = []
    for k in range(n):
        frames = np.arange(20, dtype=np.int64) + k * 5
        y = np.linspace(50, 330, 20)
        x = 100.0 + 50 * k
        xyxy = np.stack([np.full(20, x - 15), y - 25, np.full(20, x + 15), y], axis=1).astype(np.float32)
        parts.append(
            TrackPoints(
                np.full(20, k + 1, np.int64),
                frames,
                t0_s + frames / fps,
                xyxy,
                np.full(20, 0.9, np.float32),
                np.zeros(20, np.int64),
            )
        )
    points = TrackPoints.concatenate(parts)
    ids = np.arange(1, n + 1, dtype=np.int64)
    first = np.array([p.frame[0] for p in parts], np.int64)
    summary = TrackSummary(
        ids,
        np.zeros(n, np.int64),
        first,
        first + 19,
        first / fps,
        (first + 19) / fps,
        np.full(n, 20, np.int64),
        np.full(n, 0.9, np.float32),
    )
    return summary, points


def _ts(minutes: list[float]) -> pa.Array:
    return pa.array([START + timedelta(minutes=m) for m in minutes], pa.timestamp("us"))


def hand_events() -> dict[str, pa.Table]:
    """The events of camera c010's video, as ``analytics`` hands them to the store."""
    n = len(CROSSINGS)
    crossings = pa.table(
        {
            "track_id": pa.array(range(1, n + 1), pa.int64()),
            "line_id": ["main_road"] * n,
            "direction": [d for d, _, _ in CROSSINGS],
            "frame": pa.array([m * 600 for _, m, _ in CROSSINGS], pa.int64()),
            "ts": _ts([m for _, m, _ in CROSSINGS]),
            "class": [c for _, _, c in CROSSINGS],
            "speed_kmh": pa.array(CROSSING_SPEEDS, pa.float64()),
        }
    )
    enter = [10.0 + 3 * i for i in range(len(DWELL))]
    visits = pa.table(
        {
            "track_id": pa.array(range(100, 100 + len(DWELL)), pa.int64()),
            "zone_id": ["car_park"] * len(DWELL),
            "enter_ts": _ts(enter),
            "exit_ts": pa.array(
                [START + timedelta(minutes=m, seconds=s) for m, (_, s, _) in zip(enter, DWELL)], pa.timestamp("us")
            ),
            "dwell_s": [s for _, s, _ in DWELL],
            "truncated": [t for _, _, t in DWELL],
            "class": [c for c, _, _ in DWELL],
        }
    )
    moves = pa.table(
        {
            "track_id": pa.array(range(200, 200 + len(MOVEMENTS)), pa.int64()),
            "from_zone": [o for o, _, _ in MOVEMENTS],
            "to_zone": [d for _, d, _ in MOVEMENTS],
            "start_ts": _ts([15.0 + i for i in range(len(MOVEMENTS))]),
            "end_ts": _ts([16.0 + i for i in range(len(MOVEMENTS))]),
            "class": [c for _, _, c in MOVEMENTS],
        }
    )
    return {"line_crossings": crossings, "zone_visits": visits, "movements": moves}


def build_database(path: Path) -> Database:
    """The database of the module docstring."""
    db = Database(path, lock_timeout_s=10)
    db.ensure_schema()
    run_id = db.run(manifest.begin_run, ["test"], "{}", "0")
    zones = camera_zones()
    db.run(cameras.upsert_camera, "c010", 640, 360, zones_hash(zones), zone_rows(zones))
    summary, points = tracks_moving_down(3)
    db.run(
        results.write_video_result,
        video_record("c010_a.mp4", "c010", START, 7200.0),
        summary,
        points,
        hand_events(),
        run_id,
    )
    other = {
        "line_crossings": pa.table(
            {
                "track_id": pa.array([1], pa.int64()),
                "line_id": ["bridge"],
                "direction": ["east"],
                "frame": pa.array([10], pa.int64()),
                "ts": _ts([30.0]),
                "class": ["truck"],
                "speed_kmh": pa.array([None], pa.float64()),
            }
        ),
    }
    db.run(
        results.write_video_result,
        video_record("c020_a.mp4", "c020", START, 3600.0),
        *tracks_moving_down(1),
        other,
        run_id,
    )
    db.run(manifest.finish_run, run_id, "ok", 2, 0, 0)
    return db


def scene_result(files, fps: float) -> tuple[TrackSummary, TrackPoints]:
    """The ground truth of a synthetic scene (``render_scene``) as stored tracks: ids and boxes exactly."""
    from app.common.motfile import read_mot

    gt = read_mot(files.gt)
    order = np.lexsort((gt.frame, gt.ids))
    frame = gt.frame[order].astype(np.int64) - 1
    ids = gt.ids[order].astype(np.int64)
    points = TrackPoints(
        ids,
        frame,
        frame / fps,
        gt.xyxy[order].astype(np.float32),
        np.ones(len(ids), np.float32),
        gt.cls[order].astype(np.int64),
    )
    track_ids, first = np.unique(ids, return_index=True)
    last = np.r_[first[1:], len(ids)] - 1
    summary = TrackSummary(
        track_ids,
        points.cls[first],
        frame[first],
        frame[last],
        frame[first] / fps,
        frame[last] / fps,
        (last - first + 1).astype(np.int64),
        np.ones(len(track_ids), np.float32),
    )
    return summary, points


def store_scene(db: Database, files, spec, path: str | None = None) -> Video:
    """Store a synthetic scene's ground-truth tracks and their events as a processed video; returns its record.

    ``path`` records the video under another path (the file moved since), to exercise the content-hash match.
    """
    from app.analytics.events import compute_events
    from app.camera_file import load_zones
    from app.config import AnalyticsConfig
    from app.video.start_time import video_origin

    sha256 = hashlib.sha256(files.video.read_bytes()).hexdigest()
    origin = video_origin(files.video)
    record = video_record(
        files.video.name,
        origin.camera_id,
        origin.recorded_at,
        spec.duration_s,
        path=path or str(files.video),
        fps=spec.fps,
        width=spec.width,
        height=spec.height,
        sha256=sha256,
    )
    zones = load_zones(files.zones)
    summary, points = scene_result(files, spec.fps)
    events = compute_events(points, summary, zones, AnalyticsConfig(), spec.duration_s)
    db.run(cameras.upsert_camera, zones.camera, spec.width, spec.height, zones_hash(zones), zone_rows(zones))
    run_id = db.run(manifest.begin_run, ["test"], "{}", "0")
    db.run(
        results.write_video_result,
        record,
        summary,
        points,
        event_tables(record.video_id, origin.recorded_at, events),
        run_id,
    )
    return record
