"""Read-only queries behind the traffic-engineering reports (``app.report``): flows, O-D, dwell, trajectories.

Every value from the command line (camera id, time bounds, interval) reaches DuckDB as a bound parameter, never
as SQL text, so a camera id like ``x' OR 1=1 --`` matches no camera. Each function takes an open connection (one
transaction of :class:`app.store.database.Database`), fetches its result completely and returns plain Python
values: lists of dicts keyed by column name.

Time bounds are naive UTC datetimes (the store's convention), ``start`` inclusive and ``end`` exclusive; None is
no bound. ``camera`` None means every camera.

The aggregates come from the database's own macros so that reports and users' SQL agree: ``flows(bucket)``
(revision 0001) through ``flows_in(bucket, t_from, t_to)`` (0009), ``dwell_stats_in(t_from, t_to)`` and
``od_matrix_in(t_from, t_to)`` (revision 0002). Whatever counts crossings reads the view ``counted_crossings`` (0007,
behind ``flows`` and ``flows_in`` too), so a person's review of a crossing is in every report at once; without
reviews it holds the rows of ``line_crossings``. Speed statistics come from ``speed_stats_in`` (0004, reading that
view since 0010).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app.errors import ConfigError
from app.store.labels import has_stored_result
from app.store.reviews import counted_crossings, counted_visits
from app.store.schema import calibrations, cameras, line_crossings, track_points, tracks, videos, zones

Rows = list[dict[str, Any]]

_FLOWS_COLUMNS = ("camera_id", "line_id", "direction", "class", "interval_start", "vehicles")
SPEED_COLUMNS = (
    "camera_id",
    "line_id",
    "direction",
    "class",
    "vehicles",
    "mean_speed_kmh",
    "p15_speed_kmh",
    "p50_speed_kmh",
    "p85_speed_kmh",
    "max_speed_kmh",
)
DWELL_COLUMNS = (
    "camera_id",
    "zone_id",
    "class",
    "visits",
    "truncated_visits",
    "mean_dwell_s",
    "p50_dwell_s",
    "p85_dwell_s",
    "max_dwell_s",
)
_OD_COLUMNS = ("camera_id", "from_zone", "to_zone", "class", "vehicles")


def _fetch(connection: Connection, statement: sa.Executable) -> Rows:
    return [dict(row) for row in connection.execute(statement).mappings().all()]


def _time(name: str, value: datetime | None) -> sa.BindParameter:
    return sa.bindparam(name, value, type_=sa.DateTime())


def _camera_filter(column: sa.ColumnElement, camera: str | None) -> sa.ColumnElement[bool]:
    return sa.true() if camera is None else column == sa.bindparam("camera", camera, type_=sa.String())


def _period_filter(
    start: datetime | None, end: datetime | None, column: sa.ColumnElement, last: sa.ColumnElement | None = None
) -> sa.ColumnElement[bool]:
    """Rows in [start, end) by ``column`` (a bound that is None is no bound); with ``last``, rows whose
    [column, last] overlaps the period (``last >= start`` and ``column < end``)."""
    bounds = []
    if start is not None:
        bounds.append((column if last is None else last) >= _time("start", start))
    if end is not None:
        bounds.append(column < _time("end", end))
    return sa.and_(sa.true(), *bounds)


def _period_macro(
    connection: Connection,
    macro: str,
    columns: tuple[str, ...],
    order: tuple[str, ...],
    camera: str | None,
    start: datetime | None,
    end: datetime | None,
    *leading: sa.ColumnElement,
) -> Rows:
    """The rows of the table macro ``macro(*leading, t_from, t_to)`` over [start, end), of ``camera`` (None: every
    camera), with its ``columns`` and sorted by the columns ``order``."""
    table = getattr(sa.func, macro)(*leading, _time("start", start), _time("end", end)).table_valued(*columns)
    statement = (
        sa.select(*(table.c[name] for name in columns))
        .where(_camera_filter(table.c.camera_id, camera))
        .order_by(*(table.c[name] for name in order))
    )
    return _fetch(connection, statement)


def flow_counts(
    connection: Connection,
    interval_min: int,
    camera: str | None = None,
    start: datetime | None = None,
    end: datetime | None = None,
) -> Rows:
    """Vehicles per interval from the ``flows_in(bucket, t_from, t_to)`` macro (``flows(bucket)`` read only over
    its period), with a bound interval of ``interval_min`` minutes.

    Rows ``{camera_id, line_id, direction, class, interval_start, vehicles}`` of intervals with at least one
    crossing; ``start``/``end`` filter on ``interval_start`` (pass interval boundaries for whole intervals).
    Sorted by camera, line, direction, interval, class.
    """
    bucket = sa.func.to_minutes(sa.bindparam("interval_min", int(interval_min), type_=sa.BigInteger()))
    order = ("camera_id", "line_id", "direction", "interval_start", "class")
    return _period_macro(connection, "flows_in", _FLOWS_COLUMNS, order, camera, start, end, bucket)


def count_lines(connection: Connection, camera: str | None = None) -> Rows:
    """The count lines of the zones table with their direction names: ``{camera_id, line_id, directions}``.

    ``directions`` is the list ``[left_to_right, right_to_left]`` of the camera file (SPEC 6). Sorted by camera
    and line id.
    """
    statement = (
        sa.select(zones.c.camera_id, zones.c.zone_id.label("line_id"), zones.c.directions)
        .where(zones.c.kind == "line", _camera_filter(zones.c.camera_id, camera))
        .order_by(zones.c.camera_id, zones.c.zone_id)
    )
    return _fetch(connection, statement)


def od_zones(connection: Connection, camera: str | None = None) -> Rows:
    """Polygons with an origin or destination role: ``{camera_id, zone_id, roles}``, by camera and zone id."""
    roles = zones.c.roles
    statement = (
        sa.select(zones.c.camera_id, zones.c.zone_id, roles)
        .where(
            zones.c.kind == "polygon",
            _camera_filter(zones.c.camera_id, camera),
            sa.or_(sa.func.list_contains(roles, "origin"), sa.func.list_contains(roles, "destination")),
        )
        .order_by(zones.c.camera_id, zones.c.zone_id)
    )
    return _fetch(connection, statement)


def camera_places(connection: Connection) -> dict[str, dict[str, set[str]]]:
    """What each camera with stored zones can count (its camera file as last processed): ``{camera: {line_id:
    {direction}}}`` for its count lines, and under the key ``None`` the ids of its polygons (the zones of
    movements)."""
    rows = connection.execute(sa.select(zones.c.camera_id, zones.c.zone_id, zones.c.kind, zones.c.directions)).all()
    places: dict[str, dict[Any, set[str]]] = {}
    for camera_id, zone_id, kind, directions in rows:
        camera = places.setdefault(camera_id, {None: set()})
        if kind == "line":
            camera[zone_id] = set(directions or ())
        else:
            camera[None].add(zone_id)
    return places


def camera_zones(connection: Connection, camera: str) -> tuple[dict[str, Any] | None, Rows]:
    """A camera's row ``{camera_id, name, width, height}`` (None when unknown) and all its zones rows.

    Zone rows: ``{zone_id, kind, geometry_wkt, directions, roles, classes}`` in the pixels of the camera's
    width x height, lines first, then by zone id.
    """
    row = (
        connection.execute(
            sa.select(cameras.c.camera_id, cameras.c.name, cameras.c.width, cameras.c.height).where(
                cameras.c.camera_id == sa.bindparam("camera", camera, type_=sa.String())
            )
        )
        .mappings()
        .one_or_none()
    )
    statement = (
        sa.select(
            zones.c.zone_id, zones.c.kind, zones.c.geometry_wkt, zones.c.directions, zones.c.roles, zones.c.classes
        )
        .where(zones.c.camera_id == sa.bindparam("camera", camera, type_=sa.String()))
        .order_by(zones.c.kind, zones.c.zone_id)
    )
    return (dict(row) if row is not None else None), _fetch(connection, statement)


def camera_videos(connection: Connection, camera: str | None = None) -> Rows:
    """Completely stored videos: ``{camera_id, video_id, path, sha256, recorded_at, fps, frame_count, width,
    height, points_pruned_at, last_track_ts}``, oldest recording first. A video being processed again counts while
    its previous result is stored (its crossings are counted meanwhile, so its minutes of video are too).

    ``last_track_ts`` (the end of the video's last track) stands in for the video's end when ``fps`` or
    ``frame_count`` is unknown (tracks imported from a MOT file).
    """
    last_ts = sa.select(sa.func.max(tracks.c.last_ts)).where(tracks.c.video_id == videos.c.video_id).scalar_subquery()
    v = videos.c
    statement = (
        sa.select(
            v.camera_id,
            v.video_id,
            v.path,
            v.sha256,
            v.recorded_at,
            v.fps,
            v.frame_count,
            v.width,
            v.height,
            v.points_pruned_at,
            last_ts.label("last_track_ts"),
        )
        .where(
            has_stored_result(),
            _camera_filter(v.camera_id, camera),
        )
        .order_by(v.camera_id, v.recorded_at, v.video_id)
    )
    return _fetch(connection, statement)


def dwell_stats(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> Rows:
    """Dwell statistics per camera, zone and class from ``dwell_stats_in`` (visits entered in [start, end)).

    Rows ``{camera_id, zone_id, class, visits, truncated_visits, mean_dwell_s, p50_dwell_s, p85_dwell_s,
    max_dwell_s}``; statistics are over completed visits (truncated ones are only counted), NULL when none.
    """
    order = ("camera_id", "zone_id", "class")
    return _period_macro(connection, "dwell_stats_in", DWELL_COLUMNS, order, camera, start, end)


def dwell_times(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> Rows:
    """Every completed visit's ``{camera_id, zone_id, class, dwell_s}`` (visits entered in [start, end)), as the
    reviews leave them (``counted_visits``, the visits ``dwell_stats_in`` reads)."""
    z = counted_visits.c
    statement = (
        sa.select(videos.c.camera_id, z.zone_id, z["class"], z.dwell_s)
        .join_from(counted_visits, videos, z.video_id == videos.c.video_id)
        .where(
            _camera_filter(videos.c.camera_id, camera),
            sa.func.coalesce(z.truncated, sa.false()) == sa.false(),
            z.dwell_s.is_not(None),
            _period_filter(start, end, z.enter_ts),
        )
        .order_by(videos.c.camera_id, z.zone_id, z.dwell_s)
    )
    return _fetch(connection, statement)


def od_counts(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> Rows:
    """Vehicles per origin, destination and class from ``od_matrix_in`` (movements started in [start, end)).

    Rows ``{camera_id, from_zone, to_zone, class, vehicles}``, sorted.
    """
    order = ("camera_id", "from_zone", "to_zone", "class")
    return _period_macro(connection, "od_matrix_in", _OD_COLUMNS, order, camera, start, end)


def camera_ids(connection: Connection) -> list[str]:
    """Every camera the database knows (from ``cameras`` and ``videos``), sorted."""
    statement = sa.union(sa.select(cameras.c.camera_id), sa.select(videos.c.camera_id))
    return sorted(row[0] for row in connection.execute(statement).all())


def check_camera(connection: Connection, camera: str | None) -> None:
    """Refuse a camera id that no camera or video row of the database has (None: every camera, always fine)."""
    if camera is None:
        return
    known = camera_ids(connection)
    if camera not in known:
        listed = ", ".join(known[:10]) + (", ..." if len(known) > 10 else "")
        raise ConfigError(f"--camera: unknown camera {camera!r} (the database has {listed or 'no cameras'})")


def speed_stats(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> Rows:
    """Speed statistics per camera, line, direction and class from ``speed_stats_in`` (counted crossings in
    [start, end): reviews applied, revision 0010).

    Rows ``{camera_id, line_id, direction, class, vehicles, mean_speed_kmh, p15_speed_kmh, p50_speed_kmh,
    p85_speed_kmh, max_speed_kmh}`` over crossings with a speed, sorted.
    """
    order = ("camera_id", "line_id", "direction", "class")
    return _period_macro(connection, "speed_stats_in", SPEED_COLUMNS, order, camera, start, end)


def crossing_speeds(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> Rows:
    """Every counted crossing (``counted_crossings``) with a speed: ``{camera_id, line_id, direction, class,
    speed_kmh}`` (crossings in [start, end)), sorted by camera, line, direction and speed."""
    c = counted_crossings.c
    statement = (
        sa.select(videos.c.camera_id, c.line_id, c.direction, c["class"], c.speed_kmh)
        .join_from(counted_crossings, videos, c.video_id == videos.c.video_id)
        .where(_camera_filter(videos.c.camera_id, camera), c.speed_kmh.is_not(None), _period_filter(start, end, c.ts))
        .order_by(videos.c.camera_id, c.line_id, c.direction, c.speed_kmh)
    )
    return _fetch(connection, statement)


def speed_warnings(connection: Connection, camera: str | None = None) -> dict[str, list[str] | None]:
    """What ``zones validate`` warns of each calibrated camera's speeds (``calibrations.speed_warnings``), by
    camera: a list (empty: none), or None for a calibration stored before revision 0015."""
    statement = (
        sa.select(calibrations.c.camera_id, calibrations.c.speed_warnings)
        .where(_camera_filter(calibrations.c.camera_id, camera))
        .order_by(calibrations.c.camera_id)
    )
    return {
        row.camera_id: None if row.speed_warnings is None else list(row.speed_warnings)
        for row in connection.execute(statement)
    }


def dropped_speeds(
    connection: Connection, camera: str | None = None, start: datetime | None = None, end: datetime | None = None
) -> int:
    """How many crossings in [start, end) had their speed dropped as beyond ``[analytics] max_speed_kmh``
    (``dropped_speed_kmh`` set, ``speed_kmh`` NULL)."""
    c = line_crossings.c
    statement = (
        sa.select(sa.func.count())
        .select_from(line_crossings.join(videos, c.video_id == videos.c.video_id))
        .where(
            _camera_filter(videos.c.camera_id, camera),
            c.dropped_speed_kmh.is_not(None),
            _period_filter(start, end, c.ts),
        )
    )
    return int(connection.execute(statement).scalar_one())


def trajectories(
    connection: Connection,
    camera: str,
    start: datetime | None = None,
    end: datetime | None = None,
    max_tracks: int = 300,
) -> Rows:
    """Boxes of up to ``max_tracks`` tracks of a camera that overlap [start, end), for drawing trajectories.

    Tracks are picked by a hash of (video_id, track_id), so the sample is the same every time and spread over
    the period. Rows ``{video_id, track_id, class, frame, x1, y1, x2, y2}`` (class: the track's vote), sorted by
    video, track and frame.
    """
    t = tracks.c
    picked = (
        sa.select(t.video_id, t.track_id, t["class"])
        .join_from(tracks, videos, t.video_id == videos.c.video_id)
        .where(
            videos.c.camera_id == sa.bindparam("camera", camera, type_=sa.String()),
            _period_filter(start, end, t.first_ts, last=t.last_ts),
        )
        .order_by(sa.func.hash(t.video_id, t.track_id), t.video_id, t.track_id)
        .limit(sa.bindparam("max_tracks", int(max_tracks), type_=sa.BigInteger()))
        .subquery("picked")
    )
    p = track_points.c
    statement = (
        sa.select(p.video_id, p.track_id, picked.c["class"], p.frame, p.x1, p.y1, p.x2, p.y2)
        .join_from(track_points, picked, sa.and_(p.video_id == picked.c.video_id, p.track_id == picked.c.track_id))
        .order_by(p.video_id, p.track_id, p.frame)
    )
    return _fetch(connection, statement)


def find_video(connection: Connection, path: str | None = None, sha256: str | None = None) -> dict[str, Any] | None:
    """The stored video with this path (as recorded) or, failing that, this content hash; None when neither is known.

    Returns ``{video_id, camera_id, path, sha256, status, recorded_at, fps, frame_count, width, height,
    points_pruned_at}``.
    """
    v = videos.c
    columns = (
        v.video_id,
        v.camera_id,
        v.path,
        v.sha256,
        v.status,
        v.recorded_at,
        v.fps,
        v.frame_count,
        v.width,
        v.height,
        v.points_pruned_at,
    )
    for column, value in ((v.path, path), (v.sha256, sha256)):
        if value is None:
            continue
        statement = (
            sa.select(*columns)
            .where(column == sa.bindparam("key", value, type_=sa.String()))
            .order_by(v.processed_at.desc().nulls_last())
            .limit(1)
        )
        row = connection.execute(statement).mappings().one_or_none()
        if row is not None:
            return dict(row)
    return None


def video_crossings(connection: Connection, video_id: int) -> Rows:
    """A video's counted line crossings (``counted_crossings``: as a person's review leaves them)
    ``{frame, line_id, direction, class}`` in frame order."""
    c = counted_crossings.c
    statement = (
        sa.select(c.frame, c.line_id, c.direction, c["class"])
        .where(c.video_id == sa.bindparam("video_id", int(video_id), type_=sa.BigInteger()))
        .order_by(c.frame, c.line_id, c.track_id)
    )
    return _fetch(connection, statement)


def video_track_classes(connection: Connection, video_id: int) -> dict[int, str]:
    """``{track_id: class}`` of a video's tracks (the confidence-weighted vote, SPEC 4)."""
    statement = sa.select(tracks.c.track_id, tracks.c["class"]).where(
        tracks.c.video_id == sa.bindparam("video_id", int(video_id), type_=sa.BigInteger())
    )
    return {int(row["track_id"]): row["class"] for row in connection.execute(statement).mappings().all()}
