"""What the database keeps of a camera file, and the way back: its ``zones`` rows, its ``calibrations`` row and
the hash of its content, as plain dicts and strings for :mod:`app.store.cameras` (which knows no zone types).

Example::

    rows, calibration = zone_rows(zones), calibration_row(zones)     # upsert_camera's arguments
    drawn = zones_from_rows("c010", (1280, 720), stored_rows)         # back, for the pictures of the reports
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import shapely

from app.analytics.calibration import calibration_warnings
from app.analytics.points import ANCHORS
from app.analytics.zones import CameraZones, CountLine, Polygon


def zone_rows(camera_zones: CameraZones) -> list[dict[str, Any]]:
    """Rows for the ``zones`` table, lines first, in file order.

    Keys: camera_id, zone_id, kind ('line' | 'polygon'), geometry_wkt (LINESTRING / POLYGON in the pixels of
    ``frame_size``), directions ([left_to_right, right_to_left] for lines, None for polygons), roles (list
    for polygons, None for lines), classes (list of names, None for every class).
    """
    rows = []
    for line in camera_zones.lines:
        rows.append(
            {
                "camera_id": camera_zones.camera,
                "zone_id": line.id,
                "kind": "line",
                "geometry_wkt": shapely.to_wkt(shapely.LineString(line.points), rounding_precision=3),
                "directions": list(line.directions),
                "roles": None,
                "classes": None if line.classes is None else list(line.classes),
            }
        )
    for polygon in camera_zones.polygons:
        rows.append(
            {
                "camera_id": camera_zones.camera,
                "zone_id": polygon.id,
                "kind": "polygon",
                "geometry_wkt": shapely.to_wkt(polygon.geometry, rounding_precision=3),
                "directions": None,
                "roles": list(polygon.roles),
                "classes": None if polygon.classes is None else list(polygon.classes),
            }
        )
    return rows


def calibration_row(camera_zones: CameraZones) -> dict[str, Any] | None:
    """The ``calibrations`` row of a calibrated camera (None without calibration), in the pixels of its
    ``frame_size``: frame_width, frame_height, anchor_fx, anchor_fy (the anchor as fractions of the box),
    homography (9 floats row by row, pixels -> metres), n_points, rms_error_m, max_error_m, origin_lat,
    origin_lon (None unless the points were WGS84), speed_warnings (what ``zones validate`` warns of its speeds,
    :func:`app.analytics.calibration.calibration_warnings`)."""
    calibration = camera_zones.calibration
    if calibration is None:
        return None
    residuals = calibration.residuals_m()
    fx, fy = ANCHORS[camera_zones.anchor]
    origin = calibration.origin_latlon or (None, None)
    return {
        "frame_width": int(camera_zones.frame_size[0]),
        "frame_height": int(camera_zones.frame_size[1]),
        "anchor_fx": fx,
        "anchor_fy": fy,
        "homography": [float(v) for v in calibration.homography.ravel()],
        "n_points": len(residuals),
        "rms_error_m": float(np.sqrt(np.mean(residuals**2))),
        "max_error_m": float(residuals.max()),
        "origin_lat": origin[0],
        "origin_lon": origin[1],
        "speed_warnings": calibration_warnings(
            calibration, camera_zones.frame_size, [(line.id, line.points) for line in camera_zones.lines]
        ),
    }


def zones_hash(camera_zones: CameraZones) -> str:
    """sha256 hex of the normalised content: what changes events changes the hash, nothing else does.

    Normalised: coordinates as floats, lines and polygons sorted by id, the source path and display name left out.
    """

    def points(pts: tuple[tuple[float, float], ...]) -> list[list[float]]:
        return [[float(x), float(y)] for x, y in pts]

    content: dict[str, Any] = {
        "camera": camera_zones.camera,
        "frame_size": [int(v) for v in camera_zones.frame_size],
        "anchor": camera_zones.anchor,
        "lines": [
            {"id": ln.id, "points": points(ln.points), "directions": list(ln.directions), "classes": ln.classes}
            for ln in sorted(camera_zones.lines, key=lambda z: z.id)
        ],
        "polygons": [
            {"id": p.id, "points": points(p.points), "roles": list(p.roles), "classes": p.classes}
            for p in sorted(camera_zones.polygons, key=lambda z: z.id)
        ],
    }
    calibration = camera_zones.calibration
    if calibration is not None:  # left out when absent, so an uncalibrated camera keeps its earlier hash
        content["calibration"] = {
            "image": points(calibration.image_points),
            "ground": points(calibration.ground_points),
        }
    text = json.dumps(content, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def zones_from_rows(
    camera_id: str, frame_size: tuple[int, int], rows: Sequence[Mapping[str, Any]]
) -> CameraZones | None:
    """The :class:`CameraZones` of ``zones`` rows in the pixels of ``frame_size`` (width, height); None without rows.

    Rows as :func:`app.store.report_queries.camera_zones` returns them. A row whose geometry is not a
    ``LINESTRING`` (line) or ``POLYGON`` (polygon) is skipped: the pictures drawn from them show what they can.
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
