"""The DuckDB file: short transactions on fresh connections, waiting politely for other processes.

DuckDB lets one process open a database file read-write, and while it has the file open no other process can open
it at all, not even read-only (the second one fails at connect time with "Could not set lock on file ... PID n").
So :class:`Database` never keeps the file open: every operation connects, runs one transaction and disconnects
(SQLAlchemy ``NullPool``), and a connect that hits another process's lock is retried with backoff until
``lock_timeout_s``, then reported as :class:`app.errors.DatabaseError` naming the holder's pid. Several runs, and
``traffic-job db status`` while a run is going, therefore share one file by taking turns.

Inside one process, connections to a file share one DuckDB instance and run concurrently under optimistic
concurrency control, where two threads inserting the same key (say, a new camera) fail with a constraint error
instead of waiting. So transactions on a file are also serialized per process (a re-entrant lock per path); they
are short, and DuckDB would only let one process write at a time anyway.

Schema policy (:meth:`Database.ensure_schema`): a new or empty file is migrated to the newest revision
automatically (what ``process`` needs on its first night); a file at an older revision is only migrated by an
explicit ``traffic-job db upgrade`` (or ``ensure_schema(auto_upgrade=True)``), because migrating a shared database
is an operator's decision (back it up first, other hosts may still run the old version); a file at a revision this
version does not know, or with foreign tables and no revision, is refused.
"""

from __future__ import annotations

import random
import re
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import duckdb
import pyarrow as pa
import sqlalchemy as sa
from sqlalchemy.engine import Connection
from sqlalchemy.pool import NullPool

from app.errors import DatabaseError
from app.store import cameras, manifest, migrate, queries, results
from app.store.manifest import VideoRecord, video_id_for
from app.types import TrackPoints, TrackSummary

__all__ = ["Database", "VideoRecord", "video_id_for"]

T = TypeVar("T")

_LOCK_PID = re.compile(r"PID (\d+)")


def _is_lock_error(exc: BaseException) -> bool:
    """True when DuckDB refused to open the file because another process holds it."""
    orig = getattr(exc, "orig", exc)
    text = str(orig)
    return isinstance(orig, duckdb.IOException) and ("Could not set lock" in text or "Conflicting lock" in text)


_PROCESS_LOCKS: dict[Path, threading.RLock] = {}
_PROCESS_LOCKS_GUARD = threading.Lock()


def _process_lock(path: Path) -> threading.RLock:
    """The lock serializing this process's transactions on ``path``."""
    key = path.resolve()
    with _PROCESS_LOCKS_GUARD:
        return _PROCESS_LOCKS.setdefault(key, threading.RLock())


class Database:
    """A traffic-job DuckDB file.

    Example::

        db = Database(Path("traffic.duckdb"))
        db.ensure_schema()
        run_id = db.begin_run(sys.argv, config_json, __version__)
    """

    def __init__(self, path: Path, lock_timeout_s: float = 60.0) -> None:
        self.path = Path(path)
        self.lock_timeout_s = float(lock_timeout_s)
        # URL.create, not an f-string: a '?' or '#' in the path would be read as URL syntax and open another file.
        self._engine = sa.create_engine(sa.engine.URL.create("duckdb", database=str(self.path)), poolclass=NullPool)
        self._lock = _process_lock(self.path)

    def __repr__(self) -> str:
        return f"Database({str(self.path)!r})"

    # -- connections -------------------------------------------------------------------------------------------

    def _connect(self, create: bool, deadline: float) -> Connection:
        if not create and not self.path.is_file():
            raise DatabaseError(f"{self.path}: no such database (create it with `traffic-job db upgrade --db PATH`)")
        if create:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        delay = 0.02
        while True:
            try:
                return self._engine.connect()
            except sa.exc.DBAPIError as exc:
                if not _is_lock_error(exc):
                    raise DatabaseError(f"{self.path}: cannot open the database: {exc.orig}") from exc
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    match = _LOCK_PID.search(str(exc.orig))
                    holder = f"pid {match.group(1)}" if match else "pid unknown"
                    raise DatabaseError(
                        f"{self.path} is in use by another process ({holder}); gave up after "
                        f"{self.lock_timeout_s:g} s. DuckDB allows one process at a time: wait for it to finish, "
                        "or raise the lock timeout"
                    ) from exc
                time.sleep(min(delay * random.uniform(0.5, 1.0), remaining))
                delay = min(delay * 2, 0.5)

    @contextmanager
    def transaction(self, create: bool = False) -> Iterator[Connection]:
        """One transaction on a fresh connection, committed on success and rolled back on any error.

        Waits up to ``lock_timeout_s`` for another process to release the file, and for other threads of this
        process to finish theirs. ``create`` allows a missing file to be created (only migrations need that).
        """
        deadline = time.monotonic() + self.lock_timeout_s
        if not self._lock.acquire(timeout=max(self.lock_timeout_s, 0.0)):
            raise DatabaseError(
                f"{self.path} stayed busy with another transaction of this process for {self.lock_timeout_s:g} s"
            )
        try:
            connection = self._connect(create, deadline)
            try:
                with connection.begin():
                    yield connection
            finally:
                connection.close()
        finally:
            self._lock.release()

    def _run(self, work: Callable[[Connection], T], create: bool = False) -> T:
        """``work(connection)`` in one transaction."""
        with self.transaction(create) as connection:
            return work(connection)

    # -- schema ------------------------------------------------------------------------------------------------

    def current_revision(self) -> str | None:
        """The Alembic revision of the file (None for a missing file or one never migrated)."""
        if not self.path.is_file():
            return None
        return self._run(migrate.current_revision)

    def upgrade(self, revision: str = "head") -> str | None:
        """Create the schema or migrate it to ``revision``; returns the revision reached."""

        def work(connection: Connection) -> str | None:
            current = migrate.current_revision(connection)
            if current is None:
                self._refuse_foreign_tables(connection)
            elif current not in migrate.known_revisions():
                raise self._newer_schema(current)
            migrate.upgrade(connection, revision)
            return migrate.current_revision(connection)

        return self._run(work, create=True)

    def downgrade(self, revision: str) -> str | None:
        """Migrate down to ``revision`` (``"base"`` removes every traffic-job table); returns the revision reached."""

        def work(connection: Connection) -> str | None:
            migrate.downgrade(connection, revision)
            return migrate.current_revision(connection)

        return self._run(work)

    def ensure_schema(self, auto_upgrade: bool = False) -> str:
        """Make sure the file has the schema this version needs, creating it on a new or empty file.

        An older revision is migrated only with ``auto_upgrade``; otherwise it raises :class:`DatabaseError`
        asking for ``traffic-job db upgrade``. Returns the head revision.
        """
        head = migrate.head_revision()

        def work(connection: Connection) -> str:
            current = migrate.current_revision(connection)
            if current == head:
                return head
            if current is None:
                self._refuse_foreign_tables(connection)
            elif current not in migrate.known_revisions():
                raise self._newer_schema(current)
            elif not auto_upgrade:
                raise DatabaseError(
                    f"{self.path} has schema revision {current}, this traffic-job needs {head}: back the file up, "
                    f"then run `traffic-job db upgrade --db {self.path}`"
                )
            migrate.upgrade(connection, "head")
            return head

        return self._run(work, create=True)

    def _refuse_foreign_tables(self, connection: Connection) -> None:
        names = set(sa.inspect(connection).get_table_names()) - {"alembic_version"}
        if names:
            raise DatabaseError(
                f"{self.path} holds tables ({', '.join(sorted(names)[:5])}) but no traffic-job schema revision; "
                "use a new file"
            )

    def _newer_schema(self, current: str) -> DatabaseError:
        return DatabaseError(
            f"{self.path} has schema revision {current}, newer than this traffic-job knows "
            f"(head {migrate.head_revision()}): upgrade traffic-job"
        )

    # -- runs and the video manifest ---------------------------------------------------------------------------

    @staticmethod
    def video_id_for(sha256: str) -> int:
        """The deterministic video id of a file's SHA-256 (see :func:`app.store.manifest.video_id_for`)."""
        return video_id_for(sha256)

    def begin_run(self, argv: list[str], config_json: str, version: str) -> int:
        """Record a new run as ``running``; returns its run_id."""
        return self._run(lambda c: manifest.begin_run(c, argv, config_json, version))

    def finish_run(self, run_id: int, status: str, ok: int, failed: int, skipped: int) -> None:
        """Close a run with its final status (``ok`` or ``failed``) and video counts."""
        self._run(lambda c: manifest.finish_run(c, run_id, status, ok, failed, skipped))

    def lookup_video(self, sha256: str) -> dict[str, Any] | None:
        """``{video_id, status, model_sha256, config_hash, error, processed_at}`` of a file, or None if unknown."""
        return self._run(lambda c: manifest.lookup_video(c, sha256))

    def mark_processing(self, video: VideoRecord, run_id: int) -> bool:
        """Claim a video for this process; False when another live owner is processing it."""
        return self._run(lambda c: manifest.mark_processing(c, video, run_id))

    def claim_video(
        self, video: VideoRecord, run_id: int, force: bool, alive: Callable[[int, str], bool]
    ) -> manifest.Claim:
        """Skip, report busy, or claim ``video`` for this process, decided in one transaction."""
        return self._run(lambda c: manifest.claim_video(c, video, run_id, force, alive))

    def release_video(self, video: VideoRecord, previous: dict[str, Any] | None, error: str, run_id: int) -> bool:
        """Undo this process's claim after an interruption (previous done row back, else failed)."""
        return self._run(lambda c: manifest.release_video(c, video, previous, error, run_id))


    def mark_failed(self, video_id: int, error: str, run_id: int) -> None:
        """Mark a known video failed and delete every row it has."""
        self._run(lambda c: manifest.mark_failed(c, video_id, error, run_id))

    def mark_failed_new(self, video: VideoRecord, error: str, run_id: int) -> None:
        """Record a video that failed before it was claimed (its row may not exist yet); deletes its rows."""
        self._run(lambda c: manifest.mark_failed_new(c, video, error, run_id))

    def cleanup_stale(self, alive: Callable[[int, str], bool]) -> list[int]:
        """Fail and clean every ``processing`` video whose owner ``alive(pid, host)`` says is gone."""
        return self._run(lambda c: manifest.cleanup_stale(c, alive))

    def cleanup_dead_runs(self, alive: Callable[[int, str], bool]) -> list[int]:
        """:meth:`cleanup_stale`, and mark the runs of the cleaned videos ``interrupted``, in one transaction."""

        def work(connection: Connection) -> list[int]:
            cleaned = manifest.cleanup_stale(connection, alive)
            manifest.interrupt_runs_of(connection, cleaned)
            return cleaned

        return self._run(work)

    # -- results -----------------------------------------------------------------------------------------------

    def write_video_result(
        self,
        video: VideoRecord,
        tracks: TrackSummary,
        points: TrackPoints,
        events: Mapping[str, pa.Table],
        run_id: int,
    ) -> None:
        """Replace everything stored for ``video`` with this result in one transaction; the video becomes done."""
        self._run(lambda c: results.write_video_result(c, video, tracks, points, events, run_id))

    def write_video_tables(self, video: VideoRecord, tables: Mapping[str, pa.Table], run_id: int) -> None:
        """Replace everything stored for ``video`` with ready tables (a result shard's) in one transaction."""
        self._run(lambda c: results.write_video_tables(c, video, tables, run_id))

    def write_events(self, video_id: int, events: Mapping[str, pa.Table]) -> None:
        """Replace a video's event rows (``traffic-job analyze`` after a zone change) in one transaction."""
        self._run(lambda c: results.write_events(c, video_id, events))

    def read_track_points(self, video_id: int) -> TrackPoints:
        """A stored video's track points, with ``t_seconds`` relative to its ``recorded_at``."""
        return self._run(lambda c: results.read_track_points(c, video_id))

    def read_track_summary(self, video_id: int) -> TrackSummary:
        """A stored video's tracks (class vote, extent), with times relative to its ``recorded_at``."""
        return self._run(lambda c: results.read_track_summary(c, video_id))

    def upsert_camera(
        self,
        camera_id: str,
        width: int,
        height: int,
        zones_hash: str,
        zones: Sequence[Mapping[str, Any]],
        name: str | None = None,
    ) -> None:
        """Create or update a camera and replace its zones (rows: zone_id, kind, geometry_wkt, ...)."""
        self._run(lambda c: cameras.upsert_camera(c, camera_id, width, height, zones_hash, zones, name))

    # -- queries -----------------------------------------------------------------------------------------------

    def status_summary(self, last_runs: int = 5, max_failed: int = 20) -> dict[str, Any]:
        """What ``traffic-job db status`` prints: revision, videos by status, failed videos, last runs."""
        return self._run(lambda c: queries.status_summary(c, last_runs, max_failed))

    def video_files(self) -> list[dict[str, Any]]:
        """``{path, size_bytes, status}`` of every known video (to tell which files of a folder are pending)."""
        return self._run(queries.video_files)

    def tracks_per_class(self) -> list[dict[str, Any]]:
        """Tracks per class per video (a sample of the SQL users write on the tables)."""
        return self._run(queries.tracks_per_class)

    def line_counts(self, video_id: int) -> dict[str, dict[str, dict[str, int]]]:
        """Crossings of one video per line, direction and class."""
        return self._run(lambda c: queries.line_counts(c, video_id))

    def done_videos(self, camera_id: str | None = None) -> list[dict[str, Any]]:
        """Videos stored completely (for recomputing events), oldest recording first."""
        return self._run(lambda c: queries.done_videos(c, camera_id))
