"""Manual counts from CSV, as engineers have them, into the ``manual_counts`` table (counts at count lines) or the
``manual_movement_counts`` table (turning-movement counts) (``traffic-job audit import``).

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

Turning movements (origin zone -> destination zone, polygons of the camera file with the roles ``origin`` and
``destination``) take the place of line and direction::

    movement    FROM->TO, e.g. north->south (also turning_movement, turn)   } one of the three
    from, to    the origin and the destination zone, in two columns         }
    north->south,north->east,...  (wide) a count column per movement, with a class column or none (all classes)

``from`` and ``to`` are the zones when the file names its start and end otherwise (``start``, ``end``,
``minutes``...), else they are the interval; ``from_zone``/``origin`` and ``to_zone``/``destination`` are always
zones. :attr:`OdZones.names` holds a count board's names of movements (``NBL``, ``SB-T``), which say an approach
and a turn but not the camera file's zones, as ``{name: "FROM->TO"}``; such a name is then accepted as a movement
cell or a column. A file counts lines or movements, not both, and a movement has no direction.

Any other column is refused (so that no count is left behind unread) unless the caller names it to ignore; a
column without a header name must be empty. In a file of line counts ``direction`` may be left out: every row is
then ``all``. The delimiter may be a comma,
a semicolon or a tab (read from the header). A row whose cells are all empty is skipped. Row numbers in messages
are the spreadsheet's: the header is row 1.

Example::

    rows = read_manual_counts(Path("counts.csv"), "c010", {"main_road": ["southbound", "northbound"]})
    zones = OdZones.of({"north": ["origin"], "south": ["destination"]}, {"SBT": "north->south"})
    turns = read_manual_counts(Path("tmc.csv"), "c010", {}, od_zones=zones)
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, time, timedelta, timezone, tzinfo
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from app import CLASS_NAMES, EXTRA_CLASS_NAMES
from app.errors import ConfigError, InputFormatError
from app.store import report_queries
from app.store.audits import (
    ALL,
    ManualCount,
    MovementCount,
    overlapping_manual_counts,
    replace_manual_counts,
    replace_movement_counts,
)
from app.store.database import Database, require_database_file
from app.store.times import naive_utc, utc_now

COUNT_CLASSES: tuple[str, ...] = (*CLASS_NAMES, *EXTRA_CLASS_NAMES)
"""Classes a manual count can name besides ``all``."""

HEADER_NAMES: dict[str, tuple[str, ...]] = {
    "camera": ("camera", "camera_id"),
    "date": ("date", "day"),
    "start": ("start", "interval_start", "start_time", "from", "time"),
    "end": ("end", "interval_end", "end_time", "to"),
    "minutes": ("minutes", "interval_min", "length_min", "duration_min"),
    "line": ("line", "line_id"),
    "direction": ("direction", "dir"),
    "class": ("class", "vehicle_class", "type"),
    "count": ("count", "vehicles", "volume"),
    "movement": ("movement", "turning_movement", "turn"),
    "from_zone": ("from_zone", "origin", "from"),
    "to_zone": ("to_zone", "destination", "to"),
}
"""Accepted header names of each column; the first is the canonical one. ``from`` and ``to`` name the start and
the end unless another column does (then they are the origin and destination zones). Spaces in a header name
read as underscores (``Start Time`` is ``start_time``). A ``camera`` column must name the camera imported."""

MOVEMENT_FIELDS: tuple[str, ...] = ("movement", "from_zone", "to_zone")
"""Columns that make a file one of movement counts."""

MOVEMENT_ARROW = "->"
"""Between the origin and the destination zone of a movement: ``north->south``."""

MINUTES_PER_DAY = 24 * 60

MAX_COUNT = 10_000_000
"""The most vehicles one row may count: more than any road carries in a day (the column is a 32-bit integer)."""

TOTAL_NAMES: tuple[str, ...] = ("all", "total")
"""A class column (wide) or class value (long) that counts every class."""


@dataclass(frozen=True)
class OdZones:
    """A camera's turning-movement zones, to check a file of movement counts against: the ids of its polygons
    with the origin and with the destination role, and a count board's movement names (``{"NBL": "south->west"}``,
    matched in any case)."""

    origins: tuple[str, ...] = ()
    destinations: tuple[str, ...] = ()
    names: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def of(cls, roles: Mapping[str, Sequence[str]], names: Mapping[str, str] | None = None) -> OdZones:
        """From ``{zone_id: roles}`` (polygons without either role are left out)."""
        return cls(
            tuple(z for z, r in roles.items() if "origin" in r),
            tuple(z for z, r in roles.items() if "destination" in r),
            {name.strip().lower(): movement for name, movement in (names or {}).items()},
        )


@dataclass(frozen=True)
class _Columns:
    """Where each column of a file is: header index by field, the wide per-class count columns, and the wide
    per-movement count columns (by origin and destination zone)."""

    index: dict[str, int]
    wide: dict[str, int]
    movements: dict[tuple[str, str], int] = field(default_factory=dict)

    @property
    def of_movements(self) -> bool:
        """Whether the file counts turning movements (else count lines)."""
        return bool(self.movements) or any(f in self.index for f in MOVEMENT_FIELDS)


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


def _field(name: str, names: Sequence[str]) -> str | None:
    """The field a header name stands for: ``from`` and ``to`` are the zones of a movement when another column
    names the start, or the end, of the interval."""
    name, names = _underscored(name), [_underscored(n) for n in names]
    if name == "from" and any(n != name and n in HEADER_NAMES["start"] for n in names):
        return "from_zone"
    if name == "to" and any(n != name and n in (*HEADER_NAMES["end"], *HEADER_NAMES["minutes"]) for n in names):
        return "to_zone"
    return next((f for f, aliases in HEADER_NAMES.items() if name in aliases), None)


def _underscored(name: str) -> str:
    """A header name with its runs of spaces as one underscore: ``start time`` -> ``start_time``."""
    return re.sub(r"\s+", "_", name.strip())


def _movement(path: Path, row: int, column: str, text: str, zones: OdZones) -> tuple[str, str]:
    """The (origin, destination) zones of a movement written ``FROM->TO`` or named in ``zones.names``."""
    written = zones.names.get(text.strip().lower(), text)
    origin, arrow, destination = written.partition(MOVEMENT_ARROW)
    if not arrow or not origin.strip() or not destination.strip():
        names = f", or one of {', '.join(zones.names)} (--movement)" if zones.names else ""
        raise _fail(
            path,
            row,
            column,
            f"{text!r} is not a movement (FROM{MOVEMENT_ARROW}TO: origin and destination "
            f"zone ids of the camera file{names})",
        )
    return (
        _choice(path, row, column, origin.strip(), zones.origins, "origin zone"),
        _choice(path, row, column, destination.strip(), zones.destinations, "destination zone"),
    )


def _place(path: Path, header: list[str], target: dict[Any, int], key: object, i: int) -> None:
    """Record that column ``i`` holds ``key``; a key two columns hold is an error."""
    if key in target:
        raise _fail(path, 1, header[i].strip(), f"appears twice in the header (as {header[target[key]].strip()!r})")
    target[key] = i


def _header(path: Path, header: list[str], has_line: bool, zones: OdZones, ignore: frozenset[str]) -> _Columns:
    names = [cell.strip().lower() for cell in header]
    index: dict[str, int] = {}
    wide: dict[str, int] = {}
    movements: dict[tuple[str, str], int] = {}
    for i, name in enumerate(names):
        field_name = _field(name, names)
        if not name or name in ignore:
            continue  # a column without a name must be empty (read_manual_counts checks its cells)
        if field_name is not None:
            _place(path, header, index, field_name, i)
        elif name in TOTAL_NAMES or name in COUNT_CLASSES:
            _place(path, header, wide, ALL if name in TOTAL_NAMES else name, i)
        elif MOVEMENT_ARROW in name or name in zones.names:
            movement = _movement(path, 1, header[i].strip(), header[i].strip(), zones)
            if movement in movements:
                raise _fail(
                    path,
                    1,
                    header[i].strip(),
                    f"counts the movement {MOVEMENT_ARROW.join(movement)}, as column "
                    f"{header[movements[movement]].strip()!r} does (check the --movement names)",
                )
            movements[movement] = i
        else:
            raise _fail(path, 1, header[i].strip(), _unknown_column(header[i].strip(), zones))
    columns = _Columns(index, wide, movements)
    if columns.of_movements:
        _check_movement_header(path, header, has_line, columns)
        return columns
    missing = [f for f in ("start",) if f not in index]
    if "end" not in index and "minutes" not in index:
        missing.append("end (or minutes)")
    if "line" not in index and not has_line:
        missing.append("line (or give --line)")
    missing += _missing_counts(index, wide)
    _refuse_missing(path, header, missing)
    _check_interval(path, header, index)
    if "line" in index and has_line:
        raise _fail(path, 1, header[index["line"]].strip(), "the file has a line column, so --line cannot be given")
    _check_classes(path, header, columns)
    return columns


def _unknown_column(name: str, zones: OdZones) -> str:
    """Why a header name is refused: no count of the file may be left behind unread."""
    movement = (
        f"; if it is a count board's movement name, give --movement {name}=FROM{MOVEMENT_ARROW}TO"
        if zones.origins or zones.names
        else ""
    )
    return (
        f"not a column audit import reads (fields: {', '.join(f for f in HEADER_NAMES if f not in MOVEMENT_FIELDS)},"
        f" movement, from, to; count columns: {', '.join(COUNT_CLASSES)}, total, or FROM{MOVEMENT_ARROW}TO"
        f"{movement}). Rename it, or give --ignore-column {name!r} to import the file without it"
    )


def _missing_counts(index: Mapping[str, int], wide: Mapping[str, int]) -> list[str]:
    if wide or ("class" in index and "count" in index):
        return []
    return [
        f"{f} (or a count column per class: {', '.join(COUNT_CLASSES)}, total)"
        for f in ("class", "count")
        if f not in index
    ]


def _refuse_missing(path: Path, header: list[str], missing: list[str]) -> None:
    if missing:
        raise _fail(
            path,
            1,
            missing[0],
            f"missing from the header {','.join(h.strip() for h in header)!r} (see `traffic-job audit import --help`)",
        )


def _check_interval(path: Path, header: list[str], index: Mapping[str, int]) -> None:
    if "end" in index and "minutes" in index:
        raise _fail(path, 1, header[index["minutes"]].strip(), "the header has both end and minutes: keep one")


def _check_classes(path: Path, header: list[str], columns: _Columns) -> None:
    index, wide = columns.index, columns.wide
    if wide and ("class" in index or "count" in index):
        name = "class" if "class" in index else "count"
        raise _fail(
            path,
            1,
            header[index[name]].strip(),
            f"the header has per-class count columns ({', '.join(wide)}) and a {name} column: use one layout",
        )


def _check_movement_header(path: Path, header: list[str], has_line: bool, columns: _Columns) -> None:
    """The header checks of a file of movement counts (``_Columns.of_movements``)."""
    index = columns.index
    first = (
        header[min(columns.movements.values())].strip()
        if columns.movements
        else next(header[index[f]].strip() for f in MOVEMENT_FIELDS if f in index)
    )
    for name, why in (
        ("line", "a file counts lines or movements, not both"),
        ("direction", "a movement has no direction: leave the column out"),
    ):
        if name in index:
            raise _fail(path, 1, header[index[name]].strip(), f"{why} (the file counts movements: column {first})")
    missing = [f for f in ("start",) if f not in index]
    if "end" not in index and "minutes" not in index:
        missing.append("end (or minutes)")
    if not columns.movements and "movement" not in index:
        missing += [f for f in ("from_zone", "to_zone") if f not in index]
    if not columns.movements:
        missing += _missing_counts(index, columns.wide)
    _refuse_missing(path, header, missing)
    _check_interval(path, header, index)
    _check_classes(path, header, columns)
    if has_line:
        raise _fail(path, 1, first, "the file counts movements, so --line cannot be given")
    if "movement" in index and ("from_zone" in index or "to_zone" in index):
        name = "from_zone" if "from_zone" in index else "to_zone"
        raise _fail(
            path,
            1,
            header[index[name]].strip(),
            "the header has a movement column and from/to zone columns: use one layout",
        )
    if columns.movements:
        others = [f for f in (*MOVEMENT_FIELDS, "count") if f in index]
        if others:
            raise _fail(
                path,
                1,
                header[index[others[0]]].strip(),
                f"the header has a count column per movement and a {others[0]} column: use one layout",
            )
        if columns.wide:
            raise _fail(
                path,
                1,
                header[min(columns.wide.values())].strip(),
                "the header has count columns per movement and per class: use one of them (a class column "
                "with a count column per movement, or movement, class and count columns)",
            )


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


def parse_movement_names(items: Sequence[str], option: str = "--movement") -> dict[str, str]:
    """A count board's movement names from ``NAME=FROM->TO`` items (``NBL=south->west``): ``{name: "FROM->TO"}``;
    :class:`ConfigError` naming ``option`` for an item of another form or a name given twice."""
    names: dict[str, str] = {}
    for item in items:
        name, equals, movement = (part.strip() for part in item.partition("="))
        origin, arrow, destination = movement.partition(MOVEMENT_ARROW)
        if not (equals and name and arrow and origin.strip() and destination.strip()):
            raise ConfigError(f"{option}: {item!r} is not NAME=FROM{MOVEMENT_ARROW}TO (e.g. NBL=south->west)")
        if name.lower() in (n.lower() for n in names):
            raise ConfigError(f"{option}: {name!r} is given twice")
        names[name] = movement
    return names


def _time(path: Path, row: int, column: str, text: str, zone: tzinfo, day: date | None = None) -> datetime:
    """A cell's time as naive UTC: an ISO 8601 date and time, or with ``day`` (a date column) also a time of day
    (``24:00`` being the midnight after ``day``)."""
    try:
        if day is not None and re.fullmatch(r"\d{1,2}:\d{2}(:\d{2}(\.\d+)?)?", text):
            moment = _on_day(day, text)
        else:
            dated = re.fullmatch(r"(\d{4}-\d{2}-\d{2})[T ](24:00(:00)?)", text)  # ISO 8601's end of a day
            moment = (
                _on_day(date.fromisoformat(dated[1]), dated[2])
                if dated
                else datetime.fromisoformat(text.replace("Z", "+00:00"))
            )
            midnight_after = day is not None and moment.time() == time(0) and moment.date() == day + timedelta(days=1)
            if day is not None and moment.date() != day and not midnight_after:
                raise _fail(path, row, column, f"{text!r} is on another day than the row's date, {day}")
        if moment.tzinfo is None:
            problem = _clock_change(moment, zone)
            if problem:
                raise _fail(path, row, column, f"{text!r} {problem}")
            moment = moment.replace(tzinfo=zone)
        return naive_utc(moment)
    except (ValueError, OverflowError):
        example = "07:00 or 2024-05-06T07:00" if day is not None else "2024-05-06T07:00"
        raise _fail(
            path, row, column, f"{text!r} is not an ISO 8601 {'time or ' if day else ''}date and time (e.g. {example})"
        ) from None


def _on_day(day: date, text: str) -> datetime:
    """A time of day (``07:00``, ``7:00:30``; ``24:00`` the midnight after) on ``day``; ValueError otherwise."""
    hours, _, rest = text.partition(":")
    midnight = int(hours) == 24 and time.fromisoformat(f"00:{rest}") == time(0)
    of_day = time(0) if midnight else time.fromisoformat(f"{int(hours):02d}:{rest}")
    return datetime.combine(day, of_day) + timedelta(days=int(midnight))


def _clock_change(local: datetime, zone: tzinfo) -> str:
    """Why the naive local time ``local`` names no single moment in ``zone``: skipped when the clocks went
    forward, or met twice when they went back; "" when it names one."""
    first, second = local.replace(tzinfo=zone, fold=0), local.replace(tzinfo=zone, fold=1)
    if first.utcoffset() == second.utcoffset():
        return ""
    if first.astimezone(UTC).astimezone(zone).replace(tzinfo=None) != local:
        return (
            f"does not exist in {zone} (the clocks went forward over it that day): give the time with its UTC "
            "offset, or a time zone without summer time (--timezone +01:00)"
        )
    offsets = " or ".join(moment.isoformat(timespec="minutes") for moment in (first, second))  # 02:30+02:00
    return f"happens twice in {zone} (the clocks went back that day): give it with its UTC offset, {offsets}"


def _day(path: Path, row: int, column: str, text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise _fail(path, row, column, f"{text!r} is not an ISO 8601 date (e.g. 2024-05-06)") from None


def _count(path: Path, row: int, column: str, text: str) -> int:
    if not text:
        raise _fail(path, row, column, "empty (write 0 for none)")
    text = re.sub(r"^(\d+)\.0$", r"\1", text)  # 13.0: a whole number as a float ("1,000" or "2.000" stay refused)
    if not (text.isascii() and text.isdigit()):
        raise _fail(path, row, column, f"{text!r} is not a count (a whole number >= 0; write 0 for none)")
    if int(text) > MAX_COUNT:
        raise _fail(path, row, column, f"{text} is more vehicles than a count may hold (at most {MAX_COUNT:,})")
    return int(text)


def _minutes(path: Path, row: int, column: str, text: str) -> float:
    try:
        # 15,5 is a decimal comma; 1,440 would be a thousands separator, and is refused rather than guessed
        minutes = float(text.replace(",", ".") if re.fullmatch(r"\d+,\d{1,2}", text) else text)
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


def csv_delimiter(first_line: str) -> str:
    """The delimiter of a CSV file from its header line: the most frequent of comma, semicolon and tab."""
    return max((",", ";", "\t"), key=first_line.count)


def read_manual_counts(
    path: Path,
    camera: str,
    lines: Mapping[str, Sequence[str]],
    line: str | None = None,
    zone: tzinfo = UTC,
    od_zones: OdZones | None = None,
    ignore: Sequence[str] = (),
) -> list[ManualCount | MovementCount]:
    """The manual counts of a CSV file (layouts in the module docstring), checked against the camera's lines or
    turning-movement zones: :class:`ManualCount` rows for a file of line counts, :class:`MovementCount` rows for
    one of movement counts.

    lines: the camera's count lines, ``{line_id: [direction names]}`` (from its camera file). line: the line of
    every row, for a file without a line column. zone: the time zone of times without an offset (stored as
    UTC). od_zones: the camera's origin and destination polygons (none: a file of movements names no known zone).
    ignore: header names of columns to leave unread (any other column the layouts do not name is refused, so
    that no count is left behind unread).

    Raises :class:`InputFormatError` naming the first bad row and column: a bad time, count, line, direction,
    movement, zone or class, an end not after its start or more than a day after it, a column it cannot place, a
    missing column, another camera's row, or a row repeating an earlier row's window, line (or movement),
    direction and class; :class:`ConfigError` for a camera without the count lines or the zones the file needs.
    """
    path = Path(path)
    zones = od_zones or OdZones()
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputFormatError(f"{path}: not a UTF-8 text file (save the sheet as CSV UTF-8)") from None
    reader = csv.reader(io.StringIO(text), delimiter=csv_delimiter(text.partition("\n")[0]))
    header = next(reader, None)
    if header is None or not any(cell.strip() for cell in header):
        raise InputFormatError(f"{path}: empty file (expected a header row, e.g. start,end,line,direction,class,count)")
    _check_camera(camera, lines, zones, header, line)
    ignored = frozenset(name.strip().lower() for name in ignore)
    columns = _header(path, header, line is not None, zones, ignored)
    names = [cell.strip() for cell in header]
    unnamed = [i for i, name in enumerate(names) if not name]
    if line is not None and line not in lines:
        raise ConfigError(
            f"--line: camera {camera!r} has no count line {line!r} (its lines: {', '.join(lines) or 'none'})"
        )
    counts: list[ManualCount | MovementCount] = []
    seen: dict[tuple, int] = {}
    for cells in reader:
        row = reader.line_num
        if not any(cell.strip() for cell in cells):
            continue
        past = [i for i in range(len(names), len(cells)) if cells[i].strip()]
        if past:
            raise _fail(
                path,
                row,
                str(past[0] + 1),
                f"{cells[past[0]].strip()!r} lies past the header's {len(names)} columns (quote a count written "
                'with a thousands separator, "1,041", or drop the separator)',
            )
        values = [cells[i].strip() if i < len(cells) else "" for i in range(len(names))]
        filled = [i for i in unnamed if values[i]]
        if filled:
            raise _fail(path, row, str(filled[0] + 1), f"{values[filled[0]]!r} lies in a column without a header name")
        cell = _Row(path, row, names, values, columns).cell
        if "camera" in columns.index and cell("camera")[1] != camera:
            raise _fail(path, row, cell("camera")[0], f"{cell('camera')[1]!r} is not the camera imported, {camera!r}")
        day = _day(path, row, *cell("date")) if "date" in columns.index else None
        start = _time(path, row, *cell("start"), zone, day)
        if "end" in columns.index:
            end_column, end_text = cell("end")
            end = _time(path, row, end_column, end_text, zone, day)
            if day is not None and end <= start and re.fullmatch(r"0?0:00(:00)?", end_text):
                end = _time(path, row, end_column, "24:00", zone, day)  # a count board's 23:45-00:00: midnight after
            if end <= start:
                raise _fail(
                    path, row, cell("end")[0], f"{end.isoformat(' ')} is not after start {start.isoformat(' ')}"
                )
            if end - start > timedelta(minutes=MINUTES_PER_DAY):
                raise _fail(path, row, cell("end")[0], f"{end.isoformat(' ')} is more than a day after its start")
        else:
            end = start + timedelta(minutes=_minutes(path, row, *cell("minutes")))
        for where, cls, n, column in _row_counts(path, row, names, values, columns, cell, lines, line, zones):
            key = (where, cls, start, end)
            if key in seen:
                raise _fail(
                    path,
                    row,
                    column,
                    f"repeats row {seen[key]} (same window, "
                    f"{'movement' if columns.of_movements else 'line, direction'} and class)",
                )
            seen[key] = row
            kind = MovementCount if columns.of_movements else ManualCount
            counts.append(kind(camera, *where, cls, start, end, n))
    if not counts:
        raise InputFormatError(f"{path}: no rows under the header")
    return counts


def _check_camera(
    camera: str, lines: Mapping[str, Sequence[str]], zones: OdZones, header: list[str], line: str | None
) -> None:
    """A :class:`ConfigError` when the camera lacks what the file counts: count lines, or origin and destination
    zones."""
    names = [cell.strip().lower() for cell in header]
    of_movements = any(_field(n, names) in MOVEMENT_FIELDS or MOVEMENT_ARROW in n or n in zones.names for n in names)
    has_line_column = any(_field(n, names) == "line" for n in names)  # both: the header check names the column
    if of_movements and line is None and not has_line_column and not (zones.origins and zones.destinations):
        raise ConfigError(
            f"--camera: camera {camera!r} has no origin and destination zones (polygons with the roles origin and "
            "destination in its camera file) for the file's movement counts"
        )
    if not of_movements and not lines:
        raise ConfigError(
            f"--camera: camera {camera!r} has no count lines (process it with its camera file, or run "
            "`traffic-job analyze`)"
        )


def _row_counts(
    path: Path,
    row: int,
    names: list[str],
    values: list[str],
    columns: _Columns,
    cell: Callable[[str], tuple[str, str]],
    lines: Mapping[str, Sequence[str]],
    line: str | None,
    zones: OdZones,
) -> list[tuple[tuple[str, str], str, int, str]]:
    """The counts of one row: ``(where, class, count, column)``, ``where`` the (line, direction) or the (origin,
    destination) counted, ``column`` the header name to blame for a repeat."""
    if columns.movements:
        cls = ALL
        if "class" in columns.index:
            cls = _class(path, row, *cell("class"))
        return [(w, cls, _count(path, row, names[i], values[i]), names[i]) for w, i in columns.movements.items()]
    if columns.of_movements:
        if "movement" in columns.index:
            where = _movement(path, row, *cell("movement"), zones)
        else:
            where = (
                _choice(path, row, *cell("from_zone"), zones.origins, "origin zone"),
                _choice(path, row, *cell("to_zone"), zones.destinations, "destination zone"),
            )
    else:
        line_id = line if line is not None else _choice(path, row, *cell("line"), list(lines), "line")
        direction = ALL
        if "direction" in columns.index:
            direction = _choice(path, row, *cell("direction"), [*lines[line_id], ALL], f"direction of {line_id}")
        where = (line_id, direction)
    if columns.wide:
        return [(where, cls, _count(path, row, names[i], values[i]), names[i]) for cls, i in columns.wide.items()]
    class_column = names[columns.index["class"]]
    return [(where, _class(path, row, *cell("class")), _count(path, row, *cell("count")), class_column)]


def _class(path: Path, row: int, column: str, text: str) -> str:
    cls = _choice(path, row, column, text, [*COUNT_CLASSES, *TOTAL_NAMES], "class")
    return ALL if cls in TOTAL_NAMES else cls


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_manual_counts` stored: rows, their windows' span, the source name recorded, and whether
    they are turning-movement counts (``manual_movement_counts``) rather than line counts (``manual_counts``)."""

    rows: int
    first_start: datetime | None
    last_end: datetime | None
    source: str
    movements: bool = False
    replaced: int = 0
    """Stored counts of the same camera, place, class and window that the file's rows replaced."""
    changed: int = 0
    """Of those, how many the file gave another count."""
    overlapping: int = 0
    """Stored counts of the same camera, place and class whose window overlaps one of the file's without being it
    (an hourly count beside quarter-hours): kept, and added up with the file's in the accuracy totals."""


def import_manual_counts(
    db_path: Path,
    csv_path: Path,
    camera: str,
    line: str | None = None,
    zone: tzinfo = UTC,
    movement_names: Mapping[str, str] | None = None,
    ignore: Sequence[str] = (),
) -> ImportResult:
    """Read ``csv_path`` (:func:`read_manual_counts`) and store its rows for ``camera`` in one transaction: line
    counts in ``manual_counts``, movement counts in ``manual_movement_counts``.

    A row with the same camera, line (or movement), direction, class and window as a stored one replaces it. A
    camera the ``cameras`` table does not know, or without the count lines (or origin and destination zones) in
    the ``zones`` table that the file counts, is a :class:`ConfigError`; a bad file stores nothing.
    movement_names: a count board's movement names, ``{"NBL": "south->west"}`` (see :class:`OdZones`). ignore:
    columns left unread (:func:`read_manual_counts`).
    """
    db = Database(Path(db_path))
    require_database_file(db.path, "process the camera's videos first")
    db.ensure_schema()
    with db.transaction() as connection:
        known = report_queries.camera_ids(connection)
        if camera not in known:
            raise ConfigError(f"--camera: unknown camera {camera!r} (the database has {', '.join(known) or 'none'})")
        lines = {r["line_id"]: list(r["directions"] or ()) for r in report_queries.count_lines(connection, camera)}
        roles = {r["zone_id"]: list(r["roles"] or ()) for r in report_queries.od_zones(connection, camera)}
        zones = OdZones.of(roles, movement_names)
        counts = read_manual_counts(Path(csv_path), camera, lines, line, zone, zones, ignore)
        source = Path(csv_path).name
        line_counts = [c for c in counts if isinstance(c, ManualCount)]
        movement_counts = [c for c in counts if isinstance(c, MovementCount)]
        overlapping = overlapping_manual_counts(connection, line_counts) + overlapping_manual_counts(
            connection, movement_counts
        )
        stored = (
            replace_manual_counts(connection, line_counts, source, utc_now()),
            replace_movement_counts(connection, movement_counts, source, utc_now()),
        )
    return ImportResult(
        len(counts),
        min((c.start_ts for c in counts), default=None),
        max((c.end_ts for c in counts), default=None),
        source,
        bool(movement_counts),
        sum(s.replaced for s in stored),
        sum(s.changed for s in stored),
        overlapping,
    )
