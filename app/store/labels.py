"""Track labels and the track queries the labelling page and the type classifier need.

Each function takes an open connection (the caller's transaction, ``Database.transaction()``) and returns plain
Python values. A label counts for a track only while the stored track still spans the frames it spanned when it
was labelled (a rerun may reuse the id for another vehicle; migration 0005).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

import numpy as np
import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app import TRACK_LABELS, TRAINABLE_LABELS
from app.store.schema import classifier_training_tracks, line_crossings, track_labels, track_points, tracks, videos
from app.store.times import utc_now
from app.values import VideoStatus

LABEL_FILTERS: tuple[str, ...] = ("all", "unlabelled", "labelled")


@dataclass(frozen=True)
class TrackBoxes:
    """Where one stored track is: its video file as stored, and its points.

    path: ``videos.path``; size_bytes: the file's size when processed (to recognise a moved copy).
    frame: (M,) int64 0-based source frames; xyxy: (M, 4) float32 source pixels; conf: (M,) float32.
    """

    video_id: int
    track_id: int
    path: str
    size_bytes: int | None
    frame: np.ndarray
    xyxy: np.ndarray
    conf: np.ndarray


def on_its_track(table: sa.Table) -> sa.ColumnElement[bool]:
    """Join condition: a person's decision (a row of ``track_labels`` or ``crossing_reviews``, which keep the
    track's extent when it was made) and the stored track it still belongs to (a rerun may reuse the id)."""
    return sa.and_(
        table.c.video_id == tracks.c.video_id,
        table.c.track_id == tracks.c.track_id,
        table.c.first_frame == tracks.c.first_frame,
        table.c.last_frame == tracks.c.last_frame,
    )


def has_stored_result() -> sa.ColumnElement[bool]:
    """Where-clause of the videos whose rows the reports count: done, or being detected again (``processing``)
    with its previous result, which stays stored and counted until the new one replaces it. The review and
    labelling pages show the same videos as the reports, also while a reprocess runs."""
    stored = tracks.alias("stored_tracks")  # not correlated with a query that selects from tracks itself
    return sa.or_(
        videos.c.status == VideoStatus.DONE,
        sa.and_(videos.c.status == VideoStatus.PROCESSING, sa.exists().where(stored.c.video_id == videos.c.video_id)),
    )


def set_label(
    connection: Connection, video_id: int, track_id: int, label: str, labelled_by: str, labelled_at: datetime
) -> bool:
    """Store (or replace) the label of a stored track; False when the track does not exist."""
    if label not in TRACK_LABELS:
        raise ValueError(f"label {label!r} must be one of {', '.join(TRACK_LABELS)}")
    extent = connection.execute(
        sa.select(tracks.c.first_frame, tracks.c.last_frame).where(
            tracks.c.video_id == video_id, tracks.c.track_id == track_id
        )
    ).first()
    if extent is None:
        return False
    remove_label(connection, video_id, track_id)
    connection.execute(
        track_labels.insert().values(
            video_id=video_id,
            track_id=track_id,
            first_frame=extent.first_frame,
            last_frame=extent.last_frame,
            label=label,
            labelled_by=labelled_by,
            labelled_at=labelled_at,
        )
    )
    return True


def remove_label(connection: Connection, video_id: int, track_id: int) -> None:
    """Delete a track's label, if it has one."""
    key = (track_labels.c.video_id == video_id) & (track_labels.c.track_id == track_id)
    connection.execute(track_labels.delete().where(key))


def filter_options(connection: Connection) -> dict[str, list[str]]:
    """Values the page's filters offer: ``{"cameras", "classes", "lines"}``, each sorted."""
    cameras = connection.execute(sa.select(videos.c.camera_id).where(has_stored_result()).distinct()).scalars().all()
    classes = connection.execute(sa.select(tracks.c["class"]).distinct()).scalars().all()
    lines = connection.execute(sa.select(line_crossings.c.line_id).distinct()).scalars().all()
    return {
        "cameras": sorted(cameras),
        "classes": sorted(c for c in classes if c is not None),
        "lines": sorted(lines),
    }


def track_cards(
    connection: Connection,
    camera: str | None = None,
    cls: str | None = None,
    line: str | None = None,
    labelled: str = "all",
    offset: int = 0,
    limit: int = 24,
) -> tuple[int, list[dict[str, Any]]]:
    """One page of the stored tracks (of the videos :func:`has_stored_result` keeps), oldest first, and the
    number of tracks the filters match.

    Filters: ``camera`` id, track ``cls`` name, ``line`` id the track crossed, ``labelled`` one of
    :data:`LABEL_FILTERS`. Each card: video_id, track_id, camera_id, class, first_ts, last_ts, n_points,
    mean_conf, label (None when unlabelled), lines (ids of the lines it crossed, sorted).
    """
    if labelled not in LABEL_FILTERS:
        raise ValueError(f"labelled {labelled!r} must be one of {', '.join(LABEL_FILTERS)}")
    joined = tracks.join(videos, videos.c.video_id == tracks.c.video_id)
    joined = joined.outerjoin(track_labels, on_its_track(track_labels))
    where = [has_stored_result()]
    if camera is not None:
        where.append(videos.c.camera_id == camera)
    if cls is not None:
        where.append(tracks.c["class"] == cls)
    if line is not None:
        crossed = sa.select(line_crossings.c.track_id).where(
            line_crossings.c.video_id == tracks.c.video_id,
            line_crossings.c.track_id == tracks.c.track_id,
            line_crossings.c.line_id == line,
        )
        where.append(crossed.exists())
    if labelled == "unlabelled":
        where.append(track_labels.c.label.is_(None))
    elif labelled == "labelled":
        where.append(track_labels.c.label.is_not(None))
    total = connection.execute(sa.select(sa.func.count()).select_from(joined).where(*where)).scalar_one()
    rows = (
        connection.execute(
            sa.select(
                tracks.c.video_id,
                tracks.c.track_id,
                videos.c.camera_id,
                tracks.c["class"],
                tracks.c.first_ts,
                tracks.c.last_ts,
                tracks.c.n_points,
                tracks.c.mean_conf,
                track_labels.c.label,
            )
            .select_from(joined)
            .where(*where)
            .order_by(tracks.c.first_ts, tracks.c.video_id, tracks.c.track_id)
            .offset(offset)
            .limit(limit)
        )
        .mappings()
        .all()
    )
    cards = [dict(row) for row in rows]
    keys = {(c["video_id"], c["track_id"]) for c in cards}
    crossed_lines: dict[tuple[int, int], set[str]] = {}
    if cards:
        video_ids = sorted({c["video_id"] for c in cards})
        for video_id, track_id, line_id in connection.execute(
            sa.select(line_crossings.c.video_id, line_crossings.c.track_id, line_crossings.c.line_id).where(
                line_crossings.c.video_id.in_(video_ids)
            )
        ):
            if (video_id, track_id) in keys:
                crossed_lines.setdefault((video_id, track_id), set()).add(line_id)
    for card in cards:
        card["lines"] = sorted(crossed_lines.get((card["video_id"], card["track_id"]), ()))
    return int(total), cards


def track_boxes(connection: Connection, video_id: int, track_id: int) -> TrackBoxes | None:
    """The video file and points of one stored track (:func:`has_stored_result`); None when there is no such track."""
    video = connection.execute(
        sa.select(videos.c.path, videos.c.size_bytes).where(videos.c.video_id == video_id, has_stored_result())
    ).first()
    if video is None:
        return None
    p = track_points.c
    rows = connection.execute(
        sa.select(p.frame, p.x1, p.y1, p.x2, p.y2, p.conf)
        .where(p.video_id == video_id, p.track_id == track_id)
        .order_by(p.frame)
    ).all()
    if not rows:
        return None
    values = np.array(rows, np.float64).reshape(-1, 6)
    return TrackBoxes(
        video_id,
        track_id,
        video.path,
        video.size_bytes,
        values[:, 0].astype(np.int64),
        values[:, 1:5].astype(np.float32),
        values[:, 5].astype(np.float32),
    )


def labelled_tracks(
    connection: Connection, labels: tuple[str, ...] = TRAINABLE_LABELS, video_id: int | None = None
) -> list[dict[str, Any]]:
    """Labels that still match their stored track (of ``video_id``, or every video): ``{video_id, track_id, label,
    labelled_by, class, camera_id}``, in (video_id, track_id) order; ``class`` is the track's stored class."""
    of_video = sa.true() if video_id is None else track_labels.c.video_id == video_id
    rows = connection.execute(
        sa.select(
            track_labels.c.video_id, track_labels.c.track_id, track_labels.c.label, track_labels.c.labelled_by,
            tracks.c["class"], videos.c.camera_id,
        )
        .select_from(
            track_labels.join(tracks, on_its_track(track_labels)).join(videos, videos.c.video_id == tracks.c.video_id)
        )
        .where(track_labels.c.label.in_(labels), has_stored_result(), of_video)
        .order_by(track_labels.c.video_id, track_labels.c.track_id)
    ).mappings().all()  # fmt: skip
    return [dict(row) for row in rows]


def set_track_classes(connection: Connection, video_id: int, classes: dict[int, str]) -> None:
    """Set ``tracks.class`` of some of a video's tracks (track_id -> class name); the points keep theirs."""
    for name in sorted(set(classes.values())):
        ids = sorted(int(t) for t, c in classes.items() if c == name)
        connection.execute(
            tracks.update().where(tracks.c.video_id == video_id, tracks.c.track_id.in_(ids)).values({"class": name})
        )


def set_training_tracks(connection: Connection, video_id: int, trained: frozenset[tuple[int, int]]) -> None:
    """Record which of a video's stored tracks the classifier just applied to it learnt from (``trained``: the
    ``(video_id, track_id)`` of its training labels, of any video), replacing what an earlier apply recorded for the
    video (``classifier_training_tracks``)."""
    table = classifier_training_tracks
    connection.execute(table.delete().where(table.c.video_id == video_id))
    learnt = sorted(track for video, track in trained if video == video_id)
    if learnt:
        stored = sa.select(tracks.c.video_id, tracks.c.track_id, sa.literal(utc_now()).label("applied_at")).where(
            tracks.c.video_id == video_id, tracks.c.track_id.in_(learnt)
        )
        connection.execute(table.insert().from_select(["video_id", "track_id", "applied_at"], stored))


def video_rows(connection: Connection, video_ids: list[int] | None = None) -> list[dict[str, Any]]:
    """The videos with a stored result (:func:`has_stored_result`; all, or those of ``video_ids``), oldest
    recording first: ``{video_id, camera_id, path, size_bytes, recorded_at, fps, frame_count, width, height,
    start_source}`` (``start_source`` ``import``: tracks imported from a MOTChallenge file, with no video behind
    them)."""
    v = videos.c
    statement = sa.select(
        v.video_id, v.camera_id, v.path, v.size_bytes, v.recorded_at, v.fps, v.frame_count, v.width, v.height,
        v.start_source,
    ).where(has_stored_result())  # fmt: skip
    if video_ids is not None:
        statement = statement.where(v.video_id.in_(sorted(int(i) for i in video_ids)))
    return [dict(row) for row in connection.execute(statement.order_by(v.recorded_at, v.video_id)).mappings()]
