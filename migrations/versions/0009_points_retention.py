"""Archive retention and flows that read only their period: ``videos.points_pruned_at`` and ``flows_in``.

Revision ID: 0009
Revises: 0008
Create date: 2026-12-23

``videos.points_pruned_at`` (UTC) is set by ``traffic-job db prune --points-before DATE`` on each video whose
track points it deleted; its tracks and events stay. NULL: the video's points are all there. Re-analysis, which
recomputes events from the points, refuses a pruned video; storing a new result for it (``process --force``
re-detects it) sets the column back to NULL.

``flows_in(bucket, t_from, t_to)`` is ``flows(bucket)`` limited to the intervals that start in ``[t_from, t_to)``
(NULL: no bound), with the same columns and rows as filtering ``flows(bucket)`` on ``interval_start``. It adds
the bounds on ``ts`` those intervals imply (``ts >= t_from`` and ``ts < t_to + bucket``) before the grouping,
so DuckDB skips the row groups of other days by their min/max of ``ts`` instead of grouping the whole archive
first: the 15-minute flows of one camera-day at 100 camera-days read 3 of the 26 row groups of ``line_crossings``
(0.06 instead of 0.11 CPU-s, docs/archive.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | Sequence[str] | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

FLOWS_IN_MACRO = """
CREATE MACRO flows_in(bucket, t_from, t_to) AS TABLE
SELECT v.camera_id,
       c.line_id,
       c.direction,
       c.class,
       time_bucket(bucket, c.ts) AS interval_start,
       count(*) AS vehicles
FROM counted_crossings AS c
JOIN videos AS v ON v.video_id = c.video_id
WHERE c.ts >= coalesce(CAST(t_from AS TIMESTAMP), TIMESTAMP '-infinity')
  AND c.ts < coalesce(CAST(t_to AS TIMESTAMP) + bucket, TIMESTAMP 'infinity')
  AND time_bucket(bucket, c.ts) >= coalesce(CAST(t_from AS TIMESTAMP), TIMESTAMP '-infinity')
  AND time_bucket(bucket, c.ts) < coalesce(CAST(t_to AS TIMESTAMP), TIMESTAMP 'infinity')
GROUP BY v.camera_id, c.line_id, c.direction, c.class, interval_start
"""


def upgrade() -> None:
    op.add_column("videos", sa.Column("points_pruned_at", sa.DateTime()))
    op.execute(FLOWS_IN_MACRO)


def downgrade() -> None:
    op.execute("DROP MACRO TABLE IF EXISTS flows_in")
    # DuckDB alters no column of a table with an index on it: drop the index around the change.
    op.drop_index("ix_videos_camera_recorded", table_name="videos")
    op.drop_column("videos", "points_pruned_at")
    op.create_index("ix_videos_camera_recorded", "videos", ["camera_id", "recorded_at"])
