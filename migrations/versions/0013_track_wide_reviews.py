"""A person's verdict on a vehicle holds for every crossing and movement of its track: the view ``track_verdicts``,
read by ``counted_crossings`` and ``od_matrix_in``.

Revision ID: 0013
Revises: 0012
Create date: 2026-12-24

Until 0012 a review changed only the crossing it was made on. A vehicle that crosses two lines, re-classed from
truck to bus at one of them, was counted as a bus at that line and as a truck at the other; one marked "not a
vehicle" at one line was still counted at the other, and in the O-D matrix. A track is one vehicle with one class
(its label, ``track_labels``, was already the track's newest decision), so:

- ``track_verdicts`` holds, per stored track, the newest decision of its current reviews (those whose extent the
  track still has) that judges the vehicle: ``confirm``, ``reclass`` or ``not_vehicle`` (ties broken by line and
  frame), with its ``class``, ``reviewed_by`` and ``reviewed_at``.
- ``counted_crossings`` applies it to every crossing of the track: the class for ``confirm`` and ``reclass``, left
  out for ``not_vehicle``. ``duplicate`` stays a decision on its own crossing: only that crossing is left out.
  ``reviewed`` and ``decision`` still tell whether a person decided on that very crossing.
- ``od_matrix_in`` (and so ``od_matrix``) counts a judged track's movement in the verdict's class, and no movement
  of a track judged not a vehicle, as the movement audit of ``report accuracy`` already did.

Without reviews every row is what it was. A review now also changes the track's other crossings and its movement:
that is the point of this revision.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0013"
down_revision: str | Sequence[str] | None = "0012"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

CURRENT_REVIEWS = """
WITH current_reviews AS (
    SELECT r.video_id, r.track_id, r.line_id, r.frame, r.decision, r.class, r.reviewed_by, r.reviewed_at
    FROM crossing_reviews AS r
    JOIN tracks AS t
      ON t.video_id = r.video_id AND t.track_id = r.track_id
     AND t.first_frame = r.first_frame AND t.last_frame = r.last_frame
)"""

TRACK_VERDICTS = f"""
CREATE VIEW track_verdicts AS
{CURRENT_REVIEWS}
SELECT video_id, track_id, decision, class, reviewed_by, reviewed_at
FROM current_reviews
WHERE decision IN ('confirm', 'reclass', 'not_vehicle')
QUALIFY row_number() OVER (PARTITION BY video_id, track_id ORDER BY reviewed_at DESC, line_id DESC, frame DESC) = 1
"""

VERDICT_CLASS = (
    "CASE WHEN {v}.decision IN ('confirm', 'reclass') AND {v}.class IS NOT NULL THEN {v}.class ELSE {own} END"
)

COUNTED_CROSSINGS = f"""
CREATE OR REPLACE VIEW counted_crossings AS
{CURRENT_REVIEWS}
SELECT c.video_id,
       c.track_id,
       c.line_id,
       c.direction,
       c.frame,
       c.ts,
       {{cls}} AS class,
       c.speed_kmh,
       r.decision IS NOT NULL AS reviewed,
       r.decision
FROM line_crossings AS c
LEFT JOIN current_reviews AS r
  ON r.video_id = c.video_id AND r.track_id = c.track_id AND r.line_id = c.line_id AND r.frame = c.frame{{join}}
WHERE {{where}}
"""

TRACK_WIDE_CROSSINGS = COUNTED_CROSSINGS.format(
    cls=VERDICT_CLASS.format(v="v", own="c.class"),
    join="\nLEFT JOIN track_verdicts AS v ON v.video_id = c.video_id AND v.track_id = c.track_id",
    where="(r.decision IS NULL OR r.decision <> 'duplicate') AND (v.decision IS NULL OR v.decision <> 'not_vehicle')",
)
PER_CROSSING = COUNTED_CROSSINGS.format(
    cls=VERDICT_CLASS.format(v="r", own="c.class"),
    join="",
    where="r.decision IS NULL OR r.decision NOT IN ('not_vehicle', 'duplicate')",
)
"""0007's view, which a downgrade puts back."""

OD_MATRIX = """
CREATE OR REPLACE MACRO od_matrix_in(t_from, t_to) AS TABLE
SELECT v.camera_id,
       m.from_zone,
       m.to_zone,
       {cls} AS class,
       count(*) AS vehicles
FROM movements AS m
JOIN videos AS v ON v.video_id = m.video_id{join}
WHERE (t_from IS NULL OR m.start_ts >= t_from) AND (t_to IS NULL OR m.start_ts < t_to){where}
GROUP BY v.camera_id, m.from_zone, m.to_zone, {cls}
"""


def upgrade() -> None:
    op.execute(TRACK_VERDICTS)
    op.execute(TRACK_WIDE_CROSSINGS)
    op.execute(
        OD_MATRIX.format(
            cls=VERDICT_CLASS.format(v="t", own="m.class"),
            join="\nLEFT JOIN track_verdicts AS t ON t.video_id = m.video_id AND t.track_id = m.track_id",
            where="\n  AND (t.decision IS NULL OR t.decision <> 'not_vehicle')",
        )
    )


def downgrade() -> None:
    op.execute(OD_MATRIX.format(cls="m.class", join="", where=""))
    op.execute(PER_CROSSING)
    op.execute("DROP VIEW IF EXISTS track_verdicts")
