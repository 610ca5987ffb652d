"""Track values (numpy arrays) and event tables turned into Arrow tables shaped exactly like the store's tables.

Arrow is the bulk path into DuckDB (SPEC section 5): these tables are registered on the DuckDB connection and
copied with one ``INSERT ... SELECT``, column-wise, without a Python loop over rows.

The store knows rows, not stages: analytics' events reach :func:`event_table` as columns named like the table's
(:func:`app.job.event_rows.event_tables` lays them out). Conversions: class ids become names from
:data:`app.CLASS_NAMES` (``'unknown'`` for -1 or any id outside it); seconds since the start of the video become
``TIMESTAMP`` (microseconds, naive UTC: an aware ``recorded_at`` is converted to UTC) by adding ``recorded_at``.
"""

from __future__ import annotations

from dataclasses import replace
from datetime import datetime

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import sqlalchemy as sa

from app.common.columns import class_names
from app.store.times import naive_utc
from app.values import TrackPoints, TrackSummary


def timestamps(recorded_at: datetime, seconds: np.ndarray) -> pa.Array:
    """(N,) seconds since ``recorded_at`` (naive UTC) -> (N,) timestamps in microseconds (NaN -> NULL)."""
    seconds = np.asarray(seconds, np.float64)
    base = np.datetime64(naive_utc(recorded_at), "us").astype(np.int64)
    missing = np.isnan(seconds)
    micros = base + np.rint(np.where(missing, 0.0, seconds) * 1e6).astype(np.int64)
    return pa.array(micros, pa.timestamp("us"), mask=missing if missing.any() else None)


def stored_times(points: TrackPoints, summary: TrackSummary) -> tuple[TrackPoints, TrackSummary]:
    """``points`` and ``summary`` with their times in whole microseconds, as :func:`timestamps` stores them and
    :func:`app.store.results.read_track_points` reads them back: events computed from these are the very rows a
    re-analysis computes from the stored tracks (a frame time such as 18 / 29.97 s is no whole microsecond)."""

    def whole_us(seconds: np.ndarray) -> np.ndarray:
        return np.rint(np.asarray(seconds, np.float64) * 1e6) / 1e6

    return (
        replace(points, t_seconds=whole_us(points.t_seconds)),
        replace(summary, first_t=whole_us(summary.first_t), last_t=whole_us(summary.last_t)),
    )


def _constant(value: int, n: int) -> pa.Array:
    return pa.array(np.full(n, value, np.int64))


def track_points_table(video_id: int, recorded_at: datetime, points: TrackPoints) -> pa.Table:
    """The ``track_points`` rows of one video: (M,) rows in the order of ``points``."""
    n = len(points)
    xyxy = np.asarray(points.xyxy, np.float32)
    return pa.table(
        {
            "video_id": _constant(video_id, n),
            "track_id": pa.array(np.asarray(points.track_id, np.int64)),
            "frame": pa.array(np.asarray(points.frame, np.int64)),
            "ts": timestamps(recorded_at, points.t_seconds),
            "x1": pa.array(np.ascontiguousarray(xyxy[:, 0])),
            "y1": pa.array(np.ascontiguousarray(xyxy[:, 1])),
            "x2": pa.array(np.ascontiguousarray(xyxy[:, 2])),
            "y2": pa.array(np.ascontiguousarray(xyxy[:, 3])),
            "conf": pa.array(np.asarray(points.conf, np.float32)),
            "class": class_names(points.cls),
            "interpolated": pa.array(np.asarray(points.interpolated, bool)),
        }
    )


def tracks_table(video_id: int, recorded_at: datetime, summary: TrackSummary) -> pa.Table:
    """The ``tracks`` rows of one video: (K,) rows, one per track."""
    n = len(summary)
    return pa.table(
        {
            "video_id": _constant(video_id, n),
            "track_id": pa.array(np.asarray(summary.track_id, np.int64)),
            "class": class_names(summary.cls),
            "first_frame": pa.array(np.asarray(summary.first_frame, np.int64)),
            "last_frame": pa.array(np.asarray(summary.last_frame, np.int64)),
            "first_ts": timestamps(recorded_at, summary.first_t),
            "last_ts": timestamps(recorded_at, summary.last_t),
            "n_points": pa.array(np.asarray(summary.n_points, np.int32)),
            "mean_conf": pa.array(np.asarray(summary.mean_conf, np.float32)),
        }
    )


def event_table(table: sa.Table, video_id: int, recorded_at: datetime, events: pa.Table) -> pa.Table:
    """An event table (one video's events, column by column) checked and completed to the columns of ``table``.

    ``events`` has the table's columns by name (extra or missing columns are an error), except that
    ``video_id`` may be left out (it is filled in; if present it must equal ``video_id``), and so may a column
    the schema marks ``info={"optional": True}`` (it is NULL: ``line_crossings.speed_kmh`` of an uncalibrated
    camera, or of a shard written before speeds); ``class`` may hold ids instead of names; a timestamp column
    may hold float seconds since the start of the video instead.
    """
    names = [column.name for column in table.columns]
    optional = {column.name for column in table.columns if column.info.get("optional")}
    extra = sorted(set(events.column_names) - set(names))
    missing = sorted(set(names) - set(events.column_names) - {"video_id"} - optional)
    if extra or missing:
        raise ValueError(f"{table.name} events: unexpected columns {extra}, missing columns {missing}")
    n = events.num_rows
    arrays: dict[str, pa.Array | pa.ChunkedArray] = {}
    for column in table.columns:
        if column.name == "video_id":
            if "video_id" in events.column_names and n and pc.any(pc.not_equal(events["video_id"], video_id)).as_py():
                raise ValueError(f"{table.name} events belong to another video than {video_id}")
            arrays["video_id"] = _constant(video_id, n)
            continue
        if column.name not in events.column_names:  # an optional column left out
            arrays[column.name] = pa.nulls(n, pa.float64())
            continue
        values = events[column.name]
        if column.name == "class" and pa.types.is_integer(values.type):
            values = class_names(pc.fill_null(values, -1).to_numpy(zero_copy_only=False))
        elif isinstance(column.type, sa.DateTime) and pa.types.is_floating(values.type):
            values = timestamps(recorded_at, values.to_numpy(zero_copy_only=False))
        arrays[column.name] = values
    return pa.table(arrays)
