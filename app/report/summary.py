"""Summary report: totals per approach and class, the peak hour and its peak-hour factor.

Layout (one row per camera, line and direction, then a row ``line_id = direction = "(all)"`` per camera summing
its approaches: crossings, so a vehicle crossing two lines counts at both, which its note says)::

    camera_id, line_id, direction, car, bus, truck, van, unknown, total,
    peak_hour_start, peak_hour_end, peak_hour_vehicles, peak_15min_vehicles, phf, note

Peak hour: of all 60-minute windows that start on an interval boundary and lie inside the period, the one with
the most vehicles (the earliest on a tie). Peak-hour factor (HCM)::

    PHF = peak-hour volume / (4 x highest 15-minute volume within that hour)

1.0 is perfectly even flow over the hour, 0.25 all of it in one quarter. The 15-minute volumes are sums of
consecutive intervals from the start of the peak hour, so PHF needs an interval that divides 15 minutes (1, 3, 5,
15); with 20 or 30 minutes the peak hour is still found but PHF is empty, and with intervals that do not divide
an hour (or a period shorter than an hour) both are. ``note`` says in words why a peak-hour cell is empty, or
that the peak hour had less than an hour of video (a short clip's count is not an hourly volume).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path
from typing import Any

from app.report.flows import flows_report
from app.report.table import CLASS_COLUMNS, ReportTable
from app.store.database import Database

ALL = "(all)"
SUMMARY_COLUMNS: tuple[str, ...] = (
    "camera_id",
    "line_id",
    "direction",
    *CLASS_COLUMNS,
    "total",
    "peak_hour_start",
    "peak_hour_end",
    "peak_hour_vehicles",
    "peak_15min_vehicles",
    "phf",
    "note",
)


@dataclass(frozen=True)
class PeakHour:
    """The busiest hour of a series of interval totals.

    start_index: index of the window's first interval. vehicles: its volume. peak_15min: the highest 15-minute
    volume inside it (None when the interval does not divide 15 minutes). phf: peak-hour factor (None without
    ``peak_15min`` or when the hour is empty).
    """

    start_index: int
    vehicles: int
    peak_15min: int | None
    phf: float | None


def peak_hour(totals: Sequence[int], interval_min: int) -> PeakHour | None:
    """The peak hour of consecutive interval totals ``totals`` (vehicles per ``interval_min`` interval).

    None when an hour is not a whole number of intervals or the series is shorter than an hour.

    >>> peak_hour([10, 20, 30, 40, 5], 15)
    PeakHour(start_index=0, vehicles=100, peak_15min=40, phf=0.625)
    """
    if 60 % interval_min:
        return None
    width = 60 // interval_min
    if len(totals) < width:
        return None
    window = sum(totals[:width])
    best, best_start = window, 0
    for i in range(1, len(totals) - width + 1):
        window += totals[i + width - 1] - totals[i - 1]
        if window > best:
            best, best_start = window, i
    peak_15min = phf = None
    if 15 % interval_min == 0:
        group = 15 // interval_min
        hour = totals[best_start : best_start + width]
        peak_15min = max(sum(hour[j : j + group]) for j in range(0, width, group))
        phf = _round_half_up(best / (4 * peak_15min)) if peak_15min else None
    return PeakHour(best_start, int(best), peak_15min, phf)


def _round_half_up(value: float) -> float:
    """``value`` to three decimals, a half up, as traffic engineers round by hand (``round`` gives 0.8125 ->
    0.812, half to even). A PHF is a ratio of counts, exact enough in a float for this."""
    return float(Decimal(repr(value)).quantize(Decimal("0.001"), ROUND_HALF_UP))


def peak_note(peak: PeakHour | None, interval_min: int, n_intervals: int, video_min: float) -> str | None:
    """Why the peak-hour cells of a summary row are empty, or that its peak hour had under an hour of video.

    video_min: minutes of video in the peak hour (in the whole period when there is none). None: nothing to say.
    """
    if 60 % interval_min:
        return f"no peak hour: {interval_min}-min intervals do not divide an hour"
    if peak is None:
        return (
            f"no peak hour: the period has {n_intervals * interval_min} min ({video_min:.1f} min of video), "
            "a peak hour needs 60"
        )
    notes = []
    if video_min < 60.0 - 1e-6:
        notes.append(f"the peak hour has only {video_min:.1f} min of video: its volume is not an hourly count")
    if peak.peak_15min is None:
        notes.append(f"no PHF: it needs the busiest 15 min, which {interval_min}-min intervals cannot give")
    elif peak.phf is None:
        notes.append("no PHF: no vehicle in the peak hour")
    return "; ".join(notes) or None


def summary_table(flows: ReportTable) -> ReportTable:
    """The summary of a flows table (pure): see the module docstring."""
    if flows.kind != "flows":
        raise ValueError(f"a summary is made from a flows table, not from a {flows.kind} table")
    minutes = int(flows.params["interval_min"])
    class_index = [flows.columns.index(name) for name in (*CLASS_COLUMNS, "total")]
    series: dict[tuple[str, str, str], dict[datetime, list[int]]] = defaultdict(dict)
    video_min: dict[str, dict[datetime, float]] = defaultdict(dict)
    for record in flows.rows:
        row = dict(zip(flows.columns, record))
        counts = [int(record[i]) for i in class_index]
        video_min[row["camera_id"]][row["interval_start"]] = float(row["video_min"] or 0.0)
        for key in ((row["camera_id"], row["line_id"], row["direction"]), (row["camera_id"], ALL, ALL)):
            cell = series[key].setdefault(row["interval_start"], [0] * len(counts))
            series[key][row["interval_start"]] = [a + b for a, b in zip(cell, counts)]
    rows: list[tuple[Any, ...]] = []
    order = sorted(series, key=lambda k: (k[0], k[1] == ALL, k[1], k[2] or ""))
    for key in order:
        starts = sorted(series[key])
        columns = [sum(values) for values in zip(*(series[key][s] for s in starts))]
        peak = peak_hour([series[key][s][-1] for s in starts], minutes)
        coverage = video_min[key[0]]
        if peak is None:
            peak_values: tuple[Any, ...] = (None, None, None, None, None)
            in_peak = sum(coverage.get(s, 0.0) for s in starts)
        else:
            begin = starts[peak.start_index]
            peak_values = (begin, begin + timedelta(hours=1), peak.vehicles, peak.peak_15min, peak.phf)
            in_peak = sum(coverage.get(s, 0.0) for s in starts[peak.start_index : peak.start_index + 60 // minutes])
        note = peak_note(peak, minutes, len(starts), in_peak)
        if key[1] == ALL and len(lines := {k[1] for k in series if k[0] == key[0] and k[1] != ALL}) > 1:
            summed = f"crossings of {len(lines)} lines: a vehicle that crosses two of them counts at both"
            note = summed if note is None else f"{summed}; {note}"
        rows.append((*key, *columns, *peak_values, note))
    return ReportTable("summary", SUMMARY_COLUMNS, tuple(rows), dict(flows.params))


def summary_report(
    db_path: str | Path | Database,
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
    interval_min: int | str = 15,
) -> ReportTable:
    """Totals per approach and class with the peak hour and PHF, over the flows of :func:`flows_report`."""
    return summary_table(flows_report(db_path, camera, start, end, interval_min))
