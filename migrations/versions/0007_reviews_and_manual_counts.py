"""Verified counts: a person's review of counted crossings, and manual counts to audit against.

Revision ID: 0007
Revises: 0006
Create date: 2026-12-23

``crossing_reviews`` holds one row per reviewed line crossing (the newest decision wins), keyed like the crossing
itself by ``video_id, track_id, line_id, frame``. ``decision`` is one of ``confirm`` (right as counted),
``reclass`` (a vehicle, of the class in ``class``), ``not_vehicle`` or ``duplicate`` (counted twice: this row
should not count). ``class`` is the class the person saw (for ``confirm`` the crossing's class as shown).
Like ``track_labels`` (0005) the rows are kept when a video is re-detected, so they also keep the extent
(``first_frame``, ``last_frame``) their track had, and count only while the stored track still spans exactly those
frames; ``reviewed_by`` and ``reviewed_at`` (UTC) say who decided and when.

``manual_counts`` holds counts made by a person (``traffic-job audit import`` or the page's tally): one row per
camera, line, direction, class and interval ``[start_ts, end_ts)``; ``direction`` and ``class`` may be ``all`` for a
total over them. ``source`` names where the row came from (the CSV file's name, or ``tally``), ``imported_at``
when (UTC). Importing the same interval, line, direction and class again replaces the row.

The view ``counted_crossings`` is ``line_crossings`` as a person's review leaves it: a crossing whose matching
review says ``not_vehicle`` or ``duplicate`` is left out, one that says ``confirm`` or ``reclass`` takes the
review's class, and ``reviewed`` / ``decision`` tell which rows a person has seen. Without reviews it holds the same
rows as ``line_crossings``. The ``flows(bucket)`` macro (0001) now counts from it, so flows reflect reviews at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COUNTED_CROSSINGS_VIEW = """
CREATE VIEW counted_crossings AS
WITH current_reviews AS (
    SELECT r.video_id, r.track_id, r.line_id, r.frame, r.decision, r.class
    FROM crossing_reviews AS r
    JOIN tracks AS t
      ON t.video_id = r.video_id AND t.track_id = r.track_id
     AND t.first_frame = r.first_frame AND t.last_frame = r.last_frame
)
SELECT c.video_id,
       c.track_id,
       c.line_id,
       c.direction,
       c.frame,
       c.ts,
       CASE WHEN r.decision IN ('confirm', 'reclass') AND r.class IS NOT NULL THEN r.class ELSE c.class END
           AS class,
       c.speed_kmh,
       r.decision IS NOT NULL AS reviewed,
       r.decision
FROM line_crossings AS c
LEFT JOIN current_reviews AS r
  ON r.video_id = c.video_id AND r.track_id = c.track_id AND r.line_id = c.line_id AND r.frame = c.frame
WHERE r.decision IS NULL OR r.decision NOT IN ('not_vehicle', 'duplicate')
"""

FLOWS_MACRO = """
CREATE MACRO flows(bucket) AS TABLE
SELECT v.camera_id,
       c.line_id,
       c.direction,
       c.class,
       time_bucket(bucket, c.ts) AS interval_start,
       count(*) AS vehicles
FROM {source} AS c
JOIN videos AS v ON v.video_id = c.video_id
GROUP BY v.camera_id, c.line_id, c.direction, c.class, interval_start
"""


def _replace_flows(source: str) -> None:
    op.execute("DROP VIEW IF EXISTS flows_15min")
    op.execute("DROP MACRO TABLE IF EXISTS flows")
    op.execute(FLOWS_MACRO.format(source=source))
    op.execute("CREATE VIEW flows_15min AS SELECT * FROM flows(INTERVAL 15 MINUTE)")


def upgrade() -> None:
    op.create_table(
        "crossing_reviews",
        sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("line_id", sa.String(), primary_key=True),
        sa.Column("frame", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("first_frame", sa.BigInteger(), nullable=False),
        sa.Column("last_frame", sa.BigInteger(), nullable=False),
        sa.Column("decision", sa.String(), nullable=False),
        sa.Column("class", sa.String()),
        sa.Column("reviewed_by", sa.String(), nullable=False),
        sa.Column("reviewed_at", sa.DateTime(), nullable=False),
    )
    op.create_table(
        "manual_counts",
        sa.Column("camera_id", sa.String(), primary_key=True),
        sa.Column("line_id", sa.String(), primary_key=True),
        sa.Column("direction", sa.String(), primary_key=True),
        sa.Column("class", sa.String(), primary_key=True),
        sa.Column("start_ts", sa.DateTime(), primary_key=True),
        sa.Column("end_ts", sa.DateTime(), primary_key=True),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.Column("source", sa.String(), nullable=False),
        sa.Column("imported_at", sa.DateTime(), nullable=False),
    )
    op.execute(COUNTED_CROSSINGS_VIEW)
    _replace_flows("counted_crossings")


def downgrade() -> None:
    _replace_flows("line_crossings")
    op.execute("DROP VIEW IF EXISTS counted_crossings")
    op.drop_table("manual_counts")
    op.drop_table("crossing_reviews")
