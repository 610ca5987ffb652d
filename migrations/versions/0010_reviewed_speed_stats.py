"""Speed statistics over the reviewed crossings: ``speed_stats_in`` and ``speed_stats`` read ``counted_crossings``.

Revision ID: 0010
Revises: 0009
Create date: 2026-12-23

The macro of revision 0004 read ``line_crossings``, so a crossing a person marked "not a vehicle" or "counted twice"
(0007) still had its speed in ``speed_stats``, and a re-classed one kept the tool's class there. The same
aggregates now come from ``counted_crossings``, as ``flows(bucket)`` already do; without reviews the rows are the
same as before.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0010"
down_revision: str | Sequence[str] | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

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
FROM {source} AS c
JOIN videos AS v ON v.video_id = c.video_id
WHERE c.speed_kmh IS NOT NULL
  AND (t_from IS NULL OR c.ts >= t_from) AND (t_to IS NULL OR c.ts < t_to)
GROUP BY v.camera_id, c.line_id, c.direction, c.class
"""


def _replace_speed_stats(source: str) -> None:
    op.execute("DROP VIEW IF EXISTS speed_stats")
    op.execute("DROP MACRO TABLE IF EXISTS speed_stats_in")
    op.execute(SPEED_STATS_MACRO.format(source=source))
    op.execute("CREATE VIEW speed_stats AS SELECT * FROM speed_stats_in(NULL, NULL)")


def upgrade() -> None:
    _replace_speed_stats("counted_crossings")


def downgrade() -> None:
    _replace_speed_stats("line_crossings")
