"""Analytics: track points (arrays) and camera zones in, events out. Pure functions, no database, no files
except the camera-file loader (SPEC 6).

- :mod:`~app.analytics.zones`: camera files, their validation, rescaling, hash and ``zones`` table rows
- :mod:`~app.analytics.crossings`: line crossings with a jitter guard
- :mod:`~app.analytics.dwell`: zone visits and dwell times
- :mod:`~app.analytics.movements`: turning movements and the origin-destination matrix
- :mod:`~app.analytics.events`: all of them for one video, and their Arrow tables
"""

from app.analytics.crossings import LineCrossings, line_crossings
from app.analytics.dwell import ZoneVisits, zone_visits
from app.analytics.events import VideoEvents, compute_events
from app.analytics.movements import Movements, movements, od_matrix
from app.analytics.points import ANCHORS, anchor_points
from app.analytics.zones import CameraZones, CountLine, Polygon, find_camera_zones, load_zones, parse_zones, zones_hash

__all__ = [
    "ANCHORS",
    "CameraZones",
    "CountLine",
    "LineCrossings",
    "Movements",
    "Polygon",
    "VideoEvents",
    "ZoneVisits",
    "anchor_points",
    "compute_events",
    "find_camera_zones",
    "line_crossings",
    "load_zones",
    "movements",
    "od_matrix",
    "parse_zones",
    "zone_visits",
    "zones_hash",
]
