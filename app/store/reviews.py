"""A person's review of counted crossings: the queries of the page's review grid (its tallies are manual counts,
:func:`app.store.audits.save_tally`).

A review row (``crossing_reviews``, migration 0007) is keyed like its crossing by ``video_id, track_id, line_id,
frame`` and keeps the extent its track had; it counts only while the stored track still spans those frames, so a
rerun that reuses the track id does not inherit it. The view ``counted_crossings`` applies the reviews; the review
grid reads ``line_crossings`` itself, so that a crossing marked ``duplicate`` or ``not_vehicle`` stays on the grid
(and can be changed back).

Each function takes an open connection (the caller's transaction, ``Database.transaction()``) and returns plain
Python values; times are naive UTC datetimes, ``start`` inclusive and ``end`` exclusive.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app import STORED_CLASS_NAMES, TRAINABLE_LABELS
from app.store import labels as label_store
from app.store.schema import crossing_reviews, line_crossings, tracks, videos
from app.values import VideoStatus

DECISIONS: tuple[str, ...] = ("confirm", "reclass", "not_vehicle", "duplicate")
"""What a person can say about a counted crossing (migration 0007)."""

HEAVY_CLASSES: tuple[str, ...] = ("bus", "truck", "van")
"""Classes the review grid shows first: few, and the ones whose flows matter most."""

REVIEW_FILTERS: tuple[str, ...] = ("all", "unreviewed", "reviewed")


counted_crossings = sa.table(
    "counted_crossings",
    *(sa.column(name) for name in ("video_id", "track_id", "line_id", "direction", "frame", "ts", "class",
                                   "speed_kmh", "reviewed", "decision")),
)  # fmt: skip
"""The view ``counted_crossings`` (migration 0007): ``line_crossings`` as the reviews leave them."""


def current_reviews() -> sa.ColumnElement[bool]:
    """Join condition: a review, the crossing it is about, and the stored track it still belongs to."""
    r, c = crossing_reviews.c, line_crossings.c
    return sa.and_(
        r.video_id == c.video_id, r.track_id == c.track_id, r.line_id == c.line_id, r.frame == c.frame,
        r.first_frame == tracks.c.first_frame, r.last_frame == tracks.c.last_frame,
    )  # fmt: skip


def shown_class(decision: str | None, reviewed_class: str | None, counted_class: str | None) -> str | None:
    """The class a crossing counts as: the review's for ``confirm`` or ``reclass``, else the tool's."""
    return reviewed_class if decision in ("confirm", "reclass") and reviewed_class is not None else counted_class


def review_filters(connection: Connection) -> dict[str, list[str]]:
    """What the grid's filters offer, from the crossings of done videos: ``{"cameras", "lines", "classes"}``."""
    rows = connection.execute(
        sa.select(videos.c.camera_id, line_crossings.c.line_id, line_crossings.c["class"])
        .join_from(line_crossings, videos, videos.c.video_id == line_crossings.c.video_id)
        .where(videos.c.status == VideoStatus.DONE)
        .distinct()
    ).all()
    return {
        "cameras": sorted({r[0] for r in rows}),
        "lines": sorted({r[1] for r in rows}),
        "classes": sorted({r[2] for r in rows if r[2] is not None}),
    }


def crossing_cards(
    connection: Connection,
    camera: str | None = None,
    line: str | None = None,
    cls: str | None = None,
    start: datetime | None = None,
    end: datetime | None = None,
    reviewed: str = "all",
    offset: int = 0,
    limit: int = 24,
) -> tuple[int, list[dict[str, Any]]]:
    """One page of the line crossings of done videos and the number the filters match.

    Heavy classes (:data:`HEAVY_CLASSES`) first, then by time. ``cls`` and the ordering use the class the tool
    counted (so a decision does not move a crossing between pages); ``reviewed`` is one of
    :data:`REVIEW_FILTERS`. Each card: video_id, track_id, first_frame, last_frame, camera_id, line_id, direction,
    frame, ts, counted_class, class (as it counts now), decision (None: not reviewed), reviewed_by.
    """
    if reviewed not in REVIEW_FILTERS:
        raise ValueError(f"reviewed {reviewed!r} must be one of {', '.join(REVIEW_FILTERS)}")
    c, r = line_crossings.c, crossing_reviews.c
    joined = (
        line_crossings.join(videos, videos.c.video_id == c.video_id)
        .join(tracks, sa.and_(tracks.c.video_id == c.video_id, tracks.c.track_id == c.track_id))
        .outerjoin(crossing_reviews, current_reviews())
    )
    where = [videos.c.status == VideoStatus.DONE]
    if camera is not None:
        where.append(videos.c.camera_id == camera)
    if line is not None:
        where.append(c.line_id == line)
    if cls is not None:
        where.append(c["class"] == cls)
    if start is not None:
        where.append(c.ts >= start)
    if end is not None:
        where.append(c.ts < end)
    if reviewed == "unreviewed":
        where.append(r.decision.is_(None))
    elif reviewed == "reviewed":
        where.append(r.decision.is_not(None))
    total = connection.execute(sa.select(sa.func.count()).select_from(joined).where(*where)).scalar_one()
    heavy_last = sa.case((c["class"].in_(HEAVY_CLASSES), 0), else_=1)
    rows = connection.execute(
        sa.select(
            c.video_id, c.track_id, tracks.c.first_frame, tracks.c.last_frame, videos.c.camera_id, c.line_id,
            c.direction, c.frame, c.ts, c["class"].label("counted_class"), r.decision,
            r["class"].label("reviewed_class"), r.reviewed_by,
        )
        .select_from(joined)
        .where(*where)
        .order_by(heavy_last, c.ts, c.video_id, c.track_id, c.line_id, c.frame)
        .offset(offset)
        .limit(limit)
    ).mappings().all()  # fmt: skip
    cards = []
    for row in rows:
        card = dict(row)
        card["class"] = shown_class(card["decision"], card.pop("reviewed_class"), card["counted_class"])
        cards.append(card)
    return int(total), cards


def set_review(
    connection: Connection,
    crossing: tuple[int, int, str, int],
    extent: tuple[int, int],
    decision: str,
    cls: str | None,
    reviewed_by: str,
    reviewed_at: datetime,
) -> dict[str, Any] | None:
    """Store (or replace) a person's decision on one crossing, and make the track's label follow it.

    crossing: ``(video_id, track_id, line_id, frame)`` of a stored crossing; extent: ``(first_frame,
    last_frame)`` of its track as the person saw it. ``cls`` is required for ``reclass`` (a name of
    :data:`app.STORED_CLASS_NAMES`) and ignored otherwise: ``confirm`` keeps the class the crossing counts as now.
    The track's label (``track_labels``, what ``classify train`` learns from) becomes the class seen for
    ``confirm``/``reclass`` (``other`` for a class the labels do not have), ``other`` for ``not_vehicle``, and is
    left alone for ``duplicate`` (the vehicle is real, only counted twice).

    Returns ``{decision, class}`` as stored, or None when the crossing is not stored or its track no longer spans
    ``extent`` (re-detected since the person saw it): nothing is written then.
    """
    if decision not in DECISIONS:
        raise ValueError(f"decision {decision!r} must be one of {', '.join(DECISIONS)}")
    if decision == "reclass" and cls not in STORED_CLASS_NAMES:
        raise ValueError(f"class {cls!r} must be one of {', '.join(STORED_CLASS_NAMES)}")
    video_id, track_id, line_id, frame = crossing
    c, r = line_crossings.c, crossing_reviews.c
    found = connection.execute(
        sa.select(c["class"], tracks.c.first_frame, tracks.c.last_frame, r.decision, r["class"].label("reviewed"))
        .select_from(
            line_crossings.join(tracks, sa.and_(tracks.c.video_id == c.video_id, tracks.c.track_id == c.track_id))
            .outerjoin(crossing_reviews, current_reviews())
        )
        .where(c.video_id == video_id, c.track_id == track_id, c.line_id == line_id, c.frame == frame)
        .limit(1)
    ).mappings().first()  # fmt: skip
    if found is None or (found["first_frame"], found["last_frame"]) != tuple(extent):
        return None
    if decision == "confirm":
        cls = shown_class(found["decision"], found["reviewed"], found["class"])
    elif decision != "reclass":
        cls = None
    key = (r.video_id == video_id) & (r.track_id == track_id) & (r.line_id == line_id) & (r.frame == frame)
    connection.execute(crossing_reviews.delete().where(key))
    connection.execute(
        crossing_reviews.insert().values({
            "video_id": video_id, "track_id": track_id, "line_id": line_id, "frame": frame,
            "first_frame": extent[0], "last_frame": extent[1], "decision": decision, "class": cls,
            "reviewed_by": reviewed_by, "reviewed_at": reviewed_at,
        })
    )  # fmt: skip
    if decision != "duplicate":
        label = cls if cls in TRAINABLE_LABELS else "other"
        label_store.set_label(connection, video_id, track_id, label, reviewed_by, reviewed_at)
    return {"decision": decision, "class": cls}


def reviewed_share(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> dict[str, tuple[int, int]]:
    """``{camera_id: (reviewed, counted)}``: of the crossings that count (``counted_crossings``, crossings in
    [start, end)), how many a person has reviewed; cameras with no counted crossing are left out."""
    k = counted_crossings.c
    statement = (
        sa.select(videos.c.camera_id, sa.func.count(), sa.func.count().filter(k.reviewed))
        .join_from(counted_crossings, videos, videos.c.video_id == k.video_id)
        .group_by(videos.c.camera_id)
    )
    if camera is not None:
        statement = statement.where(videos.c.camera_id == sa.bindparam("camera", camera, type_=sa.String()))
    if start is not None:
        statement = statement.where(k.ts >= sa.bindparam("start", start, type_=sa.DateTime()))
    if end is not None:
        statement = statement.where(k.ts < sa.bindparam("end", end, type_=sa.DateTime()))
    return {row[0]: (int(row[2]), int(row[1])) for row in connection.execute(statement).all()}
