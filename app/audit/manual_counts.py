"""Manual counts from CSV, as engineers have them, into the ``manual_counts`` table (``traffic-job audit import``).

A file has a header row, then one row per interval (and line, direction, class). Columns, by header name
(case-insensitive; the alternatives in :data:`HEADER_NAMES` are accepted too)::

    start       interval start, ISO 8601 (2024-05-06T07:00 or 2024-05-06 07:00:00; no offset: UTC, or the
                time zone given)
    date        optional: the day (2024-05-06), when start and end hold only the time of day (07:00; end 24:00
                is midnight after)
    end         interval end, ISO 8601, after start           } one of the two
    minutes     interval length in minutes, > 0, a day at most }
    line        count line id of the camera file (or --line for a file without this column)
    direction   a direction name of that line, or ``all``
    class       car, bus, truck, van, motorcycle, bicycle, or ``all``   } long: one row per class
    count       vehicles counted, a whole number >= 0                  }
    car,bus,... a count column per class (``total`` or ``all`` for all classes)  wide: one column per class

``direction`` may be left out: every row is then ``all``. The delimiter may be a comma, a semicolon or a tab (read
from the header). A row whose cells are all empty is skipped. Row numbers in messages are the spreadsheet's: the
header is row 1.

Example::

    rows = read_manual_counts(Path("counts.csv"), "c010", {"main_road": ["southbound", "northbound"]})
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, date, datetime, time, timedelta, timezone, tzinfo
from pathlib import Path
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from app import CLASS_NAMES, EXTRA_CLASS_NAMES
from app.errors import ConfigError, DatabaseError, InputFormatError
from app.store import report_queries
from app.store.audits import ALL, ManualCount, replace_manual_counts
from app.store.database import Database
from app.store.times import naive_utc, utc_now

COUNT_CLASSES: tuple[str, ...] = (*CLASS_NAMES, *EXTRA_CLASS_NAMES)
"""Classes a manual count can name besides ``all``."""

HEADER_NAMES: dict[str, tuple[str, ...]] = {
    "date": ("date", "day"),
    "start": ("start", "interval_start", "start_time", "from", "time"),
    "end": ("end", "interval_end", "end_time", "to"),
    "minutes": ("minutes", "interval_min", "length_min", "duration_min"),
    "line": ("line", "line_id"),
    "direction": ("direction", "dir"),
    "class": ("class", "vehicle_class", "type"),
    "count": ("count", "vehicles", "volume"),
}
"""Accepted header names of each column; the first is the canonical one."""

MINUTES_PER_DAY = 24 * 60

TOTAL_NAMES: tuple[str, ...] = ("all", "total")
"""A class column (wide) or class value (long) that counts every class."""


@dataclass(frozen=True)
class _Columns:
    """Where each column of a file is: header index by field, and the wide per-class count columns."""

    index: dict[str, int]
    wide: dict[str, int]


@dataclass(frozen=True)
class _Row:
    """One data row of a file: its spreadsheet row number and its stripped cells, one per header name."""

    path: Path
    number: int
    names: list[str]
    values: list[str]
    columns: _Columns

    def cell(self, field: str) -> tuple[str, str]:
        """(header name, value) of a field of this row; an empty value is an error."""
        i = self.columns.index[field]
        if not self.values[i]:
            raise _fail(self.path, self.number, self.names[i], "empty")
        return self.names[i], self.values[i]


def _fail(path: Path, row: int, column: str, message: str) -> InputFormatError:
    return InputFormatError(f"{path} row {row}, column {column}: {message}")


def _header(path: Path, header: list[str], has_line: bool) -> _Columns:
    names = [cell.strip().lower() for cell in header]
    index: dict[str, int] = {}
    wide: dict[str, int] = {}
    for i, name in enumerate(names):
        field = next((f for f, aliases in HEADER_NAMES.items() if name in aliases), None)
        if field is not None:
            target, key = index, field
        elif name in TOTAL_NAMES or name in COUNT_CLASSES:
            target, key = wide, ALL if name in TOTAL_NAMES else name
        else:
            continue
        if key in target:
            raise _fail(path, 1, header[i].strip(), f"appears twice in the header (as {header[target[key]].strip()!r})")
        target[key] = i
    missing = [f for f in ("start",) if f not in index]
    if "end" not in index and "minutes" not in index:
        missing.append("end (or minutes)")
    if "line" not in index and not has_line:
        missing.append("line (or give --line)")
    if not wide and ("class" not in index or "count" not in index):
        missing += [
            f"{f} (or a count column per class: {', '.join(COUNT_CLASSES)}, total)"
            for f in ("class", "count")
            if f not in index
        ]
    if missing:
        raise _fail(
            path,
            1,
            missing[0],
            f"missing from the header {','.join(h.strip() for h in header)!r} (see `traffic-job audit import --help`)",
        )
    if "end" in index and "minutes" in index:
        raise _fail(path, 1, header[index["minutes"]].strip(), "the header has both end and minutes: keep one")
    if "line" in index and has_line:
        raise _fail(path, 1, header[index["line"]].strip(), "the file has a line column, so --line cannot be given")
    if wide and ("class" in index or "count" in index):
        field = "class" if "class" in index else "count"
        raise _fail(
            path,
            1,
            header[index[field]].strip(),
            f"the header has per-class count columns ({', '.join(wide)}) and a {field} column: use one layout",
        )
    return _Columns(index, wide)


def parse_timezone(text: str, option: str = "--timezone") -> tzinfo:
    """A time zone given as an IANA name (``Europe/Rome``) or a UTC offset (``+02:00``, ``-0500``, ``UTC``);
    :class:`ConfigError` naming ``option`` for anything else."""
    offset = re.fullmatch(r"([+-])(\d{2}):?(\d{2})", text.strip())
    if offset:
        sign = 1 if offset.group(1) == "+" else -1
        hours, minutes = int(offset.group(2)), int(offset.group(3))
        if hours < 24 and minutes < 60:
            return timezone(sign * timedelta(hours=hours, minutes=minutes))
    try:
        return ZoneInfo(text.strip())
    except (ZoneInfoNotFoundError, ValueError):
        raise ConfigError(
            f"{option}: {text!r} is not a time zone (a name like Europe/Rome, or an offset like +02:00)"
        ) from None


def _time(path: Path, row: int, column: str, text: str, zone: tzinfo, day: date | None = None) -> datetime:
    """A cell's time as naive UTC: an ISO 8601 date and time, or with ``day`` (a date column) also a time of day
    (``24:00`` being the midnight after ``day``)."""
    try:
        if day is not None and re.fullmatch(r"\d{1,2}:\d{2}(:\d{2}(\.\d+)?)?", text):
            hours, _, rest = text.partition(":")
            midnight = int(hours) == 24 and time.fromisoformat(f"00:{rest}") == time(0)
            of_day = time(0) if midnight else time.fromisoformat(f"{int(hours):02d}:{rest}")
            moment = datetime.combine(day, of_day) + timedelta(days=int(midnight))
        else:
            moment = datetime.fromisoformat(text.replace("Z", "+00:00"))
        return naive_utc(moment if moment.tzinfo is not None else moment.replace(tzinfo=zone))
    except (ValueError, OverflowError):
        example = "07:00 or 2024-05-06T07:00" if day is not None else "2024-05-06T07:00"
        raise _fail(
            path, row, column, f"{text!r} is not an ISO 8601 {'time or ' if day else ''}date and time (e.g. {example})"
        ) from None


def _day(path: Path, row: int, column: str, text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise _fail(path, row, column, f"{text!r} is not an ISO 8601 date (e.g. 2024-05-06)") from None


def _count(path: Path, row: int, column: str, text: str) -> int:
    if not text.isdigit():
        raise _fail(path, row, column, f"{text!r} is not a count (a whole number >= 0; write 0 for none)")
    return int(text)


def _minutes(path: Path, row: int, column: str, text: str) -> float:
    try:
        minutes = float(text)
    except ValueError:
        minutes = math.nan
    if not 0 < minutes <= MINUTES_PER_DAY:
        raise _fail(path, row, column, f"{text!r} is not a number of minutes > 0 and at most {MINUTES_PER_DAY}")
    return minutes


def _choice(path: Path, row: int, column: str, text: str, allowed: Sequence[str], what: str) -> str:
    for value in allowed:
        if text.lower() == value.lower():
            return value
    raise _fail(path, row, column, f"unknown {what} {text!r} (expected {', '.join(allowed)})")


def _delimiter(first_line: str) -> str:
    """The delimiter of a CSV file from its header line: the most frequent of comma, semicolon and tab."""
    return max((",", ";", "\t"), key=first_line.count)


def read_manual_counts(
    path: Path,
    camera: str,
    lines: Mapping[str, Sequence[str]],
    line: str | None = None,
    zone: tzinfo = UTC,
) -> list[ManualCount]:
    """The manual counts of a CSV file (layouts in the module docstring), checked against the camera's lines.

    lines: the camera's count lines, ``{line_id: [direction names]}`` (from its camera file). line: the line of
    every row, for a file without a line column. zone: the time zone of times without an offset (stored as
    UTC). Raises :class:`InputFormatError` naming the first bad row and
    column: a bad time, count, line, direction or class, an end not after its start, a missing column, or a row
    repeating an earlier row's window, line, direction and class.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputFormatError(f"{path}: not a UTF-8 text file (save the sheet as CSV UTF-8)") from None
    reader = csv.reader(io.StringIO(text), delimiter=_delimiter(text.partition("\n")[0]))
    header = next(reader, None)
    if header is None or not any(cell.strip() for cell in header):
        raise InputFormatError(f"{path}: empty file (expected a header row, e.g. {','.join(HEADER_NAMES)})")
    columns = _header(path, header, line is not None)
    names = [cell.strip() for cell in header]
    if line is not None and line not in lines:
        raise ConfigError(
            f"--line: camera {camera!r} has no count line {line!r} (its lines: {', '.join(lines) or 'none'})"
        )
    counts: list[ManualCount] = []
    seen: dict[tuple, int] = {}
    for cells in reader:
        row = reader.line_num
        if not any(cell.strip() for cell in cells):
            continue
        values = [cells[i].strip() if i < len(cells) else "" for i in range(len(names))]
        cell = _Row(path, row, names, values, columns).cell
        day = _day(path, row, *cell("date")) if "date" in columns.index else None
        start = _time(path, row, *cell("start"), zone, day)
        if "end" in columns.index:
            end = _time(path, row, *cell("end"), zone, day)
            if end <= start:
                raise _fail(
                    path, row, cell("end")[0], f"{end.isoformat(' ')} is not after start {start.isoformat(' ')}"
                )
        else:
            end = start + timedelta(minutes=_minutes(path, row, *cell("minutes")))
        line_id = line if line is not None else _choice(path, row, *cell("line"), list(lines), "line")
        direction = ALL
        if "direction" in columns.index:
            direction = _choice(path, row, *cell("direction"), [*lines[line_id], ALL], f"direction of {line_id}")
        if columns.wide:
            found = [(cls, _count(path, row, names[i], values[i])) for cls, i in columns.wide.items()]
        else:
            cls = _choice(path, row, *cell("class"), [*COUNT_CLASSES, *TOTAL_NAMES], "class")
            found = [(ALL if cls in TOTAL_NAMES else cls, _count(path, row, *cell("count")))]
        for cls, n in found:
            key = (line_id, direction, cls, start, end)
            if key in seen:
                column = names[columns.wide[cls]] if columns.wide else names[columns.index["class"]]
                raise _fail(path, row, column, f"repeats row {seen[key]} (same window, line, direction and class)")
            seen[key] = row
            counts.append(ManualCount(camera, line_id, direction, cls, start, end, n))
    if not counts:
        raise InputFormatError(f"{path}: no rows under the header")
    return counts


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_manual_counts` stored: rows, their windows' span, and the source name recorded."""

    rows: int
    first_start: datetime | None
    last_end: datetime | None
    source: str


def import_manual_counts(
    db_path: Path, csv_path: Path, camera: str, line: str | None = None, zone: tzinfo = UTC
) -> ImportResult:
    """Read ``csv_path`` (:func:`read_manual_counts`) and store its rows for ``camera`` in one transaction.

    A row with the same camera, line, direction, class and window as a stored one replaces it. A camera the
    ``cameras`` table does not know, or without count lines in the ``zones`` table, is a :class:`ConfigError`; a
    bad file stores nothing.
    """
    db = Database(Path(db_path))
    if not db.path.is_file():
        raise DatabaseError(f"{db.path}: no such database (process the camera's videos first)")
    db.ensure_schema()
    with db.transaction() as connection:
        known = report_queries.camera_ids(connection)
        if camera not in known:
            raise ConfigError(f"--camera: unknown camera {camera!r} (the database has {', '.join(known) or 'none'})")
        lines = {r["line_id"]: list(r["directions"] or ()) for r in report_queries.count_lines(connection, camera)}
        if not lines:
            raise ConfigError(
                f"--camera: camera {camera!r} has no count lines in {db.path} (process it with its "
                "camera file, or run `traffic-job analyze`)"
            )
        counts = read_manual_counts(Path(csv_path), camera, lines, line, zone)
        replace_manual_counts(connection, counts, Path(csv_path).name, utc_now())
    return ImportResult(
        len(counts),
        min((c.start_ts for c in counts), default=None),
        max((c.end_ts for c in counts), default=None),
        Path(csv_path).name,
    )
