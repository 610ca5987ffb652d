"""Read-only queries for the command line: database status, and samples of the SQL users write.

Each function takes an open connection and returns plain Python values (dicts of column name to value). Results
are fetched completely before the next statement runs: a DuckDB connection has one cursor, so a new statement
silently replaces the rows of an unread result, and DuckDB's own API refuses to run beside an unfinished one.
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app.store.migrate import current_revision
from app.store.reviews import counted_crossings
from app.store.schema import line_crossings, movements, runs, track_points, tracks, videos, zones
from app.values import VideoStatus

VIDEO_STATUSES: tuple[VideoStatus, ...] = (VideoStatus.DONE, VideoStatus.PROCESSING, VideoStatus.FAILED)


def status_summary(connection: Connection, last_runs: int = 5, max_failed: int = 20) -> dict[str, Any]:
    """The state of a database, as ``traffic-job db status`` shows it.

    Returns ``{"revision", "videos_by_status": {status: count}, "failed": [{video_id, path, error,
    processed_at}], "processing": [:func:`videos_in_progress` rows], "runs": [{run_id,
    started_at, finished_at, status, version, videos_ok, videos_failed, videos_skipped}], "tracks",
    "track_points", "pruned"}`` (``pruned``: done videos whose track points were pruned, so ``analyze`` can no
    longer recompute their events); newest failures and runs first.
    """
    counts = dict(connection.execute(sa.select(videos.c.status, sa.func.count()).group_by(videos.c.status)).all())
    failed = (
        connection.execute(
            sa.select(videos.c.video_id, videos.c.path, videos.c.error, videos.c.processed_at)
            .where(videos.c.status == VideoStatus.FAILED)
            .order_by(videos.c.processed_at.desc().nulls_last(), videos.c.path)
            .limit(max_failed)
        )
        .mappings()
        .all()
    )
    last = (
        connection.execute(
            sa.select(
                runs.c.run_id,
                runs.c.started_at,
                runs.c.finished_at,
                runs.c.status,
                runs.c.version,
                runs.c.videos_ok,
                runs.c.videos_failed,
                runs.c.videos_skipped,
                runs.c.owner_pid,
                runs.c.owner_host,
                runs.c.owner_started,
            )
            .order_by(runs.c.run_id.desc())
            .limit(last_runs)
        )
        .mappings()
        .all()
    )
    return {
        "revision": current_revision(connection),
        "videos_by_status": {status: int(counts.get(status, 0)) for status in VIDEO_STATUSES},
        "failed": [dict(row) for row in failed],
        "processing": videos_in_progress(connection, limit=max_failed),
        "runs": [dict(row) for row in last],
        "tracks": connection.execute(sa.select(sa.func.count()).select_from(tracks)).scalar_one(),
        "track_points": connection.execute(sa.select(sa.func.count()).select_from(track_points)).scalar_one(),
        "pruned": connection.execute(
            sa.select(sa.func.count()).where(
                videos.c.status == VideoStatus.DONE, videos.c.points_pruned_at.is_not(None)
            )
        ).scalar_one(),
    }


def video_files(connection: Connection) -> list[dict[str, Any]]:
    """Path, size, content hash and status of every known video, by path."""
    statement = sa.select(videos.c.path, videos.c.size_bytes, videos.c.sha256, videos.c.status).order_by(videos.c.path)
    return [dict(row) for row in connection.execute(statement).mappings()]


def done_videos(connection: Connection, camera_id: str | None = None) -> list[dict[str, Any]]:
    """Completely stored videos, oldest recording first (what ``traffic-job analyze`` recomputes)."""
    statement = sa.select(
        videos.c.video_id,
        videos.c.camera_id,
        videos.c.path,
        videos.c.recorded_at,
        videos.c.fps,
        videos.c.frame_count,
        videos.c.width,
        videos.c.height,
    ).where(videos.c.status == VideoStatus.DONE)
    if camera_id is not None:
        statement = statement.where(videos.c.camera_id == camera_id)
    statement = statement.order_by(videos.c.recorded_at, videos.c.video_id)
    return [dict(row) for row in connection.execute(statement).mappings()]


def videos_in_progress(
    connection: Connection, camera_id: str | None = None, limit: int | None = None
) -> list[dict[str, Any]]:
    """Videos a run holds (``processing``): ``{video_id, camera_id, path, run_id, owner_pid, owner_host}``, by path,
    the first ``limit`` (all: None). What ``db status`` lists and ``traffic-job analyze`` cannot recompute while
    that run goes."""
    v = videos.c
    statement = sa.select(v.video_id, v.camera_id, v.path, v.run_id, v.owner_pid, v.owner_host).where(
        v.status == VideoStatus.PROCESSING
    )
    if camera_id is not None:
        statement = statement.where(v.camera_id == camera_id)
    return [dict(row) for row in connection.execute(statement.order_by(v.path).limit(limit)).mappings()]


def kept_crossings_of_gone_lines(connection: Connection, camera_id: str | None = None) -> list[dict[str, Any]]:
    """Crossings of pruned videos on lines their camera no longer has (``zones``): ``{camera_id, line_id, videos,
    crossings}``, by camera and line. Their points were pruned, so no re-analysis could move them to the camera
    file's new lines, and the reports list both."""
    c, v, z = line_crossings.c, videos.c, zones.c
    current = sa.select(z.zone_id).where(z.camera_id == v.camera_id, z.kind == "line", z.zone_id == c.line_id)
    statement = (
        sa.select(
            v.camera_id,
            c.line_id,
            sa.func.count(sa.distinct(c.video_id)).label("videos"),
            sa.func.count().label("crossings"),
        )
        .join_from(line_crossings, videos, v.video_id == c.video_id)
        .where(v.status == VideoStatus.DONE, v.points_pruned_at.is_not(None), ~sa.exists(current))
        .group_by(v.camera_id, c.line_id)
        .order_by(v.camera_id, c.line_id)
    )
    if camera_id is not None:
        statement = statement.where(v.camera_id == camera_id)
    return [dict(row) for row in connection.execute(statement).mappings()]


def failed_paths(connection: Connection) -> list[str]:
    """The paths of the videos rows that are failed."""
    statement = sa.select(videos.c.path).where(videos.c.status == VideoStatus.FAILED).distinct()
    return [str(path) for path in connection.execute(statement).scalars()]


def videos_analysed_otherwise(connection: Connection, camera_id: str, analytics_hash: str) -> list[str]:
    """Paths of a camera's done videos whose events come from another camera file or analytics settings than
    ``analytics_hash`` (:meth:`app.config.AnalyticsConfig.rows_hash`), by path."""
    statement = (
        sa.select(videos.c.path)
        .where(
            videos.c.camera_id == camera_id,
            videos.c.status == VideoStatus.DONE,
            videos.c.analytics_hash != analytics_hash,
        )
        .order_by(videos.c.path)
    )
    return [str(path) for path in connection.execute(statement).scalars()]


def stored_video(connection: Connection, video_id: int) -> dict[str, Any] | None:
    """A video's ``{video_id, camera_id, path, recorded_at, fps, frame_count, width, height, status, model_sha256,
    config_hash, analytics_hash, points_pruned_at, run_id, processed_at}``, None when unknown (what a re-analysis
    reads inside its transaction). ``run_id`` and ``processed_at`` change whenever its tracks are stored anew."""
    v = videos.c
    row = (
        connection.execute(
            sa.select(
                v.video_id,
                v.camera_id,
                v.path,
                v.recorded_at,
                v.fps,
                v.frame_count,
                v.width,
                v.height,
                v.status,
                v.model_sha256,
                v.config_hash,
                v.analytics_hash,
                v.points_pruned_at,
                v.run_id,
                v.processed_at,
            ).where(v.video_id == video_id)
        )
        .mappings()
        .one_or_none()
    )
    return dict(row) if row is not None else None


def line_counts(connection: Connection, video_id: int) -> dict[str, dict[str, dict[str, int]]]:
    """Counted crossings of one video (``counted_crossings``: as reviews leave them) as ``{line_id: {direction:
    {class: vehicles}}}``."""
    c = counted_crossings.c
    rows = connection.execute(
        sa.select(c.line_id, c.direction, c["class"], sa.func.count())
        .where(c.video_id == video_id)
        .group_by(c.line_id, c.direction, c["class"])
    ).all()
    counts: dict[str, dict[str, dict[str, int]]] = {}
    for line_id, direction, cls, n in rows:
        counts.setdefault(line_id, {}).setdefault(direction, {})[cls] = int(n)
    return counts


def movement_counts(connection: Connection, video_id: int) -> dict[str, dict[str, int]]:
    """Turning movements of one video as ``{from_zone: {to_zone: vehicles}}`` (the ``movements`` table)."""
    m = movements.c
    rows = connection.execute(
        sa.select(m.from_zone, m.to_zone, sa.func.count())
        .where(m.video_id == video_id)
        .group_by(m.from_zone, m.to_zone)
    ).all()
    counts: dict[str, dict[str, int]] = {}
    for origin, destination, n in rows:
        counts.setdefault(origin, {})[destination] = int(n)
    return counts
