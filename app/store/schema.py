"""SQLAlchemy Core tables mirroring the migrations, for building queries (never for creating the schema).

The schema itself is created and changed only by ``migrations/versions``; ``tests/store/test_migrations.py``
checks that these definitions and the migrated database agree column by column.

Units: timestamps are UTC (``TIMESTAMP`` without time zone, the project's convention from ``app.video.start_time``),
boxes are source pixels, ``dwell_s`` is seconds. ``class`` columns hold names from :data:`app.CLASS_NAMES`, or
``'unknown'``.
"""

from __future__ import annotations

import sqlalchemy as sa

metadata = sa.MetaData()

cameras = sa.Table(
    "cameras",
    metadata,
    sa.Column("camera_id", sa.String(), primary_key=True),
    sa.Column("name", sa.String()),
    sa.Column("width", sa.Integer()),
    sa.Column("height", sa.Integer()),
    sa.Column("zones_hash", sa.String()),
    sa.Column("updated_at", sa.DateTime()),
)

zones = sa.Table(
    "zones",
    metadata,
    sa.Column("camera_id", sa.String(), primary_key=True),
    sa.Column("zone_id", sa.String(), primary_key=True),
    sa.Column("kind", sa.String(), nullable=False),  # 'line' | 'polygon'
    sa.Column("geometry_wkt", sa.String(), nullable=False),
    sa.Column("directions", sa.ARRAY(sa.String())),
    sa.Column("roles", sa.ARRAY(sa.String())),
    sa.Column("classes", sa.ARRAY(sa.String())),
)

runs = sa.Table(
    "runs",
    metadata,
    sa.Column("run_id", sa.BigInteger(), server_default=sa.text("nextval('runs_run_id_seq')"), primary_key=True),
    sa.Column("started_at", sa.DateTime(), nullable=False),
    sa.Column("finished_at", sa.DateTime()),
    sa.Column("argv", sa.String()),  # JSON array of the command line
    sa.Column("config_json", sa.String()),
    sa.Column("version", sa.String()),
    sa.Column("status", sa.String(), nullable=False),  # running | ok | failed | interrupted (as the job reports it)
    sa.Column("videos_ok", sa.Integer()),
    sa.Column("videos_failed", sa.Integer()),
    sa.Column("videos_skipped", sa.Integer()),
    sa.Column("owner_pid", sa.Integer()),  # the process of the run (0006), to close runs whose process died
    sa.Column("owner_host", sa.String()),
    sa.Column("owner_started", sa.String()),  # app.common.processes.process_token of that process
)

videos = sa.Table(
    "videos",
    metadata,
    sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("camera_id", sa.String(), nullable=False),
    sa.Column("path", sa.String(), nullable=False),
    sa.Column("sha256", sa.String(64), nullable=False, unique=True),
    sa.Column("size_bytes", sa.BigInteger()),
    sa.Column("recorded_at", sa.DateTime()),
    sa.Column("start_source", sa.String()),  # filename | sidecar | mtime | ...
    sa.Column("fps", sa.Double()),
    sa.Column("frame_count", sa.BigInteger()),
    sa.Column("width", sa.Integer()),
    sa.Column("height", sa.Integer()),
    sa.Column("status", sa.String(), nullable=False),  # processing | done | failed
    sa.Column("error", sa.String()),
    sa.Column("processed_at", sa.DateTime()),
    sa.Column("run_id", sa.BigInteger()),
    sa.Column("model_sha256", sa.String()),
    sa.Column("config_hash", sa.String()),  # what the tracks depend on (JobConfig.tracking_hash)
    sa.Column("frames_decoded", sa.BigInteger()),
    sa.Column("owner_pid", sa.Integer()),
    sa.Column("owner_host", sa.String()),
    sa.Column("analytics_hash", sa.String()),  # what the events depend on besides tracks (AnalyticsConfig.rows_hash)
    sa.Column("points_pruned_at", sa.DateTime()),  # when `db prune` deleted its track points (0009); NULL: all there
    sa.Index("ix_videos_camera_recorded", "camera_id", "recorded_at"),
)

tracks = sa.Table(
    "tracks",
    metadata,
    sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("class", sa.String()),
    sa.Column("first_frame", sa.BigInteger()),
    sa.Column("last_frame", sa.BigInteger()),
    sa.Column("first_ts", sa.DateTime()),
    sa.Column("last_ts", sa.DateTime()),
    sa.Column("n_points", sa.Integer()),
    sa.Column("mean_conf", sa.REAL()),
)

track_points = sa.Table(
    "track_points",
    metadata,
    sa.Column("video_id", sa.BigInteger(), nullable=False),
    sa.Column("track_id", sa.BigInteger(), nullable=False),
    sa.Column("frame", sa.BigInteger(), nullable=False),
    sa.Column("ts", sa.DateTime(), nullable=False),
    sa.Column("x1", sa.REAL()),
    sa.Column("y1", sa.REAL()),
    sa.Column("x2", sa.REAL()),
    sa.Column("y2", sa.REAL()),
    sa.Column("conf", sa.REAL()),
    sa.Column("class", sa.String()),
    sa.Column("interpolated", sa.Boolean(), nullable=False, server_default=sa.false()),
)

line_crossings = sa.Table(
    "line_crossings",
    metadata,
    sa.Column("video_id", sa.BigInteger(), nullable=False),
    sa.Column("track_id", sa.BigInteger(), nullable=False),
    sa.Column("line_id", sa.String(), nullable=False),
    sa.Column("direction", sa.String()),
    sa.Column("frame", sa.BigInteger()),
    sa.Column("ts", sa.DateTime(), nullable=False),
    sa.Column("class", sa.String()),
    # NULL: camera not calibrated, or no usable points around the crossing; event rows may leave it out
    sa.Column("speed_kmh", sa.Double(), info={"optional": True}),
    # the measured speed when it exceeded [analytics] max_speed_kmh and speed_kmh was left NULL (migration 0008)
    sa.Column("dropped_speed_kmh", sa.Double(), info={"optional": True}),
)

zone_visits = sa.Table(
    "zone_visits",
    metadata,
    sa.Column("video_id", sa.BigInteger(), nullable=False),
    sa.Column("track_id", sa.BigInteger(), nullable=False),
    sa.Column("zone_id", sa.String(), nullable=False),
    sa.Column("enter_ts", sa.DateTime(), nullable=False),
    sa.Column("exit_ts", sa.DateTime()),
    sa.Column("dwell_s", sa.Double()),
    sa.Column("truncated", sa.Boolean()),  # still inside when the video ended
    sa.Column("class", sa.String()),
)

movements = sa.Table(
    "movements",
    metadata,
    sa.Column("video_id", sa.BigInteger(), nullable=False),
    sa.Column("track_id", sa.BigInteger(), nullable=False),
    sa.Column("from_zone", sa.String()),
    sa.Column("to_zone", sa.String()),
    sa.Column("start_ts", sa.DateTime()),
    sa.Column("end_ts", sa.DateTime()),
    sa.Column("class", sa.String()),
)

track_speeds = sa.Table(
    "track_speeds",
    metadata,
    sa.Column("video_id", sa.BigInteger(), nullable=False),
    sa.Column("track_id", sa.BigInteger(), nullable=False),
    sa.Column("class", sa.String()),
    sa.Column("mean_speed_kmh", sa.Double()),
    sa.Column("distance_m", sa.Double()),
    sa.Column("duration_s", sa.Double()),
)
"""One row per track of a calibrated camera with a known speed (migration 0004)."""

calibrations = sa.Table(
    "calibrations",
    metadata,
    sa.Column("camera_id", sa.String(), primary_key=True),
    sa.Column("frame_width", sa.Integer(), nullable=False),  # the pixels the homography maps from
    sa.Column("frame_height", sa.Integer(), nullable=False),
    sa.Column("anchor_fx", sa.Double(), nullable=False),  # the box point mapped: fraction of width, of height
    sa.Column("anchor_fy", sa.Double(), nullable=False),
    sa.Column("homography", sa.ARRAY(sa.Double()), nullable=False),  # 9 values, row by row, pixels -> metres
    sa.Column("n_points", sa.Integer()),
    sa.Column("rms_error_m", sa.Double()),
    sa.Column("max_error_m", sa.Double()),
    sa.Column("origin_lat", sa.Double()),
    sa.Column("origin_lon", sa.Double()),
    sa.Column("updated_at", sa.DateTime()),
    # where its speeds are unreliable, as `zones validate` says it (migration 0015); NULL: stored before that
    sa.Column("speed_warnings", sa.ARRAY(sa.String())),
)
"""A camera's image-to-ground mapping from its camera file's ``calibration:`` block (migration 0004)."""

track_labels = sa.Table(
    "track_labels",
    metadata,
    sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("first_frame", sa.BigInteger(), nullable=False),  # the track's extent when it was labelled
    sa.Column("last_frame", sa.BigInteger(), nullable=False),
    sa.Column("label", sa.String(), nullable=False),  # car | van | truck | bus | other | skip
    sa.Column("labelled_by", sa.String(), nullable=False),
    sa.Column("labelled_at", sa.DateTime(), nullable=False),
)
"""A person's vehicle-type labels (``traffic-job ui``); kept across reruns, see migration 0005."""

crossing_reviews = sa.Table(
    "crossing_reviews",
    metadata,
    sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("line_id", sa.String(), primary_key=True),
    sa.Column("frame", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("first_frame", sa.BigInteger(), nullable=False),  # the track's extent when it was reviewed
    sa.Column("last_frame", sa.BigInteger(), nullable=False),
    sa.Column("decision", sa.String(), nullable=False),  # confirm | reclass | not_vehicle | duplicate
    sa.Column("class", sa.String()),  # the class the person saw
    sa.Column("reviewed_by", sa.String(), nullable=False),
    sa.Column("reviewed_at", sa.DateTime(), nullable=False),
)
"""A person's decisions on counted crossings (``traffic-job ui``); kept across reruns, see migration 0007."""

classifier_training_tracks = sa.Table(
    "classifier_training_tracks",
    metadata,
    sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
    sa.Column("applied_at", sa.DateTime(), nullable=False),
)
"""The stored tracks whose labels the classifier ``classify apply`` last applied to their video learnt from (0014)."""

manual_counts = sa.Table(
    "manual_counts",
    metadata,
    sa.Column("camera_id", sa.String(), primary_key=True),
    sa.Column("line_id", sa.String(), primary_key=True),
    sa.Column("direction", sa.String(), primary_key=True),  # a direction of the line, or 'all'
    sa.Column("class", sa.String(), primary_key=True),  # a class name, or 'all'
    sa.Column("start_ts", sa.DateTime(), primary_key=True),
    sa.Column("end_ts", sa.DateTime(), primary_key=True),
    sa.Column("count", sa.Integer(), nullable=False),
    sa.Column("source", sa.String(), nullable=False),  # the CSV file's name, or 'tally'
    sa.Column("imported_at", sa.DateTime(), nullable=False),
)
"""Counts made by a person, to audit the tool's counts against (migration 0007)."""

manual_movement_counts = sa.Table(
    "manual_movement_counts",
    metadata,
    sa.Column("camera_id", sa.String(), primary_key=True),
    sa.Column("from_zone", sa.String(), primary_key=True),  # a polygon with the origin role
    sa.Column("to_zone", sa.String(), primary_key=True),  # a polygon with the destination role
    sa.Column("class", sa.String(), primary_key=True),  # a class name, or 'all'
    sa.Column("start_ts", sa.DateTime(), primary_key=True),
    sa.Column("end_ts", sa.DateTime(), primary_key=True),
    sa.Column("count", sa.Integer(), nullable=False),
    sa.Column("source", sa.String(), nullable=False),  # the CSV file's name
    sa.Column("imported_at", sa.DateTime(), nullable=False),
)
"""Turning-movement counts made by a person, to audit the tool's movements against (migration 0011)."""

PER_VIDEO_TABLES: tuple[sa.Table, ...] = (
    tracks,
    track_points,
    line_crossings,
    zone_visits,
    movements,
    track_speeds,
    classifier_training_tracks,
)
"""Tables whose rows belong to one video and are replaced together."""

EVENT_TABLES: dict[str, sa.Table] = {t.name: t for t in (line_crossings, zone_visits, movements, track_speeds)}
"""The event tables ``analytics`` fills, by name."""

VIEWS: tuple[str, ...] = (
    "flows_15min",
    "dwell_stats",
    "od_matrix",
    "speed_stats",
    "track_ground_points",
    "counted_crossings",
    "track_verdicts",
)
"""Views the migrations create (``flows(bucket)`` is a DuckDB table macro behind them)."""
