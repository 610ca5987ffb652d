"""Manual counts and the tool's counts over the same windows: the queries behind ``audit import`` and
``report accuracy``.

Each function takes an open connection (one transaction of :class:`app.store.database.Database`) and returns
plain Python values. Time bounds are naive UTC, ``start`` inclusive and ``end`` exclusive, None for no bound; a
window belongs to a period when it starts inside it. Every value from the command line reaches DuckDB as a bound
parameter.

The tool's count of a window comes from the ``counted_crossings`` view (migrations 0007 and 0013: crossings as a
person's reviews leave them), so a crossing marked "counted twice", or of a track marked "not a vehicle", no longer
counts, and the crossings of a re-classed track count in its new class.

The tool's count of a turning movement comes from the ``movements`` table, as ``od_matrix_in`` (0002, 0013)
counts it: a movement belongs to a window when its ``start_ts`` (the track's first point in its origin zone) is in
it. Reviews are of line crossings, so they reach a movement through its track's verdict (its newest confirm,
reclass or not_vehicle: the view :data:`app.store.reviews.track_verdicts`, migration 0013): a track whose verdict
is "not a vehicle" makes no movement, one confirmed or re-classed counts in the verdict's class ("counted twice"
says that one crossing should not count, not that the track is no vehicle, so it leaves the movement as it is). As
for crossings, a review applies only while the stored track still spans its frames.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from datetime import datetime
from typing import Any

import pyarrow as pa
import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app.store.labels import on_its_track
from app.store.results import bulk_insert, duckdb_connection
from app.store.reviews import counted_crossings, current_reviews, track_verdicts
from app.store.schema import (
    classifier_training_tracks,
    crossing_reviews,
    line_crossings,
    manual_counts,
    manual_movement_counts,
    movements,
    tracks,
    videos,
)

ALL = "all"
"""``direction`` or ``class`` of a manual count that totals over them."""

TALLY_SOURCE = "tally"
"""``manual_counts.source`` of counts made with the page's tally mode."""


@dataclass(frozen=True)
class ManualCount:
    """One manual count: ``count`` vehicles crossed ``line_id`` in ``direction`` (or ``'all'``) of class ``cls``
    (or ``'all'``) during ``[start_ts, end_ts)`` (naive UTC)."""

    camera_id: str
    line_id: str
    direction: str
    cls: str
    start_ts: datetime
    end_ts: datetime
    count: int


@dataclass(frozen=True)
class MovementCount:
    """One manual turning-movement count: ``count`` vehicles of class ``cls`` (or ``'all'``) went from the origin
    zone ``from_zone`` to the destination zone ``to_zone`` with their movement starting in ``[start_ts, end_ts)``
    (naive UTC)."""

    camera_id: str
    from_zone: str
    to_zone: str
    cls: str
    start_ts: datetime
    end_ts: datetime
    count: int


def save_tally(
    connection: Connection,
    camera: str,
    line_id: str,
    start: datetime,
    end: datetime,
    counts: dict[tuple[str, str], int],
    imported_at: datetime,
) -> int:
    """Store a tally of one line over ``[start, end)`` (the page's tally mode) as ``manual_counts`` rows (source
    :data:`TALLY_SOURCE`).

    counts: ``{(direction, class): vehicles}``, one entry per direction and class tallied, zeros included (a
    class tallied as none is a count of 0, not a missing count). A row of the same camera, line, direction,
    class and interval is replaced. Returns the number of rows written.
    """
    if not start < end:
        raise ValueError(f"the tally window must end after it starts ({start} .. {end})")
    rows = [
        ManualCount(camera, line_id, direction, cls, start, end, int(vehicles))
        for (direction, cls), vehicles in sorted(counts.items())
    ]
    return replace_manual_counts(connection, rows, TALLY_SOURCE, imported_at).rows


@dataclass(frozen=True)
class Replaced:
    """What a store of count rows did: ``rows`` stored, ``replaced`` of them took the place of a stored row of the
    same key, ``changed`` of those with another count."""

    rows: int
    replaced: int = 0
    changed: int = 0


def replace_manual_counts(
    connection: Connection, counts: Sequence[ManualCount], source: str, imported_at: datetime
) -> Replaced:
    """Store ``counts``, each replacing any stored row with the same camera, line, direction, class and window."""
    return _replace(connection, manual_counts, counts, source, imported_at)


def replace_movement_counts(
    connection: Connection, counts: Sequence[MovementCount], source: str, imported_at: datetime
) -> Replaced:
    """Store ``counts`` (``manual_movement_counts``), each replacing any stored row with the same camera, movement,
    class and window."""
    return _replace(connection, manual_movement_counts, counts, source, imported_at)


def _replace(
    connection: Connection,
    table: sa.Table,
    counts: Sequence[ManualCount] | Sequence[MovementCount],
    source: str,
    imported_at: datetime,
) -> Replaced:
    """Store count rows in ``table``, whose columns are the rows' fields (``cls`` as ``class``), ``source`` and
    ``imported_at``, each replacing the stored row of the same key (every field but ``count``).

    The rows go to DuckDB as one Arrow table, matched against the stored ones by one join: a DELETE a row took
    2.5 minutes for 100,000 rows."""
    rows = [{("class" if k == "cls" else k): v for k, v in asdict(r).items()} for r in counts]
    if not rows:
        return Replaced(0)
    new = pa.Table.from_pylist([dict(row, source=source, imported_at=imported_at) for row in rows])
    keys = [name for name in rows[0] if name != "count"]
    raw = duckdb_connection(connection)
    view = f"_traffic_job_new_{table.name}"
    raw.register(view, new)
    given = sa.table(view, *(sa.column(name) for name in (*keys, "count")))
    same_key = sa.and_(*(table.c[k] == given.c[k] for k in keys))
    replaced, changed = connection.execute(
        sa.select(sa.func.count(), sa.func.count().filter(table.c["count"] != given.c["count"])).select_from(
            table.join(given, same_key)
        )
    ).one()
    connection.execute(table.delete().where(sa.exists().where(same_key)))
    raw.unregister(view)
    bulk_insert(connection, table, new)
    return Replaced(len(rows), int(replaced), int(changed))


def _period(column: sa.ColumnElement, start: datetime | None, end: datetime | None) -> list[sa.ColumnElement[bool]]:
    where = []
    if start is not None:
        where.append(column >= sa.bindparam("start", start, type_=sa.DateTime()))
    if end is not None:
        where.append(column < sa.bindparam("end", end, type_=sa.DateTime()))
    return where


def audited_windows(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> list[dict[str, Any]]:
    """Every manual count whose window starts in [start, end), with the tool's count over the same window.

    Rows ``{camera_id, line_id, direction, class, start_ts, end_ts, manual, source, counted, reviewed}``:
    ``counted`` is the number of ``counted_crossings`` of the camera's videos on that line with ``ts`` in the
    window, in that direction and class (every direction, every class, ``unknown`` included, where the manual
    row says ``all``); ``reviewed`` how many of those a person has reviewed. Sorted by camera, line, window,
    direction and class.
    """
    m, c = manual_counts.c, counted_crossings.c
    crossings = sa.select(videos.c.camera_id, c.line_id, c.direction, c["class"], c.ts, c.reviewed).join_from(
        counted_crossings, videos, videos.c.video_id == c.video_id
    ).subquery("c")  # fmt: skip
    k = crossings.c
    matches = sa.and_(
        k.camera_id == m.camera_id,
        k.line_id == m.line_id,
        k.ts >= m.start_ts,
        k.ts < m.end_ts,
        sa.or_(m.direction == ALL, k.direction == m.direction),
        sa.or_(m["class"] == ALL, k["class"] == m["class"]),
    )
    place = (m.line_id, m.direction)
    order = (m.camera_id, m.line_id, m.start_ts, m.end_ts, m.direction, m["class"])
    return _audited(connection, manual_counts, crossings, matches, k.ts, place, order, camera, start, end)


def review_confusion(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> list[dict[str, Any]]:
    """What the tool said against what a person saw, over the reviewed crossings with ``ts`` in [start, end).

    Only reviews that still apply count (their track still spans the frames it spanned when reviewed, as the
    ``counted_crossings`` view requires). Rows ``{camera_id, counted_class, decision, seen_class, crossings}``:
    ``counted_class`` is the crossing's class as the tool stored it, ``decision`` one of confirm, reclass,
    not_vehicle, duplicate, ``seen_class`` the review's class (None where the review has none), ``learnt`` whether
    the classifier ``classify apply`` gave the track's class learnt from its label (``classifier_training_tracks``:
    its counted class then repeats what the person said). Sorted.
    """
    r, c, learnt = crossing_reviews.c, line_crossings.c, classifier_training_tracks.c
    joined = (
        line_crossings.join(tracks, sa.and_(tracks.c.video_id == c.video_id, tracks.c.track_id == c.track_id))
        .join(crossing_reviews, current_reviews())
        .join(videos, videos.c.video_id == c.video_id)
        .outerjoin(classifier_training_tracks, sa.and_(learnt.video_id == c.video_id, learnt.track_id == c.track_id))
    )
    where = _period(c.ts, start, end)
    if camera is not None:
        where.append(videos.c.camera_id == sa.bindparam("camera", camera, type_=sa.String()))
    was_learnt = learnt.track_id.is_not(None)
    key = (videos.c.camera_id, c["class"], r.decision, r["class"], was_learnt)
    statement = (
        sa.select(
            videos.c.camera_id, c["class"].label("counted_class"), r.decision, r["class"].label("seen_class"),
            was_learnt.label("learnt"), sa.func.count().label("crossings"),
        )
        .select_from(joined)
        .where(*where)
        .group_by(*key)
        .order_by(*key)
    )  # fmt: skip
    return [dict(row) for row in connection.execute(statement).mappings().all()]


def counted_movements() -> sa.Subquery:
    """The tool's movements as the reviews leave them (module docstring): ``{camera_id, from_zone, to_zone, class,
    start_ts, reviewed}``, one row per movement still counted."""
    r, mv = crossing_reviews.c, movements.c
    reviewed_tracks = (
        sa.select(r.video_id, r.track_id)
        .join_from(crossing_reviews, tracks, on_its_track(crossing_reviews))
        .distinct()
        .subquery("reviewed_tracks")
    )
    seen, v = reviewed_tracks.c, track_verdicts.c
    return (
        sa.select(
            videos.c.camera_id, mv.from_zone, mv.to_zone,
            sa.case((v.decision.in_(("confirm", "reclass")) & v["class"].is_not(None), v["class"]),
                    else_=mv["class"]).label("class"),
            mv.start_ts, seen.video_id.is_not(None).label("reviewed"),
        )
        .join_from(movements, videos, videos.c.video_id == mv.video_id)
        .outerjoin(reviewed_tracks, sa.and_(seen.video_id == mv.video_id, seen.track_id == mv.track_id))
        .outerjoin(track_verdicts, sa.and_(v.video_id == mv.video_id, v.track_id == mv.track_id))
        .where(sa.func.coalesce(v.decision, "") != "not_vehicle")
        .subquery("m")
    )  # fmt: skip


def audited_movement_windows(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> list[dict[str, Any]]:
    """Every manual movement count whose window starts in [start, end), with the tool's count over the same window.

    Rows ``{camera_id, from_zone, to_zone, class, start_ts, end_ts, manual, source, counted, reviewed}``:
    ``counted`` is the number of the camera's movements (:func:`counted_movements`, reviews applied) from that
    origin to that destination, of that class (every class, ``unknown`` included, where the manual row says
    ``all``), starting in the window; ``reviewed`` how many of those a person has reviewed. Sorted by camera,
    movement, window and class.
    """
    m = manual_movement_counts.c
    counted = counted_movements()
    k = counted.c
    matches = sa.and_(
        k.camera_id == m.camera_id,
        k.from_zone == m.from_zone,
        k.to_zone == m.to_zone,
        k.start_ts >= m.start_ts,
        k.start_ts < m.end_ts,
        sa.or_(m["class"] == ALL, k["class"] == m["class"]),
    )
    place = (m.from_zone, m.to_zone)
    order = (m.camera_id, m.from_zone, m.to_zone, m.start_ts, m.end_ts, m["class"])
    return _audited(connection, manual_movement_counts, counted, matches, k.start_ts, place, order, camera, start, end)


def _audited(
    connection: Connection,
    manual: sa.Table,
    counted: sa.Subquery,
    matches: sa.ColumnElement[bool],
    counted_ts: sa.ColumnElement[Any],
    place: tuple[sa.Column[Any], ...],
    order: tuple[sa.Column[Any], ...],
    camera: str | None,
    start: datetime | None,
    end: datetime | None,
) -> list[dict[str, Any]]:
    """Each row of ``manual`` (a manual-count table) in the period, with how many ``counted`` rows ``matches`` it
    (``counted_ts`` non-NULL where one does) and how many of those a person reviewed; ``place`` is what the
    count is of (a line and direction, or a movement), between the camera and the class."""
    m = manual.c
    where = _period(m.start_ts, start, end)
    if camera is not None:
        where.append(m.camera_id == sa.bindparam("camera", camera, type_=sa.String()))
    key = (m.camera_id, *place, m["class"], m.start_ts, m.end_ts, m.count, m.source)
    statement = (
        sa.select(
            *key[:-2], m.count.label("manual"), m.source,
            sa.func.count(counted_ts).label("counted"),
            sa.func.count(counted_ts).filter(counted.c.reviewed).label("reviewed"),
        )
        .select_from(manual.outerjoin(counted, matches))
        .where(*where)
        .group_by(*key)
        .order_by(*order)
    )  # fmt: skip
    return [dict(row) for row in connection.execute(statement).mappings().all()]


def manual_count_sources(connection: Connection, camera: str | None = None) -> list[dict[str, Any]]:
    """What the stored manual counts came from: ``{camera_id, kind, source, rows, vehicles, first_start, last_end,
    imported_at}`` per camera, kind (``line`` or ``movement``) and source, newest import last."""
    out = []
    for kind, table in (("line", manual_counts), ("movement", manual_movement_counts)):
        m = table.c
        statement = sa.select(
            m.camera_id, sa.literal(kind).label("kind"), m.source, sa.func.count().label("rows"),
            sa.func.sum(m["count"]).label("vehicles"), sa.func.min(m.start_ts).label("first_start"),
            sa.func.max(m.end_ts).label("last_end"), sa.func.max(m.imported_at).label("imported_at"),
        ).group_by(m.camera_id, m.source)  # fmt: skip
        if camera is not None:
            statement = statement.where(m.camera_id == sa.bindparam("camera", camera, type_=sa.String()))
        out += [dict(row) for row in connection.execute(statement).mappings()]
    return sorted(out, key=lambda r: (r["camera_id"], r["imported_at"], r["kind"], r["source"]))


def delete_manual_counts(
    connection: Connection,
    camera: str,
    source: str | None = None,
    start: datetime | None = None,
    end: datetime | None = None,
) -> int:
    """Delete a camera's manual counts (line and movement), of one ``source`` or all, whose window starts in
    [start, end); returns how many rows went."""
    deleted = 0
    for table in (manual_counts, manual_movement_counts):
        m = table.c
        where = [m.camera_id == sa.bindparam("camera", camera, type_=sa.String()), *_period(m.start_ts, start, end)]
        if source is not None:
            where.append(m.source == sa.bindparam("source", source, type_=sa.String()))
        deleted += int(connection.execute(sa.select(sa.func.count()).select_from(table).where(*where)).scalar_one())
        connection.execute(table.delete().where(*where))
    return deleted


def overlapping_manual_counts(connection: Connection, counts: Sequence[ManualCount] | Sequence[MovementCount]) -> int:
    """How many stored manual counts of the same camera, place and class as one of ``counts`` cover part of its
    window without being that very window (which an import replaces): an hourly count beside quarter-hours,
    which the accuracy totals would then add twice."""
    if not counts:
        return 0
    movement = isinstance(counts[0], MovementCount)
    table = manual_movement_counts if movement else manual_counts
    place = ("from_zone", "to_zone") if movement else ("line_id", "direction")
    rows = [{("class" if k == "cls" else k): v for k, v in asdict(r).items()} for r in counts]
    new = pa.Table.from_pylist(rows)
    raw = duckdb_connection(connection)
    view = f"_traffic_job_overlap_{table.name}"
    raw.register(view, new)
    try:
        given = sa.table(view, *(sa.column(name) for name in ("camera_id", *place, "class", "start_ts", "end_ts")))
        m = table.c
        same_place = [m[k] == given.c[k] for k in ("camera_id", *place, "class")]
        overlap = sa.and_(
            *same_place,
            m.start_ts < given.c.end_ts,
            given.c.start_ts < m.end_ts,
            sa.or_(m.start_ts != given.c.start_ts, m.end_ts != given.c.end_ts),
        )
        stored = sa.select(m.camera_id).where(sa.exists().where(overlap)).subquery()
        return int(connection.execute(sa.select(sa.func.count()).select_from(stored)).scalar_one())
    finally:
        raw.unregister(view)
