"""Run owners: the process that runs each run, with its identity.

Revision ID: 0006
Revises: 0005
Create date: 2026-12-17

``runs.owner_pid``/``owner_host`` name the process of a run and ``owner_started`` its identity (boot id and start
time, ``app.common.processes.process_token``). A run whose process died before its first claim, between videos,
or while waiting for the database lock is then closed as ``interrupted`` by the next run instead of staying
``running``; and a claim (``videos.owner_pid``/``owner_host``, made by its run's process) whose pid now belongs
to another process (after a reboot, or over a long uptime) is judged dead instead of ``busy`` forever. Runs
stored before this revision have no owner: their claims are judged by the pid, as before.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column("runs", sa.Column("owner_pid", sa.Integer()))
    op.add_column("runs", sa.Column("owner_host", sa.String()))
    op.add_column("runs", sa.Column("owner_started", sa.String()))


def downgrade() -> None:
    op.drop_column("runs", "owner_started")
    op.drop_column("runs", "owner_host")
    op.drop_column("runs", "owner_pid")
