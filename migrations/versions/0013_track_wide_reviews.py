"""A person's verdict on a vehicle holds for every crossing of its track: ``counted_crossings`` applies the track's
newest ``confirm``, ``reclass`` or ``not_vehicle`` decision to all the track's crossings.

Revision ID: 0013
Revises: 0012
Create date: 2026-12-24

Until 0012 a review changed only the crossing it was made on. A vehicle that crosses two lines, re-classed from
truck to bus at one of them, was counted as a bus at that line and as a truck at the other; one marked "not a
vehicle" at one line was still counted at the other. A track is one vehicle with one class (its label,
``track_labels``, was already the track's newest decision), so the view now takes, per track, the newest decision
of its current reviews that judges the vehicle (``confirm``, ``reclass``, ``not_vehicle``; ties broken by line and
frame) and applies it to every crossing of the track: the class for ``confirm`` and ``reclass``, left out for
``not_vehicle``. ``duplicate`` stays a decision on its own crossing: only that crossing is left out.
``reviewed`` and ``decision`` still tell whether a person decided on that very crossing. Without reviews, and for
tracks reviewed at one crossing only, the rows are those of 0007's view.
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
    SELECT r.video_id, r.track_id, r.line_id, r.frame, r.decision, r.class, r.reviewed_at
    FROM crossing_reviews AS r
    JOIN tracks AS t
      ON t.video_id = r.video_id AND t.track_id = r.track_id
     AND t.first_frame = r.first_frame AND t.last_frame = r.last_frame
)"""

TRACK_WIDE_VIEW = f"""
CREATE OR REPLACE VIEW counted_crossings AS
{CURRENT_REVIEWS},
verdicts AS (
    SELECT video_id, track_id, decision, class
    FROM current_reviews
    WHERE decision <> 'duplicate'
    QUALIFY row_number() OVER (
        PARTITION BY video_id, track_id ORDER BY reviewed_at DESC, line_id DESC, frame DESC
    ) = 1
)
SELECT c.video_id,
       c.track_id,
       c.line_id,
       c.direction,
       c.frame,
       c.ts,
       CASE WHEN v.decision IN ('confirm', 'reclass') AND v.class IS NOT NULL THEN v.class ELSE c.class END
           AS class,
       c.speed_kmh,
       r.decision IS NOT NULL AS reviewed,
       r.decision
FROM line_crossings AS c
LEFT JOIN current_reviews AS r
  ON r.video_id = c.video_id AND r.track_id = c.track_id AND r.line_id = c.line_id AND r.frame = c.frame
LEFT JOIN verdicts AS v ON v.video_id = c.video_id AND v.track_id = c.track_id
WHERE (r.decision IS NULL OR r.decision <> 'duplicate') AND (v.decision IS NULL OR v.decision <> 'not_vehicle')
"""

PER_CROSSING_VIEW = f"""
CREATE OR REPLACE VIEW counted_crossings AS
{CURRENT_REVIEWS}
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


def upgrade() -> None:
    op.execute(TRACK_WIDE_VIEW)


def downgrade() -> None:
    op.execute(PER_CROSSING_VIEW)
