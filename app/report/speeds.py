"""Speeds report: spot speeds at the count lines, per direction and class, from calibrated cameras.

Layout (one row per camera, line, direction and class, then a row ``class = "(all)"`` per camera, line and
direction over every class)::

    camera_id, line_id, direction, class, vehicles, mean_speed_kmh, p15_speed_kmh, p50_speed_kmh,
    p85_speed_kmh, max_speed_kmh

Speeds are km/h with one decimal; percentiles are interpolated between the ordered speeds (DuckDB's
``quantile_cont``, numpy's ``linear`` method), so the class rows equal the database's ``speed_stats`` view and
the ``(all)`` rows are computed the same way from the crossings. The 85th percentile is the usual basis for
setting and checking speed limits. Only crossings with a speed count (a camera without a ``calibration:`` block
has none), in the period when they happened. Crossings whose measured speed exceeded ``[analytics]
max_speed_kmh`` have none either; the table's ``params["dropped_speeds"]`` says how many of them the period holds
(``traffic-job report speeds`` prints it). ``params["speed_warnings"]`` holds, for each camera of the table, what
``zones validate`` warns of its speeds (count lines outside the calibrated area or near the horizon), as stored
with its calibration; the command line and the HTML report print them beside the numbers.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy.engine import Connection

from app.report.source import read_period_report
from app.report.table import ReportTable, class_order
from app.store import report_queries
from app.store.database import Database

ALL_CLASSES = "(all)"
_STATS = report_queries.SPEED_COLUMNS[5:]


def speed_statistics(speeds: Sequence[float]) -> tuple[float, float, float, float, float]:
    """(mean, p15, p50, p85, max) km/h of a non-empty list of speeds, percentiles interpolated."""
    values = np.asarray(speeds, np.float64)
    p15, p50, p85 = np.percentile(values, [15, 50, 85])
    return float(values.mean()), float(p15), float(p50), float(p85), float(values.max())


def speed_table(
    stats: Sequence[Mapping[str, Any]], speeds: Sequence[Mapping[str, Any]], params: dict[str, Any] | None = None
) -> ReportTable:
    """The speeds table (pure) from :func:`report_queries.speed_stats` rows and :func:`report_queries.
    crossing_speeds` rows (the latter for the ``(all)`` rows)."""
    per_approach: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for row in speeds:
        per_approach[(row["camera_id"], row["line_id"], row["direction"])].append(float(row["speed_kmh"]))
    records: list[tuple[Any, ...]] = []
    for r in stats:
        values = tuple(None if r[name] is None else round(float(r[name]), 1) for name in _STATS)
        records.append((r["camera_id"], r["line_id"], r["direction"], r["class"], int(r["vehicles"]), *values))
    for (camera, line, direction), approach_speeds in per_approach.items():
        stats_all = tuple(round(v, 1) for v in speed_statistics(approach_speeds))
        records.append((camera, line, direction, ALL_CLASSES, len(approach_speeds), *stats_all))
    records.sort(key=lambda r: (r[0], r[1], r[2] or "", r[3] == ALL_CLASSES, class_order(r[3]), r[3] or ""))
    return ReportTable("speeds", report_queries.SPEED_COLUMNS, tuple(records), dict(params or {}))


def _speed_rows(
    connection: Connection, camera: str | None, start: datetime | None, end: datetime | None
) -> tuple[report_queries.Rows, report_queries.Rows, int, dict[str, list[str] | None]]:
    """What the speeds report reads, in one transaction: the class rows, every crossing's speed (for the
    ``(all)`` rows), how many speeds were dropped, and the cameras' calibration warnings."""
    return (
        report_queries.speed_stats(connection, camera, start, end),
        report_queries.crossing_speeds(connection, camera, start, end),
        report_queries.dropped_speeds(connection, camera, start, end),
        report_queries.speed_warnings(connection, camera),
    )


def speeds_report(
    db_path: str | Path | Database,
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
) -> ReportTable:
    """Speed statistics per approach and class (see the module docstring); arguments as for :func:`flows_report`."""
    (stats, speeds, dropped, warnings), params = read_period_report(db_path, camera, start, end, _speed_rows)
    shown = {row["camera_id"] for row in stats}
    warned = {cam: lines for cam, lines in warnings.items() if cam in shown and lines != []}
    return speed_table(stats, speeds, {**params, "dropped_speeds": dropped, "speed_warnings": warned})


def speed_warning_lines(params: Mapping[str, Any]) -> list[str]:
    """The calibration warnings of a speeds table's cameras (``params["speed_warnings"]``), a sentence each."""
    out = []
    for cam, warnings in params.get("speed_warnings", {}).items():
        if warnings is None:
            out.append(
                f"camera {cam}: its calibration was stored before speed warnings were (revision 0015): "
                "`traffic-job zones validate` on its camera file says whether its lines measure well; the next "
                "process or analyze of the camera stores them"
            )
        out.extend(f"camera {cam}: {warning}" for warning in warnings or ())
    return out
