"""Report periods: ``--from``/``--to`` values and ``--interval`` parsed once, and whole intervals on the clock.

Intervals are aligned to midnight (00:00, 00:15, 00:30, ... for 15 minutes), as DuckDB's ``time_bucket`` aligns
them, so the interval must divide a day into whole intervals. A report period is widened to whole intervals: its
start is rounded down to an interval boundary and its end up, so every row of a report covers a full interval.

Times are naive UTC like the store's timestamps; an aware value is converted to UTC. A date without a time means
the start of that day for ``--from`` and the end of that day for ``--to`` (``--from 2024-05-06 --to 2024-05-06``
is that whole day).
"""

from __future__ import annotations

import re
from datetime import date, datetime, timedelta

from app.errors import ConfigError
from app.store.times import naive_utc

MINUTES_PER_DAY = 24 * 60
LATEST = datetime(9999, 12, 31)
"""The latest time a report period may name: a later one leaves no room to round up to whole intervals."""
_INTERVAL = re.compile(r"^\s*(\d+)\s*(m|min|mins|minute|minutes|h|hour|hours|d|day|days)?\s*$", re.IGNORECASE)


def parse_interval(value: int | str, option: str = "--interval") -> int:
    """Minutes of an interval given as ``15``, ``"15"``, ``"15min"``, ``"1h"`` or ``"1d"``; it must divide a day.

    >>> parse_interval("1h")
    60
    """
    if isinstance(value, bool):
        raise ConfigError(f"{option}: {value!r} is not an interval")
    if isinstance(value, int):
        minutes = value
    else:
        match = _INTERVAL.match(str(value))
        if match is None:
            raise ConfigError(
                f"{option}: {value!r} is not an interval (write minutes, e.g. 15min, hours, e.g. 1h, or 1d)"
            )
        unit = (match.group(2) or "m").lower()[0]
        minutes = int(match.group(1)) * {"m": 1, "h": 60, "d": MINUTES_PER_DAY}[unit]
    if minutes <= 0 or MINUTES_PER_DAY % minutes:
        raise ConfigError(
            f"{option}: {value!r} must be a positive number of minutes that divides a day (5, 10, 15, 30, 60, ...)"
        )
    return minutes


def parse_time(value: str | datetime | date | None, option: str, is_end: bool = False) -> datetime | None:
    """``value`` as a naive UTC datetime (None stays None); an ISO 8601 string, a datetime or a date.

    A bare date is the day's start, or for an end (``is_end``) the next day's start. Raises :class:`ConfigError`
    naming ``option`` for anything else, and for a time after :data:`LATEST`.
    """
    if value is None:
        return None
    if isinstance(value, datetime):
        return naive_utc(value)
    if isinstance(value, date):
        day = datetime(value.year, value.month, value.day)
        if not is_end:
            return day
        if day >= LATEST:
            raise ConfigError(
                f"{option}: {value} is out of range (a report period cannot reach past {LATEST:%Y-%m-%d %H:%M})"
            )
        return day + timedelta(days=1)
    text = str(value).strip()
    try:
        if re.fullmatch(r"\d{4}-\d{2}-\d{2}", text):
            return parse_time(date.fromisoformat(text), option, is_end)
        moment = naive_utc(datetime.fromisoformat(text.replace("Z", "+00:00")))
    except (ValueError, OverflowError):
        raise ConfigError(
            f"{option}: {value!r} is not a date or time (ISO 8601, e.g. 2024-05-06 or 2024-05-06T07:30)"
        ) from None
    if moment > LATEST:
        raise ConfigError(
            f"{option}: {value!r} is out of range (a report period cannot reach past {LATEST:%Y-%m-%d %H:%M})"
        )
    return moment


def check_period(start: datetime | None, end: datetime | None, given: tuple[object, object] | None = None) -> None:
    """Refuse an empty or reversed period; ``given`` are the ``--from``/``--to`` values as typed, for the message."""
    if start is not None and end is not None and not start < end:
        typed_from, typed_to = given or (start, end)
        whole_day = re.fullmatch(r"\d{4}-\d{2}-\d{2}", str(typed_to).strip())
        until = f"the end of that day, {end.isoformat(' ')}" if whole_day else end.isoformat(" ")
        raise ConfigError(
            f"--from {typed_from} ({start.isoformat(' ')}) is not before --to {typed_to} ({until}): the period is empty"
        )


def floor_to_interval(moment: datetime, minutes: int) -> datetime:
    """The interval boundary at or before ``moment``."""
    midnight = moment.replace(hour=0, minute=0, second=0, microsecond=0)
    step = timedelta(minutes=minutes)
    return midnight + ((moment - midnight) // step) * step


def ceil_to_interval(moment: datetime, minutes: int) -> datetime:
    """The interval boundary at or after ``moment``."""
    floor = floor_to_interval(moment, minutes)
    return floor if floor == moment else floor + timedelta(minutes=minutes)


def interval_starts(lo: datetime, hi: datetime, minutes: int) -> list[datetime]:
    """Starts of the intervals covering [lo, hi), both on boundaries: lo, lo + interval, ... < hi."""
    step = timedelta(minutes=minutes)
    count = max(0, -(-(hi - lo) // step))
    return [lo + i * step for i in range(count)]
