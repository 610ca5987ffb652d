"""Turning-movements report: the origin-destination matrix of each camera, per class.

Layout (one row per camera, origin zone and destination zone)::

    camera_id, from_zone, to_zone, car, bus, truck, van, unknown, total

Every pair of an origin polygon and a destination polygon of the camera's zones appears, with zeros where no
vehicle made that movement, so the rows form the full matrix; pairs found in the data but not in the zones (zones
edited since) are added. A movement counts in the period when it started (entered its origin) in [start, end).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy.engine import Connection

from app.report.source import read_period_report
from app.report.table import CLASS_COLUMNS, ReportTable, class_counts
from app.store import report_queries
from app.store.database import Database

MOVEMENTS_COLUMNS: tuple[str, ...] = ("camera_id", "from_zone", "to_zone", *CLASS_COLUMNS, "total")


def movement_table(
    counts: Sequence[Mapping[str, Any]], od_zones: Sequence[Mapping[str, Any]], params: dict[str, Any] | None = None
) -> ReportTable:
    """The O-D table from :func:`report_queries.od_counts` and :func:`report_queries.od_zones` rows (pure)."""
    cells: dict[tuple[str, str, str], dict[str, int]] = defaultdict(dict)
    for row in counts:
        cells[(row["camera_id"], row["from_zone"], row["to_zone"])][row["class"]] = int(row["vehicles"])
    origins: dict[str, list[str]] = defaultdict(list)
    destinations: dict[str, list[str]] = defaultdict(list)
    for zone in od_zones:
        roles = zone["roles"] or ()
        if "origin" in roles:
            origins[zone["camera_id"]].append(zone["zone_id"])
        if "destination" in roles:
            destinations[zone["camera_id"]].append(zone["zone_id"])
    pairs = {(c, o, d) for c in origins for o in origins[c] for d in destinations.get(c, ())} | set(cells)
    rows = tuple(
        (camera, origin, destination, *class_counts(cells.get((camera, origin, destination), {})))
        for camera, origin, destination in sorted(pairs, key=lambda p: tuple(v or "" for v in p))
    )
    return ReportTable("movements", MOVEMENTS_COLUMNS, rows, dict(params or {}))


def _movement_rows(
    connection: Connection, camera: str | None, start: datetime | None, end: datetime | None
) -> tuple[report_queries.Rows, report_queries.Rows]:
    """What the movements report reads, in one transaction: the O-D counts and the origin/destination zones."""
    return report_queries.od_counts(connection, camera, start, end), report_queries.od_zones(connection, camera)


def movements_report(
    db_path: str | Path | Database,
    camera: str | None = None,
    start: str | datetime | None = None,
    end: str | datetime | None = None,
) -> ReportTable:
    """The O-D matrix rows per class (see the module docstring); arguments as for :func:`flows_report`."""
    (counts, zones), params = read_period_report(db_path, camera, start, end, _movement_rows)
    return movement_table(counts, zones, params)
