"""``traffic-job db import-tracks``: tracks made elsewhere (MOTChallenge files) into the database.

The file stands in for a video: it is keyed by its own content hash, its camera, frame rate and start time come
from the command line, and when the camera has a zones file the events are derived as for processed videos, so
flows, movements and dwell reports work on imported tracks too.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable
from datetime import datetime
from pathlib import Path

import numpy as np

from app.analytics.events import compute_events
from app.camera_file import find_camera_zones
from app.common.files import file_sha256
from app.common.motfile import read_mot
from app.config import AnalyticsConfig, camera_id_problem
from app.errors import ConfigError, InputFormatError
from app.job.cameras import store_camera
from app.job.event_rows import event_tables
from app.job.lifecycle import VideoOutcome
from app.store import manifest, queries, results
from app.store.database import Database
from app.values import RunStatus, TrackPoints, TrackSummary, Video, VideoStatus


def points_from_mot(path: Path, fps: float) -> TrackPoints:
    """Rows of a MOTChallenge track file as TrackPoints (0-based frames, seconds at ``fps``)."""
    rows = read_mot(path)
    if len(rows) and (rows.ids < 0).any():
        line = int(np.argmax(rows.ids < 0))
        raise InputFormatError(f"{path}: row {line + 1} has track id {rows.ids[line]}: not a tracks file")
    frame = rows.frame - 1
    return TrackPoints.concatenate(
        [
            TrackPoints(
                track_id=rows.ids,
                frame=frame,
                t_seconds=frame / fps,
                xyxy=rows.xyxy.astype(np.float32),
                conf=np.where(rows.score >= 0, rows.score, 1.0).astype(np.float32),
                cls=rows.cls,
            )
        ]
    )


def import_tracks(
    database: Path,
    mot_path: Path,
    camera: str,
    fps: float,
    start: datetime,
    zones_dir: Path | None,
    config: AnalyticsConfig,
    frame_size: tuple[int, int] | None = None,
    log: Callable[[str], None] = lambda message: None,
) -> VideoOutcome:
    """Store the tracks of ``mot_path`` as one video of ``camera`` recorded from ``start``; the ``DONE``
    outcome has its tracks, points and crossings.

    ``log`` gets a note where the import is not what it may look like: the same file imported before under
    another camera or start (its rows are replaced: a video is its content), or a camera without a camera file
    (the tracks are stored, nothing is counted)."""
    problem = camera_id_problem(camera)
    if problem:  # it names the camera file read from zones_dir: never a path
        raise ConfigError(f"--camera: {camera[:60]!r} {problem}")
    points = points_from_mot(mot_path, fps)
    summary = TrackSummary.from_points(points)
    zones = find_camera_zones(zones_dir, camera) if zones_dir is not None else None
    width, height = frame_size or (zones.frame_size if zones is not None else (0, 0))
    db = Database(database)
    db.ensure_schema()
    sha256 = file_sha256(mot_path)
    n_frames = int(points.frame.max(initial=-1)) + 1
    video = Video(
        path=Path(mot_path).resolve(),
        camera_id=camera,
        sha256=sha256,
        size_bytes=Path(mot_path).stat().st_size,
        recorded_at=start,
        start_source="import",
        model_sha256="imported",
        config_hash="imported",
        fps=fps,
        frame_count=n_frames,
        width=width,
        height=height,
        frames_decoded=n_frames,
        owner_pid=os.getpid(),
        owner_host=socket.gethostname(),
    )
    before = db.run(queries.stored_video, video.video_id)
    if before is not None and (before["camera_id"], before["recorded_at"]) != (camera, video.recorded_at):
        log(
            f"note: {mot_path} was imported before, as camera {before['camera_id']} from {before['recorded_at']}: "
            "a video is its content, so those tracks and counts are replaced by these (camera "
            f"{camera} from {video.recorded_at})"
        )
    if zones is None:
        where = f"no {camera}.yaml in {zones_dir}" if zones_dir is not None else "no --zones folder"
        log(f"note: camera {camera} has no camera file ({where}): the tracks are stored, nothing is counted")
    run_id = db.run(manifest.begin_run, ["traffic-job", "db", "import-tracks", str(mot_path)], "{}", "import")
    events = {}
    crossings = 0
    if zones is not None:
        found = compute_events(points, summary, zones, config, n_frames / fps, frame_size=(width, height))
        events = event_tables(video.video_id, video.start, found)
        crossings = len(found.crossings)
        store_camera(db, camera, width, height, zones)
    db.run(results.write_video_result, video, summary, points, events, run_id)
    db.run(manifest.finish_run, run_id, RunStatus.OK, 1, 0, 0)
    return VideoOutcome(video, VideoStatus.DONE, tracks=len(summary), points=len(points), crossings=crossings)
