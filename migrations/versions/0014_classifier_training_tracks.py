"""The tracks whose labels the type classifier applied to a video learnt from: ``classifier_training_tracks``.

Revision ID: 0014
Revises: 0013
Create date: 2026-12-24

``classify train`` learns from the tracks' labels, and a review's class is its track's label. Once ``classify
apply`` has re-classed those very tracks, their counted class is what the person said, so the class confusion of
``report accuracy`` would score the classifier on its own training labels (100 % right, by construction).
``classify apply`` now writes here, per video it re-classes, the stored tracks the classifier learnt from (its
checkpoint's ``trained_tracks``), replacing what an earlier apply wrote for that video, and ``process`` with a type
classifier does the same for the videos it stores; the confusion leaves those tracks' reviews out and says how
many. Rows belong to their video and go when it is processed again, as its tracks do. Without a classifier the
table is empty and every output is what it was.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0014"
down_revision: str | Sequence[str] | None = "0013"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "classifier_training_tracks",
        sa.Column("video_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("track_id", sa.BigInteger(), primary_key=True, autoincrement=False),
        sa.Column("applied_at", sa.DateTime(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("classifier_training_tracks")
