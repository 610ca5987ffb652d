"""Cameras and zones: upsert replaces a camera's zones; list columns are queryable with DuckDB list functions."""

from __future__ import annotations

import pytest
import sqlalchemy as sa
from store_builders import count

from app.store import Database
from app.store.cameras import upsert_camera
from app.store.schema import cameras, zones

LINE = {
    "zone_id": "main_road",
    "kind": "line",
    "geometry_wkt": "LINESTRING (80 620, 1250 560, 1900 600)",
    "directions": ["southbound", "northbound"],
    "classes": ["car", "bus", "truck", "van"],
}
PARK = {  # comma-separated lists, which upsert_camera also accepts (app.camera_file.rows.zone_rows writes lists)
    "camera_id": "c010",
    "zone_id": "car_park",
    "kind": "polygon",
    "geometry_wkt": "POLYGON ((1200 700, 1900 700, 1900 1080, 1200 1080, 1200 700))",
    "directions": None,
    "roles": "dwell,origin,destination",
    "classes": None,
}


def test_upsert_camera_creates_then_replaces_zones(db: Database) -> None:
    db.run(upsert_camera, "c010", 1920, 1080, "hash1", [LINE, PARK], name="Main St")
    assert count(db, "SELECT count(*) FROM zones WHERE list_contains(roles, 'dwell')") == 1
    assert count(db, "SELECT count(*) FROM zones WHERE directions[1] = 'southbound'") == 1
    db.run(upsert_camera, "c010", 1280, 720, "hash2", [PARK])
    with db.transaction() as c:
        camera = c.execute(sa.select(cameras)).mappings().one()
        rows = c.execute(sa.select(zones)).mappings().all()
    assert (camera["name"], camera["width"], camera["height"], camera["zones_hash"]) == ("Main St", 1280, 720, "hash2")
    assert [(r["zone_id"], r["roles"], r["directions"]) for r in rows] == [
        ("car_park", ["dwell", "origin", "destination"], None)
    ]


def test_zone_rows_are_checked(db: Database) -> None:
    with pytest.raises(ValueError, match="unknown fields"):
        db.run(upsert_camera, "c010", 1920, 1080, "h", [{**LINE, "colour": "red"}])
    with pytest.raises(ValueError, match="belongs to camera c011"):
        db.run(upsert_camera, "c010", 1920, 1080, "h", [{**LINE, "camera_id": "c011"}])
    with pytest.raises(sa.exc.IntegrityError):
        db.run(upsert_camera, "c010", 1920, 1080, "h", [LINE, LINE])
    assert count(db, "SELECT count(*) FROM cameras") == 0
