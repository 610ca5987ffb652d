"""Flows report: vehicles per interval, approach (count line and direction) and class, as a continuous series.

Layout (one row per camera, line, direction and interval, the series of each approach contiguous and in time
order)::

    camera_id, line_id, direction, interval_start, interval_end, car, bus, truck, van, unknown, total, video_min

Every interval of the period appears, with zeros where no vehicle crossed, for both directions of every count line
the camera's zones file defines (plus any other line or direction found in the crossings). The period is the one
asked for (``start``/``end``, widened to whole intervals) or else the one observed: from the first to the last
stored video of the camera (or crossing). ``video_min`` is how many minutes of processed video of the camera the
interval holds, so a zero count over ``video_min == 0`` reads as "no recording", not "no traffic";
``only_recorded`` leaves those intervals out.

A period asked for may reach at most :data:`MAX_DAYS_BEYOND_DATA` days before the first stored video or after the
end of the last (without any video, be at most that long): a typo such as ``--to 9999-12-30`` would otherwise ask
for millions of empty rows.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy.engine import Connection

from app.errors import ConfigError
from app.report.source import read_report, report_period
from app.report.table import CLASS_COLUMNS, ReportTable, class_counts, shown_minutes
from app.report.timerange import ceil_to_interval, floor_to_interval, interval_starts, parse_interval
from app.store import report_queries
from app.store.database import Database
from app.store.report_queries import Rows

FLOWS_COLUMNS: tuple[str, ...] = (
    "camera_id",
    "line_id",
    "direction",
    "interval_start",
    "interval_end",
    *CLASS_COLUMNS,
    "total",
    "video_min",
)

Span = tuple[datetime, datetime]

MAX_DAYS_BEYOND_DATA = 366
"""How far (days) a report period may reach beyond the stored videos, on either side."""


def video_span(video: Mapping[str, Any]) -> Span | None:
    """(start, end) of a :func:`report_queries.camera_videos` row; None without a recording time.

    The end is ``recorded_at + frame_count / fps``, or the end of the video's last track when those are unknown.
    """
    start = video["recorded_at"]
    if start is None:
        return None
    if video["fps"] and video["frame_count"]:
        return start, start + timedelta(seconds=float(video["frame_count"]) / float(video["fps"]))
    return start, max(start, video["last_track_ts"] or start)


def video_spans(videos: Sequence[Mapping[str, Any]]) -> dict[str, list[Span]]:
    """Per camera, the :func:`video_span` of each of its videos."""
    spans: dict[str, list[Span]] = defaultdict(list)
    for video in videos:
        span = video_span(video)
        if span is not None:
            spans[video["camera_id"]].append(span)
    return dict(spans)


MIN_OVERLAP_S = 1.0
"""Seconds two videos of one camera must share before :func:`overlapping_videos` names them: less is the rounding
of a start time read from a file name."""


def overlapping_videos(videos: Sequence[Mapping[str, Any]]) -> list[tuple[Mapping[str, Any], Mapping[str, Any], Span]]:
    """``(earlier, later, (start, end))`` for each two stored videos of one camera whose recordings share the time
    from start to end, :data:`MIN_OVERLAP_S` or more (:func:`video_span` of :func:`report_queries.camera_videos`
    rows). Both are counted, so the flows count the vehicles of that time twice: two recorders under one camera
    id, or a re-export beside its original."""
    by_camera: dict[str, list[tuple[Span, Mapping[str, Any]]]] = defaultdict(list)
    for video in videos:
        span = video_span(video)
        if span is not None:
            by_camera[video["camera_id"]].append((span, video))
    pairs = []
    for spanned in by_camera.values():
        spanned.sort(key=lambda item: (item[0][0], item[1]["video_id"]))
        for i, ((_, end_a), a) in enumerate(spanned):
            for (start_b, end_b), b in spanned[i + 1 :]:
                if start_b >= end_a:
                    break
                shared = (start_b, min(end_a, end_b))
                if (shared[1] - shared[0]).total_seconds() >= MIN_OVERLAP_S:
                    pairs.append((a, b, shared))
    return pairs


def _approaches(lines: Sequence[Mapping[str, Any]], observed: set[tuple[str, str]]) -> list[tuple[str, str]]:
    """Both directions of each defined line in file order of directions, then the other observed ones, sorted."""
    defined: list[tuple[str, str]] = []
    for line in lines:
        for direction in line["directions"] or ():
            if (line["line_id"], direction) not in defined:
                defined.append((line["line_id"], direction))
    extra = sorted(observed - set(defined), key=lambda a: (a[0], a[1] or ""))
    return sorted(defined + extra, key=lambda a: a[0])  # stable: defined directions keep their order per line


def _coverage(spans: Sequence[Span], lo: datetime, hi: datetime, minutes: int) -> dict[datetime, float]:
    """Minutes of video inside each interval of [lo, hi), capped at the interval (overlapping videos)."""
    step = timedelta(minutes=minutes)
    covered: dict[datetime, float] = defaultdict(float)
    for start, end in spans:
        start, end = max(start, lo), min(end, hi)
        if start >= end:
            continue
        for bucket in interval_starts(floor_to_interval(start, minutes), ceil_to_interval(end, minutes), minutes):
            overlap = min(end, bucket + step) - max(start, bucket)
            covered[bucket] = min(float(minutes), covered[bucket] + overlap.total_seconds() / 60.0)
    return covered


def check_period_near_data(
    lo: datetime | None, hi: datetime | None, spans: Sequence[Span], given: tuple[object, object]
) -> None:
    """Refuse (ConfigError) a period reaching more than :data:`MAX_DAYS_BEYOND_DATA` days beyond ``spans`` (the
    stored videos), or one longer than that when there are none; ``given`` are ``--from``/``--to`` as typed."""
    limit = timedelta(days=MAX_DAYS_BEYOND_DATA)
    if not spans:
        if lo is not None and hi is not None and hi - lo > limit:
            raise ConfigError(
                f"--from {given[0]} --to {given[1]}: {(hi - lo).days} days and no stored video; without videos a "
                f"report period may be at most {MAX_DAYS_BEYOND_DATA} days"
            )
        return
    first, last = min(s for s, _ in spans), max(e for _, e in spans)
    if lo is not None and first - lo > limit:
        raise ConfigError(
            f"--from {given[0]}: {(first - lo).days} days before the first stored video ({first:%Y-%m-%d}); a report "
            f"period may reach at most {MAX_DAYS_BEYOND_DATA} days beyond the data (ask for a shorter period)"
        )
    if hi is not None and hi - last > limit:
        raise ConfigError(
            f"--to {given[1]}: {(hi - last).days} days after the last stored video ({last:%Y-%m-%d}); a report period "
            f"may reach at most {MAX_DAYS_BEYOND_DATA} days beyond the data (ask for a shorter period)"
        )


def flow_table(
    counts: Sequence[Mapping[str, Any]],
    lines: Sequence[Mapping[str, Any]],
    spans: Mapping[str, Sequence[Span]],
    minutes: int,
    start: datetime | None = None,
    end: datetime | None = None,
    params: dict[str, Any] | None = None,
    only_recorded: bool = False,
) -> ReportTable:
    """The flows table from query rows (pure: no database).

    counts: :func:`report_queries.flow_counts` rows at ``minutes`` intervals. lines: :func:`report_queries.
    count_lines` rows. spans: :func:`video_spans`. start, end: interval boundaries, or None for the observed
    period of each camera. only_recorded: drop the intervals without any video.
    """
    step = timedelta(minutes=minutes)
    per_interval: dict[str, dict[tuple[str, str, datetime], dict[str, int]]] = defaultdict(lambda: defaultdict(dict))
    for row in counts:
        key = (row["line_id"], row["direction"], row["interval_start"])
        per_interval[row["camera_id"]][key][row["class"]] = int(row["vehicles"])
    lines_of: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for line in lines:
        lines_of[line["camera_id"]].append(line)
    rows: list[tuple[Any, ...]] = []
    for camera in sorted(set(per_interval) | set(lines_of) | set(spans)):
        cells = per_interval.get(camera, {})
        observed_starts = [s for s, _ in spans.get(camera, ())] + [k[2] for k in cells]
        observed_ends = [e for _, e in spans.get(camera, ())] + [k[2] + step for k in cells]
        if (start is None and not observed_starts) or (end is None and not observed_ends):
            continue
        lo = start if start is not None else floor_to_interval(min(observed_starts), minutes)
        hi = end if end is not None else ceil_to_interval(max(observed_ends), minutes)
        if lo >= hi:
            continue
        buckets = interval_starts(lo, hi, minutes)
        covered = _coverage(spans.get(camera, ()), lo, hi, minutes)
        for line_id, direction in _approaches(lines_of.get(camera, ()), {(k[0], k[1]) for k in cells}):
            for bucket in buckets:
                if only_recorded and not covered.get(bucket, 0.0):
                    continue
                per_class = cells.get((line_id, direction, bucket), {})
                rows.append(
                    (
                        camera,
                        line_id,
                        direction,
                        bucket,
                        bucket + step,
                        *class_counts(per_class),
                        shown_minutes(covered.get(bucket, 0.0)),
                    )
                )
    return ReportTable(
        "flows", FLOWS_COLUMNS, tuple(rows), dict(params or {}, interval_min=minutes, only_recorded=only_recorded)
    )


def flows_report(
    db_path: str | Path | Database,
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
    interval_min: int | str = 15,
    only_recorded: bool = False,
) -> ReportTable:
    """Vehicles per interval, approach and class (see the module docstring for the layout).

    camera: one camera id, or None for all. start, end: ISO 8601 strings or datetimes (naive UTC; a bare date
    for ``end`` includes that day), widened to whole intervals; None for the observed period. interval_min:
    minutes (or ``"15min"``, ``"1h"``) dividing a day. only_recorded: leave out intervals without video. Raises
    :class:`app.errors.ConfigError` for a bad value, :class:`app.errors.DatabaseError` for a missing or outdated
    database.
    """
    minutes = parse_interval(interval_min)
    t0, t1 = report_period(start, end)
    lo = floor_to_interval(t0, minutes) if t0 is not None else None
    hi = ceil_to_interval(t1, minutes) if t1 is not None else None

    def query(connection: Connection) -> tuple[Rows, Rows, Rows]:
        return (
            report_queries.flow_counts(connection, minutes, camera, lo, hi),
            report_queries.count_lines(connection, camera),
            report_queries.camera_videos(connection, camera),
        )

    (counts, lines, videos), params = read_report(db_path, camera, lo, hi, query)
    check_period_near_data(lo, hi, [span for spans in video_spans(videos).values() for span in spans], (start, end))
    return flow_table(counts, lines, video_spans(videos), minutes, lo, hi, params, only_recorded)
