"""Small synthetic inputs for the store tests: video records and track results."""

from __future__ import annotations

import hashlib
from datetime import datetime, timedelta

import numpy as np
import sqlalchemy as sa

from app.store import Database
from app.values import TrackPoints, TrackSummary, Video, video_id_for

RECORDED_AT = datetime(2024, 5, 6, 7, 0, 0)


def make_video(name: str = "c010_20240506T070000.mp4", camera_id: str = "c010", **fields) -> Video:
    """A Video whose sha256 is derived from ``name``."""
    sha256 = hashlib.sha256(name.encode()).hexdigest()
    values = dict(
        video_id=video_id_for(sha256),
        camera_id=camera_id,
        path=f"/videos/{name}",
        sha256=sha256,
        size_bytes=1234,
        recorded_at=RECORDED_AT,
        start_source="filename",
        model_sha256="m1",
        config_hash="c1",
        fps=10.0,
        frame_count=100,
        width=1920,
        height=1080,
        owner_pid=4242,
        owner_host="host-a",
    )
    values.update(fields)
    return Video(**values)


def make_result(n_tracks: int, points_per_track: int, fps: float = 10.0, seed: int = 0):
    """(TrackSummary, TrackPoints) of ``n_tracks`` tracks, each seen on consecutive frames.

    Track k has class ``k % 5 - 1`` so that -1 (unknown) occurs, and starts at frame k.
    """
    rng = np.random.default_rng(seed)
    track_ids = np.repeat(np.arange(1, n_tracks + 1, dtype=np.int64), points_per_track)
    frames = np.tile(np.arange(points_per_track, dtype=np.int64), n_tracks) + (track_ids - 1)
    cls_per_track = (np.arange(n_tracks) % 5 - 1).astype(np.int64)
    x1 = rng.uniform(0, 1800, len(track_ids)).astype(np.float32)
    y1 = rng.uniform(0, 1000, len(track_ids)).astype(np.float32)
    xyxy = np.stack([x1, y1, x1 + 40, y1 + 30], axis=1)
    conf = rng.uniform(0.5, 1.0, len(track_ids)).astype(np.float32)
    points = TrackPoints(
        track_id=track_ids,
        frame=frames,
        t_seconds=frames / fps,
        xyxy=xyxy,
        conf=conf,
        cls=np.repeat(cls_per_track, points_per_track),
    )
    first = np.arange(n_tracks, dtype=np.int64)
    summary = TrackSummary(
        track_id=np.arange(1, n_tracks + 1, dtype=np.int64),
        cls=cls_per_track,
        first_frame=first,
        last_frame=first + points_per_track - 1,
        first_t=first / fps,
        last_t=(first + points_per_track - 1) / fps,
        n_points=np.full(n_tracks, points_per_track, np.int64),
        mean_conf=conf.reshape(n_tracks, points_per_track).mean(axis=1).astype(np.float32) if n_tracks else conf,
    )
    return summary, points


def count(db: Database, sql: str, **params) -> int:
    """A scalar from a user-style SQL query."""
    with db.transaction() as connection:
        return connection.execute(sa.text(sql), params).scalar_one()


def make_events(recorded_at: datetime = RECORDED_AT, seconds: tuple[float, ...] = (1.0, 2.0)) -> dict:
    """One event table of each kind, as ``analytics`` hands them over (timestamps, class names, no video_id)."""
    import pyarrow as pa

    ts = [recorded_at + timedelta(seconds=s) for s in seconds]
    n = len(seconds)
    return {
        "line_crossings": pa.table(
            {
                "track_id": pa.array(range(1, n + 1), pa.int64()),
                "line_id": ["main_road"] * n,
                "direction": ["southbound"] * n,
                "frame": pa.array([int(s * 10) for s in seconds], pa.int64()),
                "ts": pa.array(ts, pa.timestamp("us")),
                "class": ["car"] * n,
            }
        ),
        "zone_visits": pa.table(
            {
                "track_id": pa.array([1], pa.int64()),
                "zone_id": ["car_park"],
                "enter_ts": pa.array([ts[0]], pa.timestamp("us")),
                "exit_ts": pa.array([None], pa.timestamp("us")),
                "dwell_s": [3.5],
                "truncated": [True],
                "class": ["bus"],
            }
        ),
        "movements": pa.table(
            {
                "track_id": pa.array([1], pa.int64()),
                "from_zone": ["north"],
                "to_zone": ["car_park"],
                "start_ts": pa.array([ts[0]], pa.timestamp("us")),
                "end_ts": pa.array([ts[-1]], pa.timestamp("us")),
                "class": ["bus"],
            }
        ),
    }
