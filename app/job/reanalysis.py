"""``traffic-job analyze``: recompute every video's events from its stored tracks, after a zone change.

Detection and tracking are not rerun: the stored track points and track classes are read back, the camera's
current zones are applied, and each video's event rows are replaced in one transaction (its tracks are kept).
``process`` does the same (:func:`reanalyse_video`) for a video whose tracks are current but whose camera file or
analytics settings changed. A video whose frame size is unknown (tracks imported without ``--zones``) is taken
to have the camera file's ``frame_size``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any, NamedTuple

import pyarrow as pa
from sqlalchemy.engine import Connection

from app.analytics.events import compute_events
from app.analytics.zones import CameraZones
from app.camera_file import find_camera_zones, zones_hash
from app.common.processes import owner_alive
from app.common.progress import progress as progress_bar
from app.config import AnalyticsConfig
from app.errors import TrafficJobError
from app.job.cameras import store_camera
from app.job.event_rows import event_tables
from app.job.lifecycle import VideoOutcome
from app.store import manifest, queries, report_queries, results
from app.store.database import Database
from app.values import Video, VideoStatus

POINTS_PER_PART = 50_000
"""Track points a re-analysis holds at a time (whole tracks), whatever the video's length. The events of a part
take about 350 bytes a point while computed; measured on a 24 h video's re-analysis (2.5 M points): peak RSS
1,081 MiB in one piece, 266 MiB in parts of 50,000, 254 MiB in parts of 20,000, which took 13 % longer."""


class EventCounts(NamedTuple):
    """How many events a re-analysis stored."""

    crossings: int
    visits: int
    movements: int


COUNTED_TABLES = ("line_crossings", "zone_visits", "movements")
"""The event table each field of :class:`EventCounts` counts the rows of, in field order."""


class PointsPrunedError(TrafficJobError):
    """A video's track points were deleted by ``traffic-job db prune``: its events cannot be recomputed."""


def pruned_message(video: dict) -> str:
    """The one line saying why a pruned video (a :func:`app.store.queries.stored_video` row) is not re-analysed."""
    return (
        f"{video['path']}: its track points were deleted by `db prune` on {video['points_pruned_at']:%Y-%m-%d}, so "
        "its events cannot be recomputed and stay as they were (`process --force` re-detects it)"
    )


def video_from_row(row: Mapping[str, Any]) -> Video:
    """The :class:`~app.values.Video` of a stored ``videos`` row (:func:`app.store.queries.stored_video`,
    :func:`app.store.queries.done_videos`): the row's columns of its fields' names, NULL stream facts as 0."""
    names = {field.name for field in fields(Video)}
    values = {name: value for name, value in row.items() if name in names and value is not None}
    return Video(**values)


def video_frame_size(video: dict, zones: CameraZones) -> tuple[int, int]:
    """The size the video's boxes are in: its own, or when that is unknown (tracks imported without a video) the
    camera file's ``frame_size``."""
    if video.get("width") and video.get("height"):
        return int(video["width"]), int(video["height"])
    width, height = zones.frame_size
    return width, height


def reanalyse_in(
    connection: Connection,
    video_id: int,
    zones: CameraZones | None,
    config: AnalyticsConfig,
    expect: tuple[str, str] | None = None,
) -> EventCounts | None:
    """:func:`reanalyse_video` inside the caller's transaction (``classify apply`` writes a video's classes and
    its events in one)."""
    video = queries.stored_video(connection, video_id)
    if video is None or video["status"] != VideoStatus.DONE:
        return None
    if expect is not None and (video["model_sha256"], video["config_hash"]) != expect:
        return None
    if video["points_pruned_at"] is not None:
        raise PointsPrunedError(pruned_message(video))
    parts: list[dict[str, pa.Table]] = []
    if zones is not None:
        end_s = video["frame_count"] / video["fps"] if video["fps"] and video["frame_count"] else float("inf")
        summary = results.read_track_summary(connection, video_id)
        # Every event is a function of one track's points: a part of whole tracks at a time gives the same rows.
        for points in results.iter_track_points(connection, video_id, POINTS_PER_PART):
            events = compute_events(points, summary, zones, config, end_s, frame_size=video_frame_size(video, zones))
            parts.append(event_tables(video_id, video["recorded_at"], events))
    rows = {name: pa.concat_tables([part[name] for part in parts]) for name in parts[0]} if parts else {}
    results.write_events(connection, video_id, rows)
    manifest.set_analytics_hash(connection, video_id, config.rows_hash(zones_hash(zones) if zones else ""))
    return EventCounts(*(rows[name].num_rows if name in rows else 0 for name in COUNTED_TABLES))


def reanalyse_video(
    db: Database,
    video_id: int,
    zones: CameraZones | None,
    config: AnalyticsConfig,
    expect: tuple[str, str] | None = None,
) -> EventCounts | None:
    """Replace one stored video's events with those of ``zones`` (None: no zones, the events are cleared) and
    record their analytics hash, all in one transaction; returns how many events were stored. The points are read
    a part of whole tracks at a time (:data:`POINTS_PER_PART`), so memory does not grow with the video's length.

    expect: ``(model_sha256, config_hash)`` the stored tracks must still have (another run may have re-detected
    the video meanwhile); when they do not, or the video is not ``done``, nothing is written and None is returned.
    Raises :class:`PointsPrunedError` when the video's track points were pruned (nothing is written).
    """
    return db.run(reanalyse_in, video_id, zones, config, expect)


def kept_events_message(path: Path | str, camera_id: str, zones_dir: Path | None) -> str:
    """The one line saying why a video's stored events are kept: its camera has no camera file where one was
    looked for, and replacing its counts with none would lose them without a word."""
    where = zones_dir / f"{camera_id}.yaml" if zones_dir is not None else "(no --zones folder given)"
    return (
        f"{path}: no camera file for camera {camera_id!r} {where}, so its stored counts are kept as they were (a "
        "camera file without lines and polygons clears them)"
    )


def analyze_stored(
    database: Path,
    zones_dir: Path,
    config: AnalyticsConfig,
    camera: str | None = None,
    progress: bool = True,
) -> list[VideoOutcome]:
    """Replace the events of every done video (of ``camera``, or all) with those of the current zones.

    Each outcome is ``REANALYSED`` with its crossings, visits and movements, or ``SKIPPED`` with the reason: its
    track points were pruned, its camera has no camera file in ``zones_dir`` (its events are kept), or a run is
    detecting it again (then, last, one for each video a run holds: that run stores its events)."""
    db = Database(database)
    db.ensure_schema()
    db.run(report_queries.check_camera, camera)
    videos, held = db.run(lambda c: (queries.done_videos(c, camera), queries.videos_in_progress(c, camera)))
    zones_by_camera: dict[str, CameraZones | None] = {}
    done: list[VideoOutcome] = []
    bar = progress_bar(len(videos), "analyze", "video", progress)
    try:
        for video in videos:
            done.append(_analyze_one(db, video, zones_dir, zones_by_camera, config))
            bar.update(1)
    except KeyboardInterrupt:  # the video it was in rolled back; those before it hold their new events
        reanalysed = sum(1 for outcome in done if outcome.status == VideoStatus.REANALYSED)
        left = video_from_row(videos[len(done)]).path.name
        mixed = ", so the counts mix two versions of the camera files" if reanalysed else ""
        raise KeyboardInterrupt(
            f"{reanalysed} of {len(videos)} video(s) re-analysed; {left} and the videos after it keep their earlier "
            f"events{mixed}: run analyze again to finish"
        ) from None
    finally:
        bar.close()
    return done + [_held(video_from_row(row), row) for row in held]


def _held(video: Video, row: Mapping[str, Any]) -> VideoOutcome:
    """A video a run holds (``row``: its ``videos`` row): skipped, saying which run stores its events, or that
    the run which claimed it died (the next ``process`` detects it again)."""
    pid, host = row.get("owner_pid"), row.get("owner_host")
    if pid is not None and not owner_alive(int(pid), str(host or "")):
        why = (
            f"claimed by run {row.get('run_id')} (pid {pid} on {host}), which ended without storing it: the next "
            "process detects it again"
        )
    else:
        owner = f" (pid {pid} on {host})" if pid is not None else ""
        why = (
            f"being processed by run {row.get('run_id')}{owner}, which stores its events with the camera files it "
            "read when it started: run analyze again once it is done"
        )
    return VideoOutcome(video, VideoStatus.SKIPPED, why, crossings=-1, visits=-1, movements=-1)


def _analyze_one(
    db: Database,
    video: dict,
    zones_dir: Path,
    zones_by_camera: dict[str, CameraZones | None],
    config: AnalyticsConfig,
) -> VideoOutcome:
    """One stored video of :func:`analyze_stored`: its events replaced in one transaction, or why not."""
    camera_id = video["camera_id"]
    if camera_id not in zones_by_camera:
        zones = find_camera_zones(zones_dir, camera_id)
        zones_by_camera[camera_id] = zones
        if zones is not None:
            width, height = video_frame_size(video, zones)
            store_camera(db, camera_id, width, height, zones)
    zones = zones_by_camera[camera_id]
    stored = video_from_row(video)
    if zones is None:
        kept = kept_events_message(stored.path, camera_id, zones_dir)
        return VideoOutcome(stored, VideoStatus.SKIPPED, kept, crossings=-1, visits=-1, movements=-1)
    try:
        events = reanalyse_video(db, stored.video_id, zones, config)
    except PointsPrunedError as exc:
        return VideoOutcome(stored, VideoStatus.SKIPPED, str(exc), crossings=-1, visits=-1, movements=-1)
    if events is None:  # claimed by a run since the list was read: it stores new tracks and events
        now = db.run(queries.stored_video, stored.video_id)
        return _held(stored, now or {})
    crossings, visits, movements = events
    return VideoOutcome(stored, VideoStatus.REANALYSED, crossings=crossings, visits=visits, movements=movements)
