"""A video's results: tracks, track points and events, written as one unit through DuckDB's Arrow path.

:func:`write_video_result` runs inside the caller's transaction: it deletes the video's old rows from every
per-video table, marks the video ``done`` and bulk-loads the new rows, so readers see either the previous result
or the new one, never a mixture and never a half-written video. Bulk loads register one Arrow stream a table on
the raw DuckDB connection under the caller's transaction and copy it with one ``INSERT ... SELECT``: the parts of
a result shard are read as DuckDB asks for them, so memory holds a few at a time, whatever the video's length.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from datetime import datetime
from itertools import chain
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app import STORED_CLASS_NAMES
from app.errors import DatabaseError
from app.store.arrow_tables import event_table, track_points_table, tracks_table
from app.store.manifest import delete_superseded, delete_video_rows, upsert_video
from app.store.schema import EVENT_TABLES, track_points, tracks, videos
from app.store.times import utc_now
from app.values import TrackPoints, TrackSummary, Video, VideoStatus

LOAD_MEMORY_MIN_MB = 32
LOAD_MEMORY_PER_THREAD_MB = 8
"""DuckDB's memory limit while :func:`bulk_insert` loads: at least 32 MB, 8 MB a DuckDB thread (an insert pins a
few blocks a thread; 16 MB failed with 16 threads)."""


def bulk_insert(
    connection: Connection, table: sa.Table, data: pa.Table | Iterable[pa.Table], video_id: int | None = None
) -> int:
    """Append ``data`` to ``table``: an Arrow table with ``table``'s columns, or an iterable of such tables of one
    schema (e.g. the row groups of a result shard), read as DuckDB asks for them. Returns the number of rows.

    The rows are scanned by DuckDB in place, as one Arrow stream registered once, and each column is cast to the
    declared type. One stream, not one registered table a part: a view dropped inside a transaction is kept,
    with the Arrow table it holds, until the transaction ends, so a video's parts would all stay in memory
    until its commit. With ``video_id``, a part holding another video's rows stops the load and raises
    ValueError (the caller's transaction then undoes the rows already appended).

    The load runs under a small DuckDB ``memory_limit`` (:data:`LOAD_MEMORY_MIN_MB`, more with more threads),
    reset to DuckDB's default after it: DuckDB keeps the blocks it has just written cached up to its limit (80 %
    of the RAM by default), so a day-long video's points would otherwise grow the landing by about 30 bytes a
    point (docs/long-videos.md).
    """
    parts = (part for part in ([data] if isinstance(data, pa.Table) else data) if part.num_rows)
    first = next(parts, None)
    if first is None:
        return 0
    schema = first.schema
    rest = chain([first], parts)
    del first
    loaded = 0
    foreign = False

    def batches() -> Iterator[pa.RecordBatch]:
        # An exception raised here would reach the caller wrapped in DuckDB's own error: the part is left out
        # and reported once the statement is done.
        nonlocal loaded, foreign
        for part in rest:
            if video_id is not None and _holds_other_video(part, video_id):
                foreign = True
                return
            loaded += part.num_rows
            yield from part.to_batches()

    raw = duckdb_connection(connection)
    view = f"_traffic_job_load_{table.name}"
    raw.register(view, pa.RecordBatchReader.from_batches(schema, batches()))
    source = sa.table(view, *(sa.column(name) for name in schema.names))
    select = sa.select(*(sa.cast(source.c[column.name], column.type).label(column.name) for column in table.columns))
    threads = raw.execute("SELECT current_setting('threads')").fetchone()[0]
    raw.execute(f"SET memory_limit = '{max(LOAD_MEMORY_MIN_MB, LOAD_MEMORY_PER_THREAD_MB * int(threads))}MB'")
    connection.execute(table.insert().from_select([column.name for column in table.columns], select))
    # Not in a finally: after a failed statement DuckDB refuses even these until rollback; the view and the
    # setting die with the DuckDB instance, which closes with the connection every transaction of Database closes.
    raw.execute("RESET memory_limit")  # DuckDB's default: the store sets no other (a printed limit is rounded)
    raw.unregister(view)
    if foreign:
        raise ValueError(f"{table.name} rows belong to another video than {video_id}")
    return loaded


def duckdb_connection(connection: Connection) -> Any:
    """The DuckDB connection under ``connection`` (for Arrow scans and fetches)."""
    raw = connection.connection.driver_connection
    if raw is None:
        raise DatabaseError("the database connection is closed")
    return raw


def _event_tables(video_id: int, recorded_at: datetime, events: Mapping[str, pa.Table]) -> dict[str, pa.Table]:
    unknown = sorted(set(events) - set(EVENT_TABLES))
    if unknown:
        raise ValueError(f"unknown event tables {unknown}; expected some of {sorted(EVENT_TABLES)}")
    return {name: event_table(EVENT_TABLES[name], video_id, recorded_at, data) for name, data in events.items()}


def write_video_result(
    connection: Connection,
    video: Video,
    summary: TrackSummary,
    points: TrackPoints,
    events: Mapping[str, pa.Table],
    run_id: int,
) -> None:
    """Replace everything stored for ``video`` with this result and mark it ``done`` (caller's transaction).

    ``events`` maps event table names (line_crossings, zone_visits, movements) to Arrow tables, see
    :func:`app.store.arrow_tables.event_table`; a table left out ends up empty for this video. Rows stored for
    older contents of the same path go in the same transaction (:func:`app.store.manifest.delete_superseded`).
    """
    # Convert first: a malformed input fails before anything is touched.
    write_video_tables(connection, video, result_tables(video, summary, points, events), run_id)


def result_tables(
    video: Video, summary: TrackSummary, points: TrackPoints, events: Mapping[str, pa.Table]
) -> dict[str, pa.Table]:
    """A video's rows as Arrow tables shaped like the store's, by table name (what a result shard holds)."""
    tables = {
        "tracks": tracks_table(video.video_id, video.start, summary),
        "track_points": track_points_table(video.video_id, video.start, points),
    }
    tables.update(_event_tables(video.video_id, video.start, events))
    return tables


_TABLES_BY_NAME = {"tracks": tracks, "track_points": track_points, **EVENT_TABLES}


def write_video_tables(
    connection: Connection, video: Video, data: Mapping[str, pa.Table | Iterable[pa.Table]], run_id: int
) -> None:
    """Replace everything stored for ``video`` with ``data`` (table name -> Arrow table of :func:`result_tables`,
    or an iterable of such tables, e.g. the row groups of a result shard, loaded one at a time) and mark it
    ``done``, in the caller's transaction. Rows of another video raise ValueError (before anything is touched
    for whole tables; for parts, when they come, and the caller's transaction then undoes the rest)."""
    unknown = sorted(set(data) - set(_TABLES_BY_NAME))
    if unknown:
        raise ValueError(f"unknown result tables {unknown}")
    for name, table in data.items():
        if isinstance(table, pa.Table):
            _check_video_id(name, table, video.video_id)
    tables = {_TABLES_BY_NAME[name]: table for name, table in data.items()}
    delete_superseded(connection, video)
    delete_video_rows(connection, video.video_id)
    upsert_video(
        connection,
        video,
        status=VideoStatus.DONE.value,
        error=None,
        run_id=run_id,
        processed_at=utc_now(),
        owner_pid=None,
        owner_host=None,
        points_pruned_at=None,
    )
    for table, rows in tables.items():
        bulk_insert(connection, table, rows, video.video_id)


def _check_video_id(name: str, table: pa.Table, video_id: int) -> None:
    if _holds_other_video(table, video_id):
        raise ValueError(f"{name} rows belong to another video than {video_id}")


def _holds_other_video(table: pa.Table, video_id: int) -> bool:
    return bool(table.num_rows) and bool(pc.any(pc.not_equal(table["video_id"], video_id)).as_py())


def _recorded_at(connection: Connection, video_id: int) -> datetime:
    row = connection.execute(sa.select(videos.c.recorded_at).where(videos.c.video_id == video_id)).one_or_none()
    if row is None:
        raise DatabaseError(f"video {video_id} is not in the database")
    return row.recorded_at


def write_events(connection: Connection, video_id: int, events: Mapping[str, pa.Table]) -> None:
    """Replace a stored video's events (all three event tables) with ``events`` (caller's transaction)."""
    tables = _event_tables(video_id, _recorded_at(connection, video_id), events)
    for name, table in EVENT_TABLES.items():
        connection.execute(table.delete().where(table.c.video_id == video_id))
        if name in tables:
            bulk_insert(connection, table, tables[name])


def has_events(connection: Connection, video_id: int) -> bool:
    """Whether a stored video has any event row (a crossing, dwell visit or movement)."""
    exists = [sa.exists().where(table.c.video_id == video_id) for table in EVENT_TABLES.values()]
    return bool(connection.execute(sa.select(sa.or_(*exists))).scalar())


def read_track_points(connection: Connection, video_id: int, track_ids: tuple[int, int] | None = None) -> TrackPoints:
    """A stored video's points sorted by (track_id, frame); ``t_seconds`` counts from its ``recorded_at``.
    track_ids: only the tracks with ids from the first to the second, both included."""
    return _read_points(connection, video_id, _recorded_at(connection, video_id), track_ids)


def _read_points(
    connection: Connection, video_id: int, recorded_at: datetime, track_ids: tuple[int, int] | None
) -> TrackPoints:
    class_id = sa.case({name: i for i, name in enumerate(STORED_CLASS_NAMES)}, value=track_points.c["class"], else_=-1)
    c = track_points.c
    where = c.video_id == video_id
    if track_ids is not None:
        where = where & c.track_id.between(*track_ids)
    statement = (
        sa.select(c.track_id, c.frame, c.ts, c.x1, c.y1, c.x2, c.y2, c.conf, class_id.label("class_id"), c.interpolated)
        .where(where)
        .order_by(c.track_id, c.frame)
    )
    # Fetch column-wise through Arrow; a million points as Python rows would take seconds. Values stay bound
    # parameters, as everywhere in the store.
    compiled = statement.compile(dialect=connection.dialect)
    parameters = [compiled.params[name] for name in compiled.positiontup or []]
    data = duckdb_connection(connection).sql(str(compiled), params=parameters).to_arrow_table()
    column = {name: data[name].to_numpy() for name in data.column_names}
    base = np.datetime64(recorded_at, "us").astype(np.int64)
    micros = column["ts"].astype("datetime64[us]").astype(np.int64)
    return TrackPoints(
        track_id=column["track_id"].astype(np.int64),
        frame=column["frame"].astype(np.int64),
        t_seconds=(micros - base) / 1e6,
        xyxy=np.stack([column[k] for k in ("x1", "y1", "x2", "y2")], axis=1).astype(np.float32),
        conf=column["conf"].astype(np.float32),
        cls=column["class_id"].astype(np.int64),
        interpolated=column["interpolated"].astype(bool),
    )


def iter_track_points(connection: Connection, video_id: int, points_per_part: int) -> Iterator[TrackPoints]:
    """A stored video's points (:func:`read_track_points`) in parts of whole tracks, each of at most
    ``points_per_part`` points unless one track alone has more: what a re-analysis holds at a time."""
    c = track_points.c
    counts = connection.execute(
        sa.select(c.track_id, sa.func.count()).where(c.video_id == video_id).group_by(c.track_id).order_by(c.track_id)
    ).all()
    if not counts:
        return
    recorded_at = _recorded_at(connection, video_id)  # once for every part
    first, last, held = counts[0][0], counts[0][0], 0
    for track_id, n in counts:
        if held and held + n > points_per_part:
            yield _read_points(connection, video_id, recorded_at, (first, last))
            first, held = track_id, 0
        last = track_id
        held += n
    yield _read_points(connection, video_id, recorded_at, (first, last))


def read_track_summary(connection: Connection, video_id: int) -> TrackSummary:
    """A stored video's ``tracks`` rows as a TrackSummary (times relative to its ``recorded_at``)."""
    recorded_at = _recorded_at(connection, video_id)
    class_id = sa.case({name: i for i, name in enumerate(STORED_CLASS_NAMES)}, value=tracks.c["class"], else_=-1)
    c = tracks.c
    rows = connection.execute(
        sa.select(c.track_id, class_id, c.first_frame, c.last_frame, c.first_ts, c.last_ts, c.n_points, c.mean_conf)
        .where(c.video_id == video_id)
        .order_by(c.track_id)
    ).all()

    def seconds(moment: datetime) -> float:
        return (moment - recorded_at).total_seconds()

    return TrackSummary.from_rows(
        [(tid, cls, first, last, seconds(t0), seconds(t1), n, conf) for tid, cls, first, last, t0, t1, n, conf in rows]
    )
