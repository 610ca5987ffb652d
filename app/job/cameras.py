"""A camera's row and zones in the store, from its camera file (the rows themselves come from
:mod:`app.camera_file.rows`)."""

from __future__ import annotations

from app.analytics.zones import CameraZones
from app.camera_file import calibration_row, zone_rows, zones_hash
from app.store import cameras
from app.store.database import Database


def store_camera(db: Database, camera_id: str, width: int | None, height: int | None, zones: CameraZones) -> None:
    """Create or update ``camera_id`` with its frame size, and replace its zones and calibration with those of
    ``zones``."""
    db.run(
        cameras.upsert_camera,
        camera_id,
        width,
        height,
        zones_hash(zones),
        zone_rows(zones),
        name=zones.name,
        calibration=calibration_row(zones),
    )
