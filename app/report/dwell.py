"""Dwell report: how long vehicles stay in each dwell zone, per class.

Layout (one row per camera, zone and class)::

    camera_id, zone_id, class, visits, truncated_visits, mean_dwell_s, p50_dwell_s, p85_dwell_s, max_dwell_s

Statistics (seconds, two decimals; percentiles interpolated) cover the completed visits (``visits``) entered in
[start, end). A visit still going on when its video ended only gives a lower bound of its dwell: it is counted in
``truncated_visits`` and left out of the statistics (the ``dwell_stats`` view of the database).
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from app.report.source import read_period_report
from app.report.table import ReportTable, class_order
from app.store import report_queries
from app.store.database import Database

_STATS = ("mean_dwell_s", "p50_dwell_s", "p85_dwell_s", "max_dwell_s")


def dwell_table(stats: list[dict[str, Any]], params: dict[str, Any] | None = None) -> ReportTable:
    """The dwell table from :func:`report_queries.dwell_stats` rows (pure): classes in the report's order."""
    ordered = sorted(stats, key=lambda r: (r["camera_id"], r["zone_id"], class_order(r["class"]), r["class"] or ""))
    rows = tuple(
        tuple(
            (round(float(r[name]), 2) if r[name] is not None else None) if name in _STATS else r[name]
            for name in report_queries.DWELL_COLUMNS
        )
        for r in ordered
    )
    return ReportTable("dwell", report_queries.DWELL_COLUMNS, rows, dict(params or {}))


def dwell_report(
    db_path: str | Path | Database,
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
) -> ReportTable:
    """Dwell statistics per zone and class (see the module docstring); arguments as for :func:`flows_report`."""
    stats, params = read_period_report(db_path, camera, start, end, report_queries.dwell_stats)
    return dwell_table(stats, params)
