"""Initial schema: cameras, zones, runs, videos, tracks, track points, events and the flows views.

Revision ID: 0001
Revises:
Create date: 2025-01-01

Design notes (DuckDB specifics):
- No foreign keys: DuckDB cannot delete a parent row that is referenced and has no ON DELETE CASCADE, which
  would make replacing a video's rows slow and fragile. Integrity comes from one transaction per video.
- ``track_points`` has no primary key or index on purpose: an ART index must fit in memory and made replacing a
  video's million points 14x slower (1.0 s against 0.07 s, DuckDB 2.0); a video's points are loaded contiguously,
  so DuckDB's min/max zone maps on ``video_id`` already make ``WHERE video_id = ?`` a scan of a few row groups.
  The small event tables need no index either: they are read by aggregation.
- ``class`` columns hold class names (car, bus, truck, van, or 'unknown') so user SQL reads well.
- Timestamps are ``TIMESTAMP`` without time zone holding UTC, the project's convention for video start times.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

FLOWS_MACRO = """
CREATE MACRO flows(bucket) AS TABLE
SELECT v.camera_id,
       c.line_id,
       c.direction,
       c.class,
       time_bucket(bucket, c.ts) AS interval_start,
       count(*) AS vehicles
FROM line_crossings AS c
JOIN videos AS v ON v.video_id = c.video_id
GROUP BY v.camera_id, c.line_id, c.direction, c.class, interval_start
"""


def upgrade() -> None:
    op.create_table(
        "cameras",
        sa.Column("camera_id", sa.String(), primary_key=True),
        sa.Column("name", sa.String()),
        sa.Column("width", sa.Integer()),
        sa.Column("height", sa.Integer()),
        sa.Column("zones_hash", sa.String()),
        sa.Column("updated_at", sa.DateTime()),
    )
    op.create_table(
        "zones",
        sa.Column("camera_id", sa.String(), nullable=False),
        sa.Column("zone_id", sa.String(), nullable=False),
        sa.Column("kind", sa.String(), nullable=False),
        sa.Column("geometry_wkt", sa.String(), nullable=False),
        sa.Column("directions", sa.ARRAY(sa.String())),
        sa.Column("roles", sa.ARRAY(sa.String())),
        sa.Column("classes", sa.ARRAY(sa.String())),
        sa.PrimaryKeyConstraint("camera_id", "zone_id", name="pk_zones"),
        sa.CheckConstraint("kind IN ('line', 'polygon')", name="ck_zones_kind"),
    )
    op.execute("CREATE SEQUENCE runs_run_id_seq START 1")
    op.create_table(
        "runs",
        sa.Column("run_id", sa.BigInteger(), server_default=sa.text("nextval('runs_run_id_seq')"), primary_key=True),
        sa.Column("started_at", sa.DateTime(), nullable=False),
        sa.Column("finished_at", sa.DateTime()),
        sa.Column("argv", sa.String()),
        sa.Column("config_json", sa.String()),
        sa.Column("version", sa.String()),
        sa.Column("status", sa.String(), nullable=False),
        sa.Column("videos_ok", sa.Integer()),
        sa.Column("videos_failed", sa.Integer()),
        sa.Column("videos_skipped", sa.Integer()),
    )
    op.create_table(
        "videos",
        sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("camera_id", sa.String(), nullable=False),
        sa.Column("path", sa.String(), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("size_bytes", sa.BigInteger()),
        sa.Column("recorded_at", sa.DateTime()),
        sa.Column("start_source", sa.String()),
        sa.Column("fps", sa.Double()),
        sa.Column("frame_count", sa.BigInteger()),
        sa.Column("width", sa.Integer()),
        sa.Column("height", sa.Integer()),
        sa.Column("status", sa.String(), nullable=False),
        sa.Column("error", sa.String()),
        sa.Column("processed_at", sa.DateTime()),
        sa.Column("run_id", sa.BigInteger()),
        sa.Column("model_sha256", sa.String()),
        sa.Column("config_hash", sa.String()),
        sa.Column("frames_decoded", sa.BigInteger()),
        sa.Column("owner_pid", sa.Integer()),
        sa.Column("owner_host", sa.String()),
        sa.UniqueConstraint("sha256", name="uq_videos_sha256"),
        sa.CheckConstraint("status IN ('processing', 'done', 'failed')", name="ck_videos_status"),
    )
    op.create_index("ix_videos_camera_recorded", "videos", ["camera_id", "recorded_at"])
    op.create_table(
        "tracks",
        sa.Column("video_id", sa.BigInteger(), nullable=False),
        sa.Column("track_id", sa.BigInteger(), nullable=False),
        sa.Column("class", sa.String()),
        sa.Column("first_frame", sa.BigInteger()),
        sa.Column("last_frame", sa.BigInteger()),
        sa.Column("first_ts", sa.DateTime()),
        sa.Column("last_ts", sa.DateTime()),
        sa.Column("n_points", sa.Integer()),
        sa.Column("mean_conf", sa.REAL()),
        sa.PrimaryKeyConstraint("video_id", "track_id", name="pk_tracks"),
    )
    op.create_table(
        "track_points",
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
    )
    op.create_table(
        "line_crossings",
        sa.Column("video_id", sa.BigInteger(), nullable=False),
        sa.Column("track_id", sa.BigInteger(), nullable=False),
        sa.Column("line_id", sa.String(), nullable=False),
        sa.Column("direction", sa.String()),
        sa.Column("frame", sa.BigInteger()),
        sa.Column("ts", sa.DateTime(), nullable=False),
        sa.Column("class", sa.String()),
    )
    op.create_table(
        "zone_visits",
        sa.Column("video_id", sa.BigInteger(), nullable=False),
        sa.Column("track_id", sa.BigInteger(), nullable=False),
        sa.Column("zone_id", sa.String(), nullable=False),
        sa.Column("enter_ts", sa.DateTime(), nullable=False),
        sa.Column("exit_ts", sa.DateTime()),
        sa.Column("dwell_s", sa.Double()),
        sa.Column("truncated", sa.Boolean()),
        sa.Column("class", sa.String()),
    )
    op.create_table(
        "movements",
        sa.Column("video_id", sa.BigInteger(), nullable=False),
        sa.Column("track_id", sa.BigInteger(), nullable=False),
        sa.Column("from_zone", sa.String()),
        sa.Column("to_zone", sa.String()),
        sa.Column("start_ts", sa.DateTime()),
        sa.Column("end_ts", sa.DateTime()),
        sa.Column("class", sa.String()),
    )
    # flows(INTERVAL 1 HOUR) for any interval; flows_15min is the default interval of the SPEC.
    op.execute(FLOWS_MACRO)
    op.execute("CREATE VIEW flows_15min AS SELECT * FROM flows(INTERVAL 15 MINUTE)")


def downgrade() -> None:
    op.execute("DROP VIEW IF EXISTS flows_15min")
    op.execute("DROP MACRO TABLE IF EXISTS flows")
    op.drop_index("ix_videos_camera_recorded", table_name="videos")
    for table in ("movements", "zone_visits", "line_crossings", "track_points", "tracks", "videos", "runs"):
        op.drop_table(table)
    op.execute("DROP SEQUENCE IF EXISTS runs_run_id_seq")
    op.drop_table("zones")
    op.drop_table("cameras")
