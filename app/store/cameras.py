"""Cameras and their zones (count lines and polygons), as the zones files define them.

``zones`` rows keep the geometry as WKT (``LINESTRING`` for a count line, ``POLYGON`` for a polygon) in the
camera's frame coordinates, and the lists of the zones file as ``VARCHAR[]`` columns, so users can write
``WHERE list_contains(roles, 'dwell')``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy.dialects.postgresql import insert
from sqlalchemy.engine import Connection

from app.store.schema import calibrations, cameras, zones
from app.store.times import utc_now

_ZONE_FIELDS = ("zone_id", "kind", "geometry_wkt", "directions", "roles", "classes")


def _string_list(value: str | Sequence[str] | None) -> list[str] | None:
    """A ``VARCHAR[]`` value from a list or a comma-separated string (None stays NULL)."""
    if value is None:
        return None
    items = value.split(",") if isinstance(value, str) else value
    return [str(item).strip() for item in items if str(item).strip()]


def ensure_camera(connection: Connection, camera_id: str, width: int | None, height: int | None) -> None:
    """Create a bare cameras row if the camera is new (videos can arrive before its zones file)."""
    statement = insert(cameras).values(camera_id=camera_id, width=width, height=height, updated_at=utc_now())
    connection.execute(statement.on_conflict_do_nothing(index_elements=["camera_id"]))


def upsert_camera(
    connection: Connection,
    camera_id: str,
    width: int,
    height: int,
    zones_hash: str,
    zone_rows: Sequence[Mapping[str, Any]],
    name: str | None = None,
    calibration: Mapping[str, Any] | None = None,
) -> None:
    """Create or update a camera and replace all its zones with ``zone_rows``, and its calibration with
    ``calibration`` (a ``calibrations`` row without camera_id, as ``app.camera_file.rows.calibration_row`` gives
    it; None: the camera has none).

    Each row has ``zone_id``, ``kind`` ('line' or 'polygon'), ``geometry_wkt`` and optionally ``directions``,
    ``roles`` and ``classes`` (lists of strings as ``app.camera_file.rows.zone_rows`` gives them, or
    comma-separated strings); a ``camera_id`` key, if present, must match.
    """
    rows = []
    for row in zone_rows:
        unknown = set(row) - set(_ZONE_FIELDS) - {"camera_id"}
        if unknown:
            raise ValueError(f"zone row of camera {camera_id} has unknown fields {sorted(unknown)}")
        if row.get("camera_id", camera_id) != camera_id:
            raise ValueError(f"zone {row.get('zone_id')} belongs to camera {row['camera_id']}, not {camera_id}")
        values = {field: row.get(field) for field in _ZONE_FIELDS}
        for field in ("directions", "roles", "classes"):
            values[field] = _string_list(values[field])
        rows.append({"camera_id": camera_id, **values})
    statement = insert(cameras).values(
        camera_id=camera_id, name=name, width=width, height=height, zones_hash=zones_hash, updated_at=utc_now()
    )
    changed = {c: statement.excluded[c] for c in ("width", "height", "zones_hash", "updated_at")}
    if name is not None:
        changed["name"] = statement.excluded["name"]
    connection.execute(statement.on_conflict_do_update(index_elements=["camera_id"], set_=changed))
    connection.execute(zones.delete().where(zones.c.camera_id == camera_id))
    if rows:
        connection.execute(zones.insert(), rows)
    connection.execute(calibrations.delete().where(calibrations.c.camera_id == camera_id))
    if calibration is not None:
        connection.execute(calibrations.insert().values(camera_id=camera_id, updated_at=utc_now(), **calibration))
