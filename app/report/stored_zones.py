"""A camera's zones as the database keeps them (``zones`` rows, WKT), back as :class:`CameraZones` for drawing."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import shapely

from app.analytics.zones import CameraZones, CountLine, Polygon


def zones_from_rows(
    camera_id: str, frame_size: tuple[int, int], rows: Sequence[Mapping[str, Any]]
) -> CameraZones | None:
    """The :class:`CameraZones` of ``zones`` rows in the pixels of ``frame_size`` (width, height); None without rows.

    Rows as :func:`app.store.report_queries.camera_zones` returns them. A row whose geometry is not a
    ``LINESTRING`` (line) or ``POLYGON`` (polygon) is skipped: these pictures show what they can.
    """
    lines: list[CountLine] = []
    polygons: list[Polygon] = []
    for row in rows:
        geometry = shapely.from_wkt(row["geometry_wkt"], on_invalid="ignore")
        classes = tuple(row["classes"]) if row.get("classes") else None
        if row["kind"] == "line" and isinstance(geometry, shapely.LineString):
            directions = tuple(row.get("directions") or ("left_to_right", "right_to_left"))[:2]
            points = tuple((float(x), float(y)) for x, y in geometry.coords)
            lines.append(CountLine(row["zone_id"], points, (directions[0], directions[-1]), classes))
        elif row["kind"] == "polygon" and isinstance(geometry, shapely.Polygon):
            points = tuple((float(x), float(y)) for x, y in geometry.exterior.coords)[:-1]
            polygons.append(Polygon(row["zone_id"], points, tuple(row.get("roles") or ()), classes))
    if not lines and not polygons:
        return None
    return CameraZones(
        camera_id,
        (int(frame_size[0]), int(frame_size[1])),
        lines=tuple(lines),
        polygons=tuple(polygons),
        source="database",
    )
