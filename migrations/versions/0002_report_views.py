"""Report views: dwell statistics per zone and class, and the origin-destination matrix.

Revision ID: 0002
Revises: 0001
Create date: 2025-01-02

Each view is a DuckDB table macro over a time range, plus a view of the macro over all time, so users' SQL and
the reports (``app.store.report_queries``) share one definition:

- ``dwell_stats_in(t_from, t_to)`` / ``dwell_stats``: ``camera_id, zone_id, class, visits, truncated_visits,
  mean_dwell_s, p50_dwell_s, p85_dwell_s, max_dwell_s`` for zone visits entered in ``[t_from, t_to)`` (NULL: no
  bound). The statistics cover completed visits only (``visits``); a visit still inside at the end of its video
  (``truncated``) has a dwell that is only a lower bound, so it is counted in ``truncated_visits`` and left out
  of the statistics. Percentiles are interpolated (``quantile_cont``).
- ``od_matrix_in(t_from, t_to)`` / ``od_matrix``: ``camera_id, from_zone, to_zone, class, vehicles`` for turning
  movements that started in ``[t_from, t_to)``.

Flows per interval already have ``flows(bucket)`` and ``flows_15min`` (revision 0001), e.g.
``SELECT * FROM flows(INTERVAL 30 MINUTE)``.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

DWELL_STATS_MACRO = """
CREATE MACRO dwell_stats_in(t_from, t_to) AS TABLE
WITH visits AS (
    SELECT v.camera_id,
           z.zone_id,
           z.class,
           z.dwell_s,
           coalesce(z.truncated, false) OR z.dwell_s IS NULL AS open
    FROM zone_visits AS z
    JOIN videos AS v ON v.video_id = z.video_id
    WHERE (t_from IS NULL OR z.enter_ts >= t_from) AND (t_to IS NULL OR z.enter_ts < t_to)
)
SELECT camera_id,
       zone_id,
       class,
       count(*) FILTER (WHERE NOT open) AS visits,
       count(*) FILTER (WHERE open) AS truncated_visits,
       avg(dwell_s) FILTER (WHERE NOT open) AS mean_dwell_s,
       quantile_cont(dwell_s, 0.5) FILTER (WHERE NOT open) AS p50_dwell_s,
       quantile_cont(dwell_s, 0.85) FILTER (WHERE NOT open) AS p85_dwell_s,
       max(dwell_s) FILTER (WHERE NOT open) AS max_dwell_s
FROM visits
GROUP BY camera_id, zone_id, class
"""

OD_MATRIX_MACRO = """
CREATE MACRO od_matrix_in(t_from, t_to) AS TABLE
SELECT v.camera_id,
       m.from_zone,
       m.to_zone,
       m.class,
       count(*) AS vehicles
FROM movements AS m
JOIN videos AS v ON v.video_id = m.video_id
WHERE (t_from IS NULL OR m.start_ts >= t_from) AND (t_to IS NULL OR m.start_ts < t_to)
GROUP BY v.camera_id, m.from_zone, m.to_zone, m.class
"""


def upgrade() -> None:
    op.execute(DWELL_STATS_MACRO)
    op.execute("CREATE VIEW dwell_stats AS SELECT * FROM dwell_stats_in(NULL, NULL)")
    op.execute(OD_MATRIX_MACRO)
    op.execute("CREATE VIEW od_matrix AS SELECT * FROM od_matrix_in(NULL, NULL)")


def downgrade() -> None:
    op.execute("DROP VIEW IF EXISTS od_matrix")
    op.execute("DROP MACRO TABLE IF EXISTS od_matrix_in")
    op.execute("DROP VIEW IF EXISTS dwell_stats")
    op.execute("DROP MACRO TABLE IF EXISTS dwell_stats_in")
