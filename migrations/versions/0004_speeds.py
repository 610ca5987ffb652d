"""Speeds and re-analysis: crossing speeds, per-track mean speeds, camera calibrations, ground positions, speed
statistics, and the analytics hash of each video.

Revision ID: 0004
Revises: 0003
Create date: 2026-12-17

- ``videos.analytics_hash``: the hash of the camera file and analytics settings its events were computed with
  (``AnalyticsConfig.rows_hash``), beside ``config_hash``, which since this revision covers only what the
  tracks depend on (sampling, detector, tracker). ``process`` re-detects a video whose ``config_hash`` or model
  changed, and only recomputes the events from the stored tracks of one whose ``analytics_hash`` changed.
  Videos stored before have no analytics hash, and their ``config_hash`` was computed the old way, so each is
  processed once more.
- ``line_crossings.speed_kmh``: the vehicle's smoothed ground speed at the line (NULL: camera not calibrated, or
  no usable points around the crossing, see ``app.analytics.speeds``).
- ``track_speeds(video_id, track_id, class, mean_speed_kmh, distance_m, duration_s)``: one row per track with a
  known speed. An event table like ``line_crossings``, not columns of ``tracks``: it depends on the camera file
  (its calibration), so a re-analysis replaces it with the other events while ``tracks``, which only tracking
  writes, stays untouched.
- ``calibrations``: a camera's image-to-ground homography (``homography``, 9 values row by row, from the pixels
  of ``frame_width`` x ``frame_height`` to metres), the anchor it maps (fractions of the box), the fit's
  residuals and the WGS84 origin of the local plane when the points were given as lat/lon.
- ``track_ground_points``: a view, not stored columns, of every track point's anchor on the ground
  (``ground_x_m``, ``ground_y_m``) through its camera's calibration, rescaled from the video's size to the
  calibration's. A view because ``track_points`` is the largest table by far (two more DOUBLE columns would
  add about a third to it) and because a recalibration then changes one row of ``calibrations`` instead of
  rewriting every point of the camera's archive. Points of uncalibrated cameras are not in it.
- ``speed_stats_in(t_from, t_to)`` / ``speed_stats``: ``camera_id, line_id, direction, class, vehicles,
  mean_speed_kmh, p15_speed_kmh, p50_speed_kmh, p85_speed_kmh, max_speed_kmh`` over crossings with a speed in
  ``[t_from, t_to)`` (NULL: no bound); percentiles interpolated (``quantile_cont``), as ``dwell_stats`` does.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

GROUND_POINTS_VIEW = """
CREATE VIEW track_ground_points AS
WITH anchored AS (
    SELECT p.video_id,
           p.track_id,
           p.frame,
           p.ts,
           v.camera_id,
           c.homography AS h,
           (p.x1 + c.anchor_fx * (p.x2 - p.x1)) * c.frame_width / coalesce(v.width, c.frame_width) AS u,
           (p.y1 + c.anchor_fy * (p.y2 - p.y1)) * c.frame_height / coalesce(v.height, c.frame_height) AS v
    FROM track_points AS p
    JOIN videos AS v ON v.video_id = p.video_id
    JOIN calibrations AS c ON c.camera_id = v.camera_id
)
SELECT video_id,
       track_id,
       frame,
       ts,
       camera_id,
       (h[1] * u + h[2] * v + h[3]) / (h[7] * u + h[8] * v + h[9]) AS ground_x_m,
       (h[4] * u + h[5] * v + h[6]) / (h[7] * u + h[8] * v + h[9]) AS ground_y_m
FROM anchored
"""

SPEED_STATS_MACRO = """
CREATE MACRO speed_stats_in(t_from, t_to) AS TABLE
SELECT v.camera_id,
       c.line_id,
       c.direction,
       c.class,
       count(*) AS vehicles,
       avg(c.speed_kmh) AS mean_speed_kmh,
       quantile_cont(c.speed_kmh, 0.15) AS p15_speed_kmh,
       quantile_cont(c.speed_kmh, 0.5) AS p50_speed_kmh,
       quantile_cont(c.speed_kmh, 0.85) AS p85_speed_kmh,
       max(c.speed_kmh) AS max_speed_kmh
FROM line_crossings AS c
JOIN videos AS v ON v.video_id = c.video_id
WHERE c.speed_kmh IS NOT NULL
  AND (t_from IS NULL OR c.ts >= t_from) AND (t_to IS NULL OR c.ts < t_to)
GROUP BY v.camera_id, c.line_id, c.direction, c.class
"""


def upgrade() -> None:
    op.add_column("videos", sa.Column("analytics_hash", sa.String()))
    op.add_column("line_crossings", sa.Column("speed_kmh", sa.Double()))
    op.create_table(
        "track_speeds",
        sa.Column("video_id", sa.BigInteger(), nullable=False),
        sa.Column("track_id", sa.BigInteger(), nullable=False),
        sa.Column("class", sa.String()),
        sa.Column("mean_speed_kmh", sa.Double()),
        sa.Column("distance_m", sa.Double()),
        sa.Column("duration_s", sa.Double()),
    )
    op.create_table(
        "calibrations",
        sa.Column("camera_id", sa.String(), primary_key=True),
        sa.Column("frame_width", sa.Integer(), nullable=False),
        sa.Column("frame_height", sa.Integer(), nullable=False),
        sa.Column("anchor_fx", sa.Double(), nullable=False),
        sa.Column("anchor_fy", sa.Double(), nullable=False),
        sa.Column("homography", sa.ARRAY(sa.Double()), nullable=False),
        sa.Column("n_points", sa.Integer()),
        sa.Column("rms_error_m", sa.Double()),
        sa.Column("max_error_m", sa.Double()),
        sa.Column("origin_lat", sa.Double()),
        sa.Column("origin_lon", sa.Double()),
        sa.Column("updated_at", sa.DateTime()),
    )
    op.execute(GROUND_POINTS_VIEW)
    op.execute(SPEED_STATS_MACRO)
    op.execute("CREATE VIEW speed_stats AS SELECT * FROM speed_stats_in(NULL, NULL)")


def downgrade() -> None:
    op.execute("DROP VIEW IF EXISTS speed_stats")
    op.execute("DROP MACRO TABLE IF EXISTS speed_stats_in")
    op.execute("DROP VIEW IF EXISTS track_ground_points")
    op.drop_table("calibrations")
    op.drop_table("track_speeds")
    op.drop_column("line_crossings", "speed_kmh")
    # DuckDB alters no column of a table with an index on it: drop the index around the change.
    op.drop_index("ix_videos_camera_recorded", table_name="videos")
    op.drop_column("videos", "analytics_hash")
    op.create_index("ix_videos_camera_recorded", "videos", ["camera_id", "recorded_at"])
