"""The run and video manifest: which runs happened, and each video's state (processing, done, failed).

A video is a :class:`app.values.Video` (its row is :func:`video_row`); its id is derived from its content hash, so
every run, on any host, in any order, gives a file the same id. Its :class:`app.values.VideoStatus` is
``processing`` while a process owns it (``owner_pid``/``owner_host``), ``done`` once its rows are stored
(:func:`app.store.results.write_video_result`), ``failed`` with an error and no rows otherwise.
:func:`claim_video` decides and claims in one transaction (skipped, busy, or processing), :func:`release_video`
undoes a claim after an interruption, and :func:`cleanup_stale` fails the claims of owners that died.

Times (``started_at``, ``processed_at``, ``recorded_at``) are naive UTC, like every timestamp of the store.
Every function takes an open connection and runs inside the caller's transaction.
"""

from __future__ import annotations

import json
import os
import socket
from collections.abc import Callable, Iterable
from dataclasses import fields
from typing import Any

import sqlalchemy as sa
from sqlalchemy.dialects.postgresql import insert
from sqlalchemy.engine import Connection

from app.store.cameras import ensure_camera
from app.store.schema import PER_VIDEO_TABLES, runs, videos
from app.store.times import utc_now
from app.values import RunStatus, Video, VideoStatus

_NULL_WHEN_0 = ("fps", "frame_count", "width", "height")


def video_row(video: Video) -> dict[str, Any]:
    """The ``videos`` columns ``video`` fills: each column named like a :class:`~app.values.Video` field (the
    path as text, a stream fact not probed yet (0) as NULL)."""
    row: dict[str, Any] = {}
    for field in fields(video):
        if field.name in videos.c:
            value = getattr(video, field.name)
            if field.name == "path":
                value = str(value)
            elif field.name in _NULL_WHEN_0 and not value:
                value = None
            row[field.name] = value
    return row


def upsert_video(connection: Connection, video: Video, **state: Any) -> None:
    """Insert or update the videos row of ``video`` with the given state columns (status, error, ...)."""
    values = video_row(video)
    values.update(state)
    statement = insert(videos).values(**values)
    # video_id and sha256 identify the file: they never change.
    changed = {name: statement.excluded[name] for name in values if name not in ("video_id", "sha256")}
    connection.execute(statement.on_conflict_do_update(index_elements=["video_id"], set_=changed))
    ensure_camera(connection, video.camera_id, video.width or None, video.height or None)


def delete_video_rows(connection: Connection, video_id: int) -> None:
    """Delete a video's rows from every per-video table (tracks, points, events); keeps its videos row."""
    for table in PER_VIDEO_TABLES:
        connection.execute(table.delete().where(table.c.video_id == video_id))


def begin_run(
    connection: Connection,
    argv: list[str],
    config_json: str,
    version: str,
    owner: tuple[int, str, str | None] | None = None,
) -> int:
    """Insert a ``running`` run and return its run_id (from the ``runs_run_id_seq`` sequence).

    ``owner`` (pid, host, process token) is the process running it, by which :func:`close_dead_runs` knows it died.
    """
    pid, host, token = owner or (None, None, None)
    statement = (
        runs.insert()
        .values(
            started_at=utc_now(),
            argv=json.dumps(list(argv)),
            config_json=config_json,
            version=version,
            status=RunStatus.RUNNING,
            owner_pid=pid,
            owner_host=host,
            owner_started=token,
        )
        .returning(runs.c.run_id)
    )
    return int(connection.execute(statement).scalar_one())


def finish_run(connection: Connection, run_id: int, status: RunStatus, ok: int, failed: int, skipped: int) -> None:
    """Close a run: its final status and how many videos were done, failed and skipped."""
    connection.execute(
        runs.update()
        .where(runs.c.run_id == run_id)
        .values(finished_at=utc_now(), status=status, videos_ok=ok, videos_failed=failed, videos_skipped=skipped)
    )


_STATE_COLUMNS = (
    videos.c.video_id,
    videos.c.path,
    videos.c.camera_id,
    videos.c.recorded_at,
    videos.c.status,
    videos.c.model_sha256,
    videos.c.config_hash,
    videos.c.analytics_hash,
    videos.c.error,
    videos.c.processed_at,
    videos.c.run_id,
)


def lookup_video(connection: Connection, sha256: str) -> dict[str, Any] | None:
    """The state of the video with this content hash, or None when it was never seen."""
    row = connection.execute(sa.select(*_STATE_COLUMNS).where(videos.c.sha256 == sha256)).mappings().one_or_none()
    return dict(row) if row is not None else None


def lookup_videos(connection: Connection, sha256s: Iterable[str]) -> dict[str, dict[str, Any]]:
    """:func:`lookup_video` of many content hashes in one go: the state of each one seen, by hash."""
    wanted = list(dict.fromkeys(sha256s))
    found: dict[str, dict[str, Any]] = {}
    for start in range(0, len(wanted), 1000):
        rows = connection.execute(
            sa.select(videos.c.sha256, *_STATE_COLUMNS).where(videos.c.sha256.in_(wanted[start : start + 1000]))
        ).mappings()
        found.update((row["sha256"], {key: row[key] for key in row.keys() if key != "sha256"}) for row in rows)
    return found


def run_config(connection: Connection, run_id: int | None) -> dict[str, Any]:
    """The configuration a run recorded (``runs.config_json``, read); empty when unknown."""
    if run_id is None:
        return {}
    text = connection.execute(sa.select(runs.c.config_json).where(runs.c.run_id == run_id)).scalar_one_or_none()
    try:
        config = json.loads(text) if text else {}
    except ValueError:
        return {}
    return config if isinstance(config, dict) else {}


def set_video_path(connection: Connection, video_id: int, path: str) -> None:
    """Record that a stored video's file is now at ``path`` (renamed or moved, the same content)."""
    connection.execute(videos.update().where(videos.c.video_id == video_id).values(path=path))


def set_analytics_hash(connection: Connection, video_id: int, analytics_hash: str) -> None:
    """Record that a video's events now follow the camera file and settings of ``analytics_hash``."""
    connection.execute(videos.update().where(videos.c.video_id == video_id).values(analytics_hash=analytics_hash))


def _owner(video: Video) -> tuple[int, str]:
    return (video.owner_pid or os.getpid(), video.owner_host or socket.gethostname())


def _alive(alive: Callable[..., bool], pid: int, host: str | None, token: str | None) -> bool:
    """``alive(pid, host)``, or ``alive(pid, host, token)`` when the owner recorded its process token."""
    return alive(pid, host or "") if token is None else alive(pid, host or "", token)


def _claim_token(connection: Connection, run_id: int | None, pid: int, host: str | None) -> str | None:
    """The process token of a claim's owner: its run's, when that run was recorded by the same pid and host."""
    if run_id is None:
        return None
    row = connection.execute(
        sa.select(runs.c.owner_pid, runs.c.owner_host, runs.c.owner_started).where(runs.c.run_id == run_id)
    ).one_or_none()
    return row.owner_started if row is not None and (row.owner_pid, row.owner_host) == (pid, host) else None


def _take(connection: Connection, video: Video, run_id: int, owner: tuple[int, str]) -> None:
    """Make ``video`` ``processing`` for ``owner``; rows of an earlier result stay until the new one replaces them."""
    upsert_video(
        connection,
        video,
        status=VideoStatus.PROCESSING.value,
        error=None,
        run_id=run_id,
        processed_at=None,
        owner_pid=owner[0],
        owner_host=owner[1],
    )


def mark_failed(connection: Connection, video_id: int, error: str, run_id: int) -> None:
    """Mark a video failed with ``error`` and delete all its rows (nothing of a failed video stays visible)."""
    delete_video_rows(connection, video_id)
    connection.execute(
        videos.update()
        .where(videos.c.video_id == video_id)
        .values(
            status=VideoStatus.FAILED.value,
            error=error,
            run_id=run_id,
            processed_at=utc_now(),
            owner_pid=None,
            owner_host=None,
        )
    )


def fail_claim(connection: Connection, video_id: int, error: str, run_id: int) -> dict[str, Any] | None:
    """:func:`mark_failed` for a video that run ``run_id`` claimed, if the claim is still its own: then None.

    Another run may have taken the claim over (``process --force`` takes over a live claim) or stored the video
    meanwhile (two runs of one content share its result shard, and the first to land it deletes it): its rows
    are that run's, so nothing is touched and the video's current state is returned (``status``, ``run_id``, ...;
    empty when its row is gone).
    """
    row = connection.execute(sa.select(*_STATE_COLUMNS).where(videos.c.video_id == video_id)).mappings().one_or_none()
    if row is None:
        return {}  # removed meanwhile: a newer file at its path replaced it (delete_superseded)
    if row["status"] != VideoStatus.PROCESSING or row["run_id"] != run_id:
        return dict(row)
    mark_failed(connection, video_id, error, run_id)
    return None


def mark_failed_new(connection: Connection, video: Video, error: str, run_id: int) -> None:
    """Like :func:`mark_failed` for a video that may have no row yet (it failed before being claimed)."""
    delete_video_rows(connection, video.video_id)
    upsert_video(
        connection,
        video,
        status=VideoStatus.FAILED.value,
        error=error,
        run_id=run_id,
        processed_at=utc_now(),
        owner_pid=None,
        owner_host=None,
    )


def cleanup_stale(connection: Connection, alive: Callable[..., bool]) -> list[int]:
    """Turn ``processing`` videos whose owner is gone into ``failed`` and delete their rows.

    ``alive(pid, host)`` says whether an owner still runs (it should answer True for hosts it cannot check); it is
    called as ``alive(pid, host, token)`` for an owner that recorded its process token.
    A row without an owner counts as abandoned. Returns the cleaned video ids.
    """
    claimed = connection.execute(
        sa.select(videos.c.video_id, videos.c.owner_pid, videos.c.owner_host, videos.c.run_id).where(
            videos.c.status == VideoStatus.PROCESSING.value
        )
    ).all()
    cleaned: list[int] = []
    for row in claimed:
        if row.owner_pid is not None and _alive(
            alive,
            int(row.owner_pid),
            row.owner_host,
            _claim_token(connection, row.run_id, row.owner_pid, row.owner_host),
        ):
            continue
        error = f"interrupted: process {row.owner_pid} on {row.owner_host} (run {row.run_id}) ended mid-video"
        mark_failed(connection, row.video_id, error, row.run_id)
        cleaned.append(int(row.video_id))
    return cleaned


def cleanup_dead_runs(connection: Connection, alive: Callable[..., bool]) -> list[int]:
    """:func:`cleanup_stale`, mark the runs of the cleaned videos ``interrupted``, and close every other run
    whose process died while it said ``running`` (:func:`close_dead_runs`); returns the cleaned video ids."""
    cleaned = cleanup_stale(connection, alive)
    interrupt_runs_of(connection, cleaned)
    close_dead_runs(connection, alive)
    return cleaned


def close_dead_runs(connection: Connection, alive: Callable[..., bool]) -> list[int]:
    """Mark ``running`` runs whose recorded process is gone ``interrupted`` (killed before their first claim or
    between videos, or stopped by a full disk or a held lock before they could say so). Runs recorded before
    owners were (no ``owner_pid``) are left as they are. Returns the closed run ids."""
    running = connection.execute(
        sa.select(runs.c.run_id, runs.c.owner_pid, runs.c.owner_host, runs.c.owner_started).where(
            (runs.c.status == RunStatus.RUNNING) & runs.c.owner_pid.is_not(None)
        )
    ).all()
    dead = [int(r.run_id) for r in running if not _alive(alive, int(r.owner_pid), r.owner_host, r.owner_started)]
    if dead:
        connection.execute(
            runs.update().where(runs.c.run_id.in_(dead)).values(status=RunStatus.INTERRUPTED, finished_at=utc_now())
        )
    return dead


def claim_video(
    connection: Connection, video: Video, run_id: int, force: bool, alive: Callable[..., bool]
) -> tuple[VideoStatus, dict[str, Any] | None]:
    """Decide and claim in one transaction, so two runs never both process a video, nor skip it on stale news.

    Returns the decision and the video's whole row before the claim (None for a new video), which
    :func:`release_video` puts back when the run is stopped mid-video. The decision: ``PROCESSING`` (this
    process now owns it), ``SKIPPED`` (done with the same model and config) or ``BUSY`` (a live owner has it).

    A ``done`` video with the same ``model_sha256`` and ``config_hash`` is skipped unless ``force``. A video
    another owner holds in ``processing`` is ``busy`` while ``alive(pid, host)`` says that owner runs (``force``
    takes it over anyway: writes replace a video's rows whole, so a duplicate run wastes work but doubles
    nothing). Otherwise the video becomes ``processing`` for this owner, keeping any rows of a previous result
    until the new one replaces them. First, ``failed`` rows of older contents of the same path are dropped:
    they have no rows, and the file they describe is gone.
    """
    connection.execute(
        videos.delete().where(
            (videos.c.path == str(video.path))
            & (videos.c.video_id != video.video_id)
            & (videos.c.status == VideoStatus.FAILED.value)
        )
    )
    row = connection.execute(sa.select(videos).where(videos.c.video_id == video.video_id)).mappings().one_or_none()
    previous = dict(row) if row is not None else None
    owner = _owner(video)
    if previous is not None and not force:
        if (
            previous["status"] == VideoStatus.DONE
            and previous["model_sha256"] == video.model_sha256
            and previous["config_hash"] == video.config_hash
        ):
            return VideoStatus.SKIPPED, previous
        held_by = (previous["owner_pid"], previous["owner_host"])
        if previous["status"] == VideoStatus.PROCESSING and held_by != owner and held_by[0] is not None:
            token = _claim_token(connection, previous["run_id"], *held_by)
            if _alive(alive, int(held_by[0]), held_by[1], token):
                return VideoStatus.BUSY, previous
    _take(connection, video, run_id, owner)
    return VideoStatus.PROCESSING, previous


def release_video(
    connection: Connection, video: Video, previous: dict[str, Any] | None, error: str, run_id: int
) -> bool:
    """Give up a claim after an interruption; True when something changed.

    Only a video this owner still holds in ``processing`` is touched (a result written just before the
    interruption stays). A video that was ``done`` before the claim gets its previous row back, its rows never
    having been touched; any other becomes ``failed`` with ``error`` and no rows.
    """
    current = connection.execute(
        sa.select(videos.c.status, videos.c.owner_pid, videos.c.owner_host).where(videos.c.video_id == video.video_id)
    ).one_or_none()
    if (
        current is None
        or current.status != VideoStatus.PROCESSING
        or (current.owner_pid, current.owner_host) != _owner(video)
    ):
        return False
    if previous is not None and previous["status"] == VideoStatus.DONE:
        restored = {k: v for k, v in previous.items() if k not in ("video_id", "sha256")}
        connection.execute(videos.update().where(videos.c.video_id == video.video_id).values(**restored))
    else:
        mark_failed(connection, video.video_id, error, run_id)
    return True


def delete_superseded(connection: Connection, video: Video) -> list[int]:
    """Delete the rows and videos rows of older contents of ``video``'s path (not ``processing`` ones).

    A path holds one recording: a file copied again after a truncated copy, or re-exported, replaces what was
    stored for its earlier contents, instead of being counted beside it. Returns the deleted video ids.
    """
    stale = (
        connection.execute(
            sa.select(videos.c.video_id).where(
                (videos.c.path == str(video.path))
                & (videos.c.video_id != video.video_id)
                & (videos.c.status != VideoStatus.PROCESSING.value)
            )
        )
        .scalars()
        .all()
    )
    _delete_videos(connection, [int(v) for v in stale])
    return [int(v) for v in stale]


def _delete_videos(connection: Connection, video_ids: list[int]) -> None:
    """Delete these videos' rows from every per-video table and their videos rows."""
    for video_id in video_ids:
        delete_video_rows(connection, video_id)
        connection.execute(videos.delete().where(videos.c.video_id == video_id))


def forget_failures_at(connection: Connection, video: Video) -> int:
    """Delete the failed rows of other contents at ``video``'s path, now that this content is found done there:
    the truncated copy that failed last night and is whole again, say, would be listed as failed for ever.
    Returns how many went (none: nothing is written)."""
    stale = sa.and_(
        videos.c.path == str(video.path),
        videos.c.video_id != video.video_id,
        videos.c.status == VideoStatus.FAILED.value,
    )
    ids = [int(v) for v in connection.execute(sa.select(videos.c.video_id).where(stale)).scalars().all()]
    _delete_videos(connection, ids)
    return len(ids)


def interrupt_runs_of(connection: Connection, video_ids: list[int]) -> None:
    """Mark the runs that last touched these videos ``interrupted`` if they still say ``running``.

    Called with the videos :func:`cleanup_stale` just cleaned: their runs' processes are gone.
    """
    if video_ids:
        owners = sa.select(videos.c.run_id).where(videos.c.video_id.in_(video_ids)).scalar_subquery()
        connection.execute(
            runs.update()
            .where(runs.c.run_id.in_(owners) & (runs.c.status == RunStatus.RUNNING))
            .values(status=RunStatus.INTERRUPTED)
        )
