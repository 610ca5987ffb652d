"""The DuckDB file: short transactions on fresh connections, waiting politely for other processes.

DuckDB lets one process open a database file read-write, and while it has the file open no other process can open
it at all, not even read-only (the second one fails at connect time with "Could not set lock on file ... PID n").
So :class:`Database` never keeps the file open: every operation connects, runs one transaction and disconnects
(SQLAlchemy ``NullPool``), and a connect that hits another process's lock is retried with backoff until
``lock_timeout_s``, then reported as :class:`app.errors.DatabaseError` naming the holder's pid. Several runs, and
``traffic-job db status`` while a run is going, therefore share one file by taking turns. Only around a few short
transactions in a row does :meth:`Database.kept_open` hold the file between them, to open it once for all.

Readers (reports, ``db status``, ``render``) open the file read-only (``Database(path, read_only=True)``): they
need no write permission on it (a read-only file or file system), and several of them may read it at once.

Inside one process, connections to a file share one DuckDB instance and run concurrently under optimistic
concurrency control, where two threads inserting the same key (say, a new camera) fail with a constraint error
instead of waiting. So transactions on a file are also serialized per process (a re-entrant lock per path); they
are short, and DuckDB would only let one process write at a time anyway.

Everything else the store does is a function of an open connection in its modules (``manifest``, ``results``,
``cameras``, ``queries``, ``report_queries``), called through :meth:`Database.run` (one transaction) or inside
:meth:`Database.transaction`; the class declares no operation twice.

Schema policy (:meth:`Database.ensure_schema`): a new or empty file is migrated to the newest revision
automatically (what ``process`` needs on its first night); a file at an older revision is only migrated by an
explicit ``traffic-job db upgrade`` (or ``ensure_schema(auto_upgrade=True)``), because migrating a shared database
is an operator's decision (back it up first, other hosts may still run the old version); a file at a revision this
version does not know, or with foreign tables and no revision, is refused.
"""

from __future__ import annotations

import errno
import random
import re
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import duckdb
import sqlalchemy as sa
from sqlalchemy.engine import Connection
from sqlalchemy.pool import NullPool

from app.errors import DatabaseError
from app.store import migrate

T = TypeVar("T")

_LOCK_PID = re.compile(r"PID (\d+)")


def _is_disk_full(exc: BaseException) -> bool:
    """Whether a DuckDB or OS error says the disk (or quota) is full."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return "no space left on device" in str(getattr(exc, "orig", exc)).lower()


def _is_permission_error(exc: BaseException) -> bool:
    """Whether a DuckDB or OS error says this user may not write a file the database needs (its WAL beside it)."""
    if isinstance(exc, PermissionError):
        return True
    text = str(getattr(exc, "orig", exc))
    # EPERM: a file made immutable (chattr +i), which root may not write either
    return any(words in text for words in ("Permission denied", "Read-only file system", "Operation not permitted"))


def cannot_write(path: Path, exc: BaseException) -> DatabaseError:
    """The error for a transaction rolled back because ``path`` (or its log) may not be written, with the remedy:
    another user, or another disk where the file system is mounted read-only (where root is refused too)."""
    cause = getattr(exc, "orig", exc)
    if "Read-only file system" in str(cause) or getattr(cause, "errno", None) == errno.EROFS:
        remedy = "its file system is mounted read-only: give a --db on a writable disk"
    elif "Operation not permitted" in str(cause) or getattr(cause, "errno", None) == errno.EPERM:
        remedy = "the file is marked immutable or append-only, for root too: see lsattr, lift it with chattr"
    else:
        remedy = "run as a user who may write the file and its folder"
    return DatabaseError(
        f"{path}: cannot write the database or its log beside it ({cause}); this transaction was rolled back ({remedy})"
    )


NOT_DUCKDB = "not a DuckDB database file (--db names the .duckdb file the job writes)"

_IN_MEMORY_READ_ONLY = "Cannot launch in-memory database in read-only mode"
"""DuckDB's error for a read-only open of a file it reads as no database (a CSV file)."""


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


def require_database_file(path: Path, hint: str) -> None:
    """DatabaseError unless ``path`` is a file: "no such database (``hint``)", or that it is a folder."""
    if path.is_dir():
        raise DatabaseError(f"{path}: is a folder; give the database file (traffic.duckdb, say) in it")
    if not path.is_file():
        raise DatabaseError(f"{path}: no such database ({hint})")


class Database:
    """A traffic-job DuckDB file.

    Example::

        db = Database(Path("traffic.duckdb"))
        db.ensure_schema()
        run_id = db.run(manifest.begin_run, sys.argv, config_json, __version__)
    """

    def __init__(self, path: Path, lock_timeout_s: float = 60.0, read_only: bool = False) -> None:
        self.path = Path(path)
        self.lock_timeout_s = float(lock_timeout_s)
        self.read_only = bool(read_only)
        # URL.create, not an f-string: a '?' or '#' in the path would be read as URL syntax and open another file.
        self._engine = sa.create_engine(
            sa.engine.URL.create("duckdb", database=str(self.path)),
            poolclass=NullPool,
            connect_args={"read_only": True} if self.read_only else {},
        )
        self._lock = _process_lock(self.path)
        self._checked_file = False

    def __repr__(self) -> str:
        return f"Database({str(self.path)!r})"

    # -- connections -------------------------------------------------------------------------------------------

    def _connect(self, create: bool, deadline: float) -> Connection:
        if create and self.read_only:
            raise DatabaseError(f"{self.path}: opened read-only, cannot create or migrate it")
        if create:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        else:
            require_database_file(self.path, "create it with `traffic-job db upgrade --db PATH`")
        delay = 0.02
        while True:
            try:
                return self._checked(self._engine.connect())
            except sa.exc.DBAPIError as exc:
                if _IN_MEMORY_READ_ONLY in str(exc.orig):
                    raise DatabaseError(f"{self.path}: {NOT_DUCKDB}") from None
                if _is_permission_error(exc) and self.read_only:
                    raise DatabaseError(
                        f"{self.path}: cannot read the database ({exc.orig}): run as a user who may read the file"
                    ) from None
                if _is_permission_error(exc):
                    raise cannot_write(self.path, exc) from None
                if not _is_lock_error(exc):
                    raise DatabaseError(f"{self.path}: cannot open the database: {exc.orig}") from exc
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    match = _LOCK_PID.search(str(exc.orig))
                    holder = f"pid {match.group(1)}" if match else "pid unknown"
                    raise DatabaseError(
                        f"{self.path} is in use by another process ({holder}); gave up after "
                        f"{self.lock_timeout_s:g} s. DuckDB allows one process at a time: wait for it to finish, "
                        "or raise the wait (output.lock_timeout_s in a job file)"
                    ) from exc
                time.sleep(min(delay * random.uniform(0.5, 1.0), remaining))
                delay = min(delay * 2, 0.5)

    def _checked(self, connection: Connection) -> Connection:
        """``connection`` when it opened a database file; DatabaseError when DuckDB opened something else (it
        reads a CSV file as an in-memory database of one table, where the error would come later, as a missing
        table). Never opens the file itself: closing any descriptor of it would drop DuckDB's lock on it. Checked
        on the first connection only: the file is the same for the next ones."""
        if self._checked_file:
            return connection
        try:
            where = connection.exec_driver_sql(
                "SELECT path FROM duckdb_databases() WHERE database_name = current_database()"
            ).scalar()
            connection.rollback()
        except BaseException:
            connection.close()
            raise
        if where is None:
            connection.close()
            raise DatabaseError(f"{self.path}: {NOT_DUCKDB}")
        self._checked_file = True
        return connection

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
            except (sa.exc.DBAPIError, OSError) as exc:
                if _is_permission_error(exc):
                    raise cannot_write(self.path, exc) from None
                if not _is_disk_full(exc):
                    raise
                raise DatabaseError(
                    f"{self.path}: no space left on device; this transaction was rolled back, the file is as it "
                    "was before it (free some space, then run again)"
                ) from None
            finally:
                connection.close()
        finally:
            self._lock.release()

    @contextmanager
    def kept_open(self) -> Iterator[None]:
        """Keep the file open across the transactions inside. Each still connects, commits and disconnects, but
        DuckDB keeps the file and its catalog loaded meanwhile, so their connects take under a millisecond instead of
        20-40 ms each (DuckDB shares one instance among a process's connections to a file). Other processes wait for
        the file meanwhile, as they do during a transaction, so this goes only around a few short transactions in a
        row (a run's start, one video's claim or landing), never around detection. Does nothing where the file does
        not exist yet (the first transaction inside creates it)."""
        if not self.path.is_file():
            yield
            return
        held = self._connect(False, time.monotonic() + self.lock_timeout_s)  # waits for the file like a transaction
        try:
            yield
        finally:
            held.close()

    def run(self, work: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``work(connection, *args, **kwargs)`` in one transaction: how the app and the reports call the store's
        functions (:mod:`app.store.manifest`, :mod:`~app.store.results`, :mod:`~app.store.queries`, ...), e.g.
        ``db.run(manifest.claim_video, record, run_id, force, alive)``; ``with db.transaction() as c`` when several
        go in one transaction."""
        with self.transaction() as connection:
            return work(connection, *args, **kwargs)

    def _run(self, work: Callable[[Connection], T], create: bool = False) -> T:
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

    def check_schema(self) -> str:
        """What :meth:`ensure_schema` checks, without writing anything (a reader's check, fine on a read-only
        file): DatabaseError unless the file is at the head revision. Returns the head revision."""
        head = migrate.head_revision()
        current = self._run(migrate.current_revision)
        if current == head:
            return head
        if current is None:
            raise DatabaseError(f"{self.path} has no traffic-job schema (create it with `traffic-job process` first)")
        if current not in migrate.known_revisions():
            raise self._newer_schema(current)
        raise DatabaseError(
            f"{self.path} has schema revision {current}, this traffic-job needs {head}: back the file up, "
            f"then run `traffic-job db upgrade --db {self.path}`"
        )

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
