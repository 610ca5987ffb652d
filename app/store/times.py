"""The store's time convention: every ``TIMESTAMP`` column holds naive UTC, as ``app.video.start_time`` gives it."""

from __future__ import annotations

from datetime import UTC, datetime


def naive_utc(moment: datetime) -> datetime:
    """``moment`` as the store keeps times: an aware time is converted to UTC, a naive one is UTC already."""
    if moment.tzinfo is None:
        return moment
    return moment.astimezone(UTC).replace(tzinfo=None)


def utc_now() -> datetime:
    """The current time in naive UTC (for started_at, processed_at, updated_at)."""
    return datetime.now(UTC).replace(tzinfo=None)
