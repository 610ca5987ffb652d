"""Verified counts: a person's review of counted crossings, and manual counts to audit against.

Revision ID: 0007
Revises: 0006
Create date: 2026-12-23

``crossing_reviews`` holds one row per reviewed line crossing (the newest decision wins), keyed like the crossing
itself by ``video_id, track_id, line_id, frame``. ``decision`` is one of ``confirm`` (right as counted),
``reclass`` (a vehicle, of the class in ``class``), ``not_vehicle`` or ``duplicate`` (counted twice: this row
should not count). ``class`` is the class the person saw (for ``confirm`` the crossing's class as shown).
Like ``track_labels`` (0005) the rows are kept when a video is re-detected, so they also keep the extent
(``first_frame``, ``last_frame``) their track had, and count only while the stored track still spans exactly those
frames; ``reviewed_by`` and ``reviewed_at`` (UTC) say who decided and when.

``manual_counts`` holds counts made by a person (``traffic-job audit import`` or the page's tally): one row per
camera, line, direction, class and interval ``[start_ts, end_ts)``; ``direction`` and ``class`` may be ``all`` for a
total over them. ``source`` names where the row came from (the CSV file's name, or ``tally``), ``imported_at``
when (UTC). Importing the same interval, line, direction and class again replaces the row.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "crossing_reviews",
        sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("line_id", sa.String(), primary_key=True),
        sa.Column("frame", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("first_frame", sa.BigInteger(), nullable=False),
        sa.Column("last_frame", sa.BigInteger(), nullable=False),
        sa.Column("decision", sa.String(), nullable=False),
        sa.Column("class", sa.String()),
        sa.Column("reviewed_by", sa.String(), nullable=False),
        sa.Column("reviewed_at", sa.DateTime(), nullable=False),
    )
    op.create_table(
        "manual_counts",
        sa.Column("camera_id", sa.String(), primary_key=True),
        sa.Column("line_id", sa.String(), primary_key=True),
        sa.Column("direction", sa.String(), primary_key=True),
        sa.Column("class", sa.String(), primary_key=True),
        sa.Column("start_ts", sa.DateTime(), primary_key=True),
        sa.Column("end_ts", sa.DateTime(), primary_key=True),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.Column("source", sa.String(), nullable=False),
        sa.Column("imported_at", sa.DateTime(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("manual_counts")
    op.drop_table("crossing_reviews")
