"""Impossible speeds: the measurement of a crossing whose speed exceeded the physical bound.

Revision ID: 0008
Revises: 0007
Create date: 2026-12-23

``line_crossings.dropped_speed_kmh``: where the speed measured at a crossing exceeded ``[analytics]
max_speed_kmh`` (a calibration that extrapolates far from its points, a count line near the horizon, a track
jumping between vehicles), ``speed_kmh`` is NULL and this column holds what was measured, so the reason a speed
is missing is stored and ``report speeds`` can say how many it left out. NULL for every other crossing, and for
crossings stored before this revision (a re-analysis, due since the setting is new, fills it).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | Sequence[str] | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column("line_crossings", sa.Column("dropped_speed_kmh", sa.Double()))


def downgrade() -> None:
    op.drop_column("line_crossings", "dropped_speed_kmh")
