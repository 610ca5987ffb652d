"""Track labels: a person's judgement of a stored track's vehicle type, made in ``traffic-job ui``.

Revision ID: 0005
Revises: 0004
Create date: 2026-12-17

``track_labels`` holds one row per labelled track (the newest label wins): ``label`` is one of car, van, truck,
bus, other (not a vehicle of those types) or skip (looked at, left undecided), ``labelled_by`` who set it and
``labelled_at`` when (UTC). ``classify train`` learns the vehicle-type classifier from these rows. Like the other
per-track tables it has no foreign key (see 0001); unlike them it is not replaced when a video is re-detected,
because a person's work must not vanish with a rerun. A rerun may reuse a track id for another vehicle, so a
label also keeps the ``first_frame`` and ``last_frame`` its track had, and counts only while the stored track
still spans exactly those frames (``app.store.labels``).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "track_labels",
        sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("first_frame", sa.BigInteger(), nullable=False),
        sa.Column("last_frame", sa.BigInteger(), nullable=False),
        sa.Column("label", sa.String(), nullable=False),
        sa.Column("labelled_by", sa.String(), nullable=False),
        sa.Column("labelled_at", sa.DateTime(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("track_labels")
