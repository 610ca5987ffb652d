"""Where a camera's speeds are unreliable: ``calibrations.speed_warnings``.

Revision ID: 0015
Revises: 0014
Create date: 2026-12-25

``traffic-job zones validate`` warns where a valid calibration gives poor speeds: a count line mostly outside the
calibration points' hull (its speeds are extrapolated), on or beyond the calibrated plane's horizon (no speed),
or where a pixel is over a metre of road (box jitter is metres of motion), and a horizon inside the frame. The
database kept the homography but not the points, so ``report speeds`` could not say which of its numbers those
are. The job now stores the same warnings with the calibration, one string each (``lines[i] (id): ...``; an
empty list: none), and the speeds report prints them beside the cameras they concern. NULL for a calibration
stored before this revision: the next ``process`` or ``analyze`` of the camera stores them.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0015"
down_revision: str | Sequence[str] | None = "0014"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column("calibrations", sa.Column("speed_warnings", sa.ARRAY(sa.String())))


def downgrade() -> None:
    op.drop_column("calibrations", "speed_warnings")
