"""Means that do not depend on the order rows were stored in: ``speed_stats_in`` and ``dwell_stats_in`` average
their values in sorted order.

Revision ID: 0012
Revises: 0011
Create date: 2026-12-24

A sum of floating-point numbers depends on the order it adds them in, and a plain ``avg`` adds them in the order
DuckDB scans them, which is the order the videos landed in. Two runs that land the same videos in another order
(two processes at once, or a cluster) stored the same rows yet got a ``mean_speed_kmh`` or ``mean_dwell_s`` that
differed in the last bits, so the same archive could give two reports that differ (found by
``tests/reliability/test_rel_concurrency.py``). ``avg(x ORDER BY x)`` feeds each group's values in sorted order, so
the mean is a function of the stored values alone. The percentiles (``quantile_cont``), ``max`` and the counts were
order-independent already; every column keeps its name, type and meaning.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0012"
down_revision: str | Sequence[str] | None = "0011"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

SPEED_STATS = """
CREATE MACRO speed_stats_in(t_from, t_to) AS TABLE
SELECT v.camera_id, c.line_id, c.direction, c.class, count(*) AS vehicles,
       {mean} AS mean_speed_kmh,
       quantile_cont(c.speed_kmh, 0.15) AS p15_speed_kmh,
       quantile_cont(c.speed_kmh, 0.5) AS p50_speed_kmh,
       quantile_cont(c.speed_kmh, 0.85) AS p85_speed_kmh,
       max(c.speed_kmh) AS max_speed_kmh
FROM counted_crossings AS c JOIN videos AS v ON v.video_id = c.video_id
WHERE c.speed_kmh IS NOT NULL AND (t_from IS NULL OR c.ts >= t_from) AND (t_to IS NULL OR c.ts < t_to)
GROUP BY v.camera_id, c.line_id, c.direction, c.class
"""

DWELL_STATS = """
CREATE MACRO dwell_stats_in(t_from, t_to) AS TABLE
WITH visits AS (
    SELECT v.camera_id, z.zone_id, z.class, z.dwell_s, coalesce(z.truncated, false) OR z.dwell_s IS NULL AS open
    FROM zone_visits AS z JOIN videos AS v ON v.video_id = z.video_id
    WHERE (t_from IS NULL OR z.enter_ts >= t_from) AND (t_to IS NULL OR z.enter_ts < t_to)
)
SELECT camera_id, zone_id, class,
       count(*) FILTER (WHERE NOT open) AS visits,
       count(*) FILTER (WHERE open) AS truncated_visits,
       {mean} FILTER (WHERE NOT open) AS mean_dwell_s,
       quantile_cont(dwell_s, 0.5) FILTER (WHERE NOT open) AS p50_dwell_s,
       quantile_cont(dwell_s, 0.85) FILTER (WHERE NOT open) AS p85_dwell_s,
       max(dwell_s) FILTER (WHERE NOT open) AS max_dwell_s
FROM visits
GROUP BY camera_id, zone_id, class
"""


def _replace(name: str, macro: str) -> None:
    op.execute(f"DROP VIEW IF EXISTS {name}")
    op.execute(f"DROP MACRO TABLE IF EXISTS {name}_in")
    op.execute(macro)
    op.execute(f"CREATE VIEW {name} AS SELECT * FROM {name}_in(NULL, NULL)")


def upgrade() -> None:
    _replace("speed_stats", SPEED_STATS.format(mean="avg(c.speed_kmh ORDER BY c.speed_kmh)"))
    _replace("dwell_stats", DWELL_STATS.format(mean="avg(dwell_s ORDER BY dwell_s)"))


def downgrade() -> None:
    _replace("speed_stats", SPEED_STATS.format(mean="avg(c.speed_kmh)"))
    _replace("dwell_stats", DWELL_STATS.format(mean="avg(dwell_s)"))
