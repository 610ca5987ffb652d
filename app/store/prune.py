"""Retention: delete old track points, keep the tracks and events they gave (``traffic-job db prune``).

Track points are nearly all of an archive's bytes (one row per vehicle per frame); the counts, flows, speeds and
reports read only tracks and events. :func:`prune_points` deletes the points of every done video whose tracks
all ended before a date, and marks those videos (``videos.points_pruned_at``, migration 0009) so that re-analysis,
which recomputes events from the points, refuses them instead of storing empty events. It runs in the caller's
transaction: killed mid-way, the file is as it was before.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from app.store.schema import track_points, tracks, videos
from app.store.times import utc_now
from app.values import VideoStatus


@dataclass(frozen=True)
class Pruned:
    """What a prune deleted (or, dry, would delete): videos newly pruned, their track points, and the first and
    last recording start among them (None when no video)."""

    videos: int
    points: int
    first_recorded: datetime | None
    last_recorded: datetime | None


def _prunable(before: datetime) -> sa.Select:
    """Done videos not pruned yet whose every track ended before ``before`` (naive UTC)."""
    ended = sa.select(tracks.c.video_id).group_by(tracks.c.video_id).having(sa.func.max(tracks.c.last_ts) < before)
    return sa.select(videos.c.video_id).where(
        videos.c.status == VideoStatus.DONE, videos.c.points_pruned_at.is_(None), videos.c.video_id.in_(ended)
    )


def prune_points(connection: Connection, before: datetime, dry_run: bool = False) -> Pruned:
    """Delete the track points of the done videos whose tracks all ended before ``before`` (naive UTC) and set
    their ``points_pruned_at``; tracks and events stay. ``dry_run``: count only. Caller's transaction."""
    chosen = _prunable(before).subquery()
    first, last, n_videos = connection.execute(
        sa.select(sa.func.min(videos.c.recorded_at), sa.func.max(videos.c.recorded_at), sa.func.count()).where(
            videos.c.video_id.in_(sa.select(chosen.c.video_id))
        )
    ).one()
    in_chosen = track_points.c.video_id.in_(sa.select(chosen.c.video_id))
    if dry_run:
        points = connection.execute(sa.select(sa.func.count()).select_from(track_points).where(in_chosen)).scalar_one()
        return Pruned(int(n_videos), int(points), first, last)
    # Mark first: the marked set is the chosen one, and the delete then reads the marks, not the tracks again.
    now = utc_now()
    connection.execute(
        videos.update().where(videos.c.video_id.in_(sa.select(chosen.c.video_id))).values(points_pruned_at=now)
    )
    marked = sa.select(videos.c.video_id).where(videos.c.points_pruned_at == now)
    points = connection.execute(track_points.delete().where(track_points.c.video_id.in_(marked))).rowcount
    return Pruned(int(n_videos), int(points), first, last)
