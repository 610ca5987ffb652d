"""Manual turning-movement counts: ``manual_movement_counts``, a person's counts per origin and destination zone.

Revision ID: 0011
Revises: 0010
Create date: 2026-12-23

Engineers count intersections by turning movement (a vehicle from one approach to one exit) as well as at count
lines. ``manual_movement_counts`` holds one row per camera, movement ``from_zone -> to_zone`` (polygon ids of the
camera file, with the roles ``origin`` and ``destination``), class and interval ``[start_ts, end_ts)``; ``class`` may
be ``all`` for a total over classes. ``count``, ``source`` and ``imported_at`` mean what they mean in
``manual_counts`` (0007), and importing the same interval, movement and class again replaces the row.

A table of its own rather than a ``kind`` column on ``manual_counts``: a movement has two zones and no direction, a
line count one line and a direction, so one table would hold columns that are empty for half its rows and a key
(``line_id``, ``direction``) that means something else for the other half, and users' SQL over ``manual_counts``
would start to see rows that are not line counts. Each table keeps its own primary key instead.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | Sequence[str] | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "manual_movement_counts",
        sa.Column("camera_id", sa.String(), primary_key=True),
        sa.Column("from_zone", sa.String(), primary_key=True),
        sa.Column("to_zone", sa.String(), primary_key=True),
        sa.Column("class", sa.String(), primary_key=True),
        sa.Column("start_ts", sa.DateTime(), primary_key=True),
        sa.Column("end_ts", sa.DateTime(), primary_key=True),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.Column("source", sa.String(), nullable=False),
        sa.Column("imported_at", sa.DateTime(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("manual_movement_counts")
