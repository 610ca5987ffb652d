"""Interpolated track points: ``track_points.interpolated`` marks points the batch refinement filled in.

Revision ID: 0003
Revises: 0002
Create date: 2026-12-17

The tracker's batch pass (``app.track.refine``) links fragments of one vehicle and fills the frames between them
(and short gaps inside one track) by interpolating the boxes. Such a point has no detection behind it; it is stored
like any other point, so counts and dwell see a continuous trajectory, with ``interpolated = true`` so that users
and evaluations can tell it apart. Rows stored before this revision had no interpolation: they get false.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column("track_points", sa.Column("interpolated", sa.Boolean(), nullable=False, server_default=sa.false()))


def downgrade() -> None:
    op.drop_column("track_points", "interpolated")
