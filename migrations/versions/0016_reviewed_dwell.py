"""Dwell times as the reviews leave them: the view ``counted_visits``, read by ``dwell_stats_in`` (and so
``dwell_stats``).

Revision ID: 0016
Revises: 0015
Create date: 2026-12-25

A person's verdict on a vehicle (0013's ``track_verdicts``) changed its crossings and its movement, but not its
zone visits: a car re-classed as a bus still waited at the bus stop as a car, and a track judged "not a vehicle"
still had a dwell time, so the dwell table disagreed with the flows and the O-D matrix of the same vehicles.
``counted_visits`` is ``zone_visits`` with the verdict applied, as ``counted_crossings`` is ``line_crossings``: a
judged track's visits in the verdict's class (``confirm`` and ``reclass``), none of a track judged not a vehicle.
``duplicate`` is a decision on one crossing and changes no visit. The dwell macro reads the view (the reports'
histograms read it too). Without reviews every row is what it was.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0016"
down_revision: str | Sequence[str] | None = "0015"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COUNTED_VISITS = """
CREATE VIEW counted_visits AS
SELECT z.video_id,
       z.track_id,
       z.zone_id,
       z.enter_ts,
       z.exit_ts,
       z.dwell_s,
       z.truncated,
       CASE WHEN t.decision IN ('confirm', 'reclass') AND t.class IS NOT NULL THEN t.class ELSE z.class END AS class
FROM zone_visits AS z
LEFT JOIN track_verdicts AS t ON t.video_id = z.video_id AND t.track_id = z.track_id
WHERE t.decision IS NULL OR t.decision <> 'not_vehicle'
"""

DWELL_STATS = """
CREATE MACRO dwell_stats_in(t_from, t_to) AS TABLE
WITH visits AS (
    SELECT v.camera_id, z.zone_id, z.class, z.dwell_s, coalesce(z.truncated, false) OR z.dwell_s IS NULL AS open
    FROM {visits} AS z JOIN videos AS v ON v.video_id = z.video_id
    WHERE (t_from IS NULL OR z.enter_ts >= t_from) AND (t_to IS NULL OR z.enter_ts < t_to)
)
SELECT camera_id, zone_id, class,
       count(*) FILTER (WHERE NOT open) AS visits,
       count(*) FILTER (WHERE open) AS truncated_visits,
       avg(dwell_s ORDER BY dwell_s) FILTER (WHERE NOT open) AS mean_dwell_s,
       quantile_cont(dwell_s, 0.5) FILTER (WHERE NOT open) AS p50_dwell_s,
       quantile_cont(dwell_s, 0.85) FILTER (WHERE NOT open) AS p85_dwell_s,
       max(dwell_s) FILTER (WHERE NOT open) AS max_dwell_s
FROM visits
GROUP BY camera_id, zone_id, class
"""
"""0012's macro, reading ``{visits}``: ``counted_visits`` here, ``zone_visits`` again after a downgrade."""


def _replace_dwell_macro(visits: str) -> None:
    op.execute("DROP VIEW IF EXISTS dwell_stats")
    op.execute("DROP MACRO TABLE IF EXISTS dwell_stats_in")
    op.execute(DWELL_STATS.format(visits=visits))
    op.execute("CREATE VIEW dwell_stats AS SELECT * FROM dwell_stats_in(NULL, NULL)")


def upgrade() -> None:
    op.execute(COUNTED_VISITS)
    _replace_dwell_macro("counted_visits")


def downgrade() -> None:
    _replace_dwell_macro("zone_visits")
    op.execute("DROP VIEW IF EXISTS counted_visits")
