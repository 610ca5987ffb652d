"""The database a report reads and the period it covers, checked before any query runs."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy.engine import Connection

from app.report.timerange import check_period, parse_time
from app.store import report_queries
from app.store.database import Database, require_database_file

T = TypeVar("T")


def open_database(db: str | Path | Database) -> Database:
    """A :class:`Database` for reading reports from ``db`` (a path or an open one).

    The file is opened read-only (a report needs no write permission and takes no write lock). A missing file is
    an error (a report never creates a database); a file at another schema revision is refused with the
    ``traffic-job db upgrade`` hint of :meth:`Database.check_schema`.
    """
    database = db if isinstance(db, Database) else Database(Path(db), read_only=True)
    require_database_file(database.path, "create it with `traffic-job process` first")
    database.check_schema()
    return database


def report_period(start: str | datetime | None, end: str | datetime | None) -> tuple[datetime | None, datetime | None]:
    """``--from``/``--to`` as naive UTC datetimes (a bare ``--to`` date includes its day); ConfigError if bad."""
    t0, t1 = parse_time(start, "--from"), parse_time(end, "--to", is_end=True)
    check_period(t0, t1, (start, end))
    return t0, t1


def read_report(
    db: str | Path | Database,
    camera: str | None,
    start: datetime | None,
    end: datetime | None,
    query: Callable[[Connection], T],
) -> tuple[T, dict[str, Any]]:
    """``query(connection)`` in one transaction on the report database, with the report's params for its title.

    A ``camera`` the database does not know is a :class:`ConfigError` (a typo would otherwise give an empty
    report that reads as "no traffic").
    """
    database = open_database(db)
    with database.transaction() as connection:
        report_queries.check_camera(connection, camera)
        result = query(connection)
    return result, {"camera": camera, "start": start, "end": end, "db": str(database.path)}


def read_period_report(
    db: str | Path | Database,
    camera: str | None,
    start: str | datetime | None,
    end: str | datetime | None,
    query: Callable[[Connection, str | None, datetime | None, datetime | None], T],
) -> tuple[T, dict[str, Any]]:
    """:func:`read_report` of a report over ``--from``/``--to`` as given (:func:`report_period` checks them before
    the database is opened): ``query(connection, camera, start, end)`` with the period's naive UTC bounds, e.g. a
    function of :mod:`app.store.report_queries`."""
    t0, t1 = report_period(start, end)
    return read_report(db, camera, t0, t1, lambda connection: query(connection, camera, t0, t1))
