"""A person's review of counted crossings: the queries of the page's review grid (its tallies are manual counts,
:func:`app.store.audits.save_tally`).

A review row (``crossing_reviews``, migration 0007) is keyed like its crossing by ``video_id, track_id, line_id,
frame`` and keeps the extent its track had; it counts only while the stored track still spans those frames, so a
rerun that reuses the track id does not inherit it. A decision that judges the vehicle (``confirm``, ``reclass``,
``not_vehicle``) holds for the whole track: the track's newest such decision is its verdict (:data:`track_verdicts`,
migration 0013), and every crossing of the track counts in the verdict's class, or not at all for ``not_vehicle``.
``duplicate`` is about its own crossing only. The view ``counted_crossings`` applies the reviews; the review grid
reads ``line_crossings`` itself, so that a crossing marked ``duplicate`` or ``not_vehicle`` stays on the grid (and
can be changed back).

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
from app.store.schema import crossing_reviews, line_crossings, track_labels, tracks, videos, zones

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

counted_visits = sa.table(
    "counted_visits",
    *(sa.column(name) for name in ("video_id", "track_id", "zone_id", "enter_ts", "exit_ts", "dwell_s", "truncated",
                                   "class")),
)  # fmt: skip
"""The view ``counted_visits`` (migration 0016): ``zone_visits`` as the verdicts on their vehicles leave them."""


def current_reviews() -> sa.ColumnElement[bool]:
    """Join condition: a review, the crossing it is about, and the stored track it still belongs to."""
    r, c = crossing_reviews.c, line_crossings.c
    return sa.and_(
        r.video_id == c.video_id, r.track_id == c.track_id, r.line_id == c.line_id, r.frame == c.frame,
        r.first_frame == tracks.c.first_frame, r.last_frame == tracks.c.last_frame,
    )  # fmt: skip


JUDGING: tuple[str, ...] = ("confirm", "reclass", "not_vehicle")
"""Decisions about the vehicle itself, which hold for every crossing of its track (``duplicate`` does not)."""


track_verdicts = sa.table(
    "track_verdicts",
    *(sa.column(name) for name in ("video_id", "track_id", "decision", "class", "reviewed_by", "reviewed_at")),
)
"""The view ``track_verdicts`` (migration 0013): per stored track that a person has judged, the newest decision in
:data:`JUDGING` of its reviews that still fit the track's extent (ties broken by line and frame), with its class,
who made it and when. ``counted_crossings`` and ``od_matrix_in`` apply it to all the track's crossings and its
movement."""


def counts_as(verdict: str | None, verdict_class: str | None, counted_class: str | None) -> str | None:
    """The class a crossing counts as: its track's verdict's for ``confirm`` or ``reclass``, else the tool's."""
    return verdict_class if verdict in ("confirm", "reclass") and verdict_class is not None else counted_class


class ReviewChanged(Exception):
    """A ``confirm`` of what a page showed, when the vehicle was decided on since (in another tab)."""


def review_filters(connection: Connection) -> dict[str, list[str]]:
    """What the grid's filters offer, from the stored crossings (:func:`~app.store.labels.has_stored_result`):
    ``{"cameras", "lines", "classes"}``."""
    rows = connection.execute(
        sa.select(videos.c.camera_id, line_crossings.c.line_id, line_crossings.c["class"])
        .join_from(line_crossings, videos, videos.c.video_id == line_crossings.c.video_id)
        .where(label_store.has_stored_result())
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
    """One page of the stored line crossings (:func:`~app.store.labels.has_stored_result`) and the number the
    filters match.

    Heavy classes (:data:`HEAVY_CLASSES`) first, then by time. ``cls`` and the ordering use the class the tool
    counted (so a decision does not move a crossing between pages); ``reviewed`` is one of
    :data:`REVIEW_FILTERS`. Each card: video_id, track_id, first_frame, last_frame, camera_id, line_id, direction,
    frame, ts, counted_class, class (as it counts now, after its track's verdict), decision and reviewed_class (the
    decision on this crossing and the class it stored; None: not reviewed), reviewed_by, verdict (the track's,
    :data:`track_verdicts`; None: not judged).
    """
    if reviewed not in REVIEW_FILTERS:
        raise ValueError(f"reviewed {reviewed!r} must be one of {', '.join(REVIEW_FILTERS)}")
    c, r, v = line_crossings.c, crossing_reviews.c, track_verdicts.c
    joined = (
        line_crossings.join(videos, videos.c.video_id == c.video_id)
        .join(tracks, sa.and_(tracks.c.video_id == c.video_id, tracks.c.track_id == c.track_id))
        .outerjoin(crossing_reviews, current_reviews())
        .outerjoin(track_verdicts, sa.and_(v.video_id == c.video_id, v.track_id == c.track_id))
    )
    where = [label_store.has_stored_result()]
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
            r["class"].label("reviewed_class"), r.reviewed_by, v.decision.label("verdict"),
            v["class"].label("verdict_class"),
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
        card["class"] = counts_as(card["verdict"], card.pop("verdict_class"), card["counted_class"])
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
    shown: tuple[str | None, str | None] | None = None,
) -> dict[str, Any] | None:
    """Store (or replace) a person's decision on one crossing, and make the track's label follow it.

    crossing: ``(video_id, track_id, line_id, frame)`` of a stored crossing; extent: ``(first_frame,
    last_frame)`` of its track as the person saw it. ``cls`` is required for ``reclass`` (a name of
    :data:`app.STORED_CLASS_NAMES`) and ignored otherwise: ``confirm`` stores the class the crossing counts as,
    ``not_vehicle`` and ``duplicate`` none. ``shown``: for ``confirm``, the track's verdict and the class the page
    showed (``(None, "car")``: not judged, counted as a car), if known; when the vehicle was decided on since (in
    another tab: another verdict or class), :class:`ReviewChanged` is raised and nothing is written.

    A ``confirm``, ``reclass`` or ``not_vehicle`` is the track's verdict from now on (:data:`track_verdicts`). The
    track's label (``track_labels``, what ``classify train`` learns from) becomes the verdict's class (``other`` for
    ``not_vehicle`` and for a class the labels do not have). ``duplicate`` leaves the label alone (the vehicle is
    real, only counted twice there), unless it replaces this crossing's decision that set the label: the label then
    follows the track's remaining verdict, or is removed when none is left.

    Returns ``{decision, class, verdict, counts_as}`` as stored (``verdict`` and ``counts_as``: the track's verdict
    and the class its crossings count as now), or None when the crossing is not stored or its track no longer spans
    ``extent`` (re-detected since the person saw it): nothing is written then.
    """
    if decision not in DECISIONS:
        raise ValueError(f"decision {decision!r} must be one of {', '.join(DECISIONS)}")
    if decision == "reclass" and cls not in STORED_CLASS_NAMES:
        raise ValueError(f"class {cls!r} must be one of {', '.join(STORED_CLASS_NAMES)}")
    video_id, track_id, line_id, frame = crossing
    c, r = line_crossings.c, crossing_reviews.c
    found = connection.execute(
        sa.select(c["class"], tracks.c.first_frame, tracks.c.last_frame, r.decision, r.reviewed_by, r.reviewed_at)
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
        before = _verdict(connection, video_id, track_id)
        cls = counts_as(before["decision"], before["class"], found["class"])
        if shown is not None and shown != (before["decision"], cls):
            now = "not a vehicle" if before["decision"] == "not_vehicle" else (cls or "unknown")
            raise ReviewChanged(f"the vehicle was decided on since this page showed it (it is {now} now): reload")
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
    verdict = _verdict(connection, video_id, track_id)
    written_by_replaced = found["decision"] in JUDGING and _label_written_at(connection, video_id, track_id) == (
        found["reviewed_by"],
        found["reviewed_at"],
    )
    if decision != "duplicate" or written_by_replaced:
        _label_from_verdict(connection, (video_id, track_id), verdict)
    return {"decision": decision, "class": cls, "verdict": verdict["decision"],
            "counts_as": counts_as(verdict["decision"], verdict["class"], found["class"])}  # fmt: skip


def _verdict(connection: Connection, video_id: int, track_id: int) -> dict[str, Any]:
    """A track's verdict (:data:`track_verdicts`) as ``{decision, class, reviewed_by, reviewed_at}``, all None when
    the track is not judged."""
    v = track_verdicts.c
    row = connection.execute(
        sa.select(track_verdicts).where(v.video_id == video_id, v.track_id == track_id)
    ).mappings().first()  # fmt: skip
    names = ("decision", "class", "reviewed_by", "reviewed_at")
    return {name: None if row is None else row[name] for name in names}


def _label_written_at(connection: Connection, video_id: int, track_id: int) -> tuple[str, datetime] | None:
    """``(labelled_by, labelled_at)`` of a track's label row, None when it has none."""
    row = connection.execute(
        sa.select(track_labels.c.labelled_by, track_labels.c.labelled_at).where(
            track_labels.c.video_id == video_id, track_labels.c.track_id == track_id
        )
    ).first()
    return (row[0], row[1]) if row is not None else None


def _label_from_verdict(connection: Connection, track: tuple[int, int], verdict: dict[str, Any]) -> None:
    """Make a track's label the class of its verdict (``other`` for ``not_vehicle`` or an untrainable class), written
    by whoever made the verdict and when, so that the label row tells which review wrote it; with no verdict left,
    remove the label."""
    if verdict["decision"] is None:
        label_store.remove_label(connection, *track)
        return
    cls = verdict["class"]
    label = cls if verdict["decision"] != "not_vehicle" and cls in TRAINABLE_LABELS else "other"
    label_store.set_label(connection, track[0], track[1], label, verdict["reviewed_by"], verdict["reviewed_at"])


def reviews_of_lost_lines(connection: Connection, camera: str | None = None) -> list[dict[str, Any]]:
    """Reviews of crossings on lines their camera's file no longer has (renamed or removed since), of tracks still
    stored as reviewed: ``{camera_id, line_id, reviews, duplicates}`` by camera and line. Those crossings are gone,
    so a ``duplicate`` there no longer applies; a verdict on the vehicle still holds at its other lines."""
    r, v = crossing_reviews.c, videos.c
    line_zone = sa.exists().where(
        zones.c.camera_id == v.camera_id, zones.c.kind == "line", zones.c.zone_id == r.line_id
    )
    statement = (
        sa.select(
            v.camera_id,
            r.line_id,
            sa.func.count().label("reviews"),
            sa.func.count().filter(r.decision == "duplicate").label("duplicates"),
        )
        .select_from(crossing_reviews)
        .join(videos, v.video_id == r.video_id)
        .join(tracks, label_store.on_its_track(crossing_reviews))
        .where(~line_zone, sa.exists().where(zones.c.camera_id == v.camera_id))
        .group_by(v.camera_id, r.line_id)
        .order_by(v.camera_id, r.line_id)
    )
    if camera is not None:
        statement = statement.where(v.camera_id == sa.bindparam("camera", camera, type_=sa.String()))
    return [dict(row) for row in connection.execute(statement).mappings()]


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


def decisions_of_replaced_tracks(connection: Connection, video_ids: list[int]) -> list[dict[str, Any]]:
    """Of ``video_ids``, those holding crossing reviews or labels made on tracks they no longer store (a re-detect
    replaced the tracks, so the ids name other vehicles or none): ``{video_id, path, reviews, labels}``, by video.
    Such decisions are kept but no longer apply (each belongs to the track's extent when it was made)."""
    if not video_ids:
        return []

    def stale(table: sa.Table) -> sa.Select:
        c = table.c
        return (
            sa.select(c.video_id, sa.func.count().label("n"))
            .where(
                c.video_id.in_(sa.bindparam("ids", video_ids, expanding=True)),
                ~sa.exists().where(label_store.on_its_track(table)),
            )
            .group_by(c.video_id)
        )

    reviews, labels = stale(crossing_reviews).subquery(), stale(track_labels).subquery()
    statement = (
        sa.select(
            videos.c.video_id,
            videos.c.path,
            sa.func.coalesce(reviews.c.n, 0).label("reviews"),
            sa.func.coalesce(labels.c.n, 0).label("labels"),
        )
        .select_from(videos)
        .outerjoin(reviews, reviews.c.video_id == videos.c.video_id)
        .outerjoin(labels, labels.c.video_id == videos.c.video_id)
        .where(sa.or_(reviews.c.n.is_not(None), labels.c.n.is_not(None)))
        .order_by(videos.c.path)
    )
    return [dict(row) for row in connection.execute(statement).mappings()]
