"""Analytics: track points (arrays) and camera zones in, events out. Pure functions, no database, no files: the
camera files are read by :mod:`app.camera_file`, which hands over a :class:`CameraZones` (SPEC 6).

- :mod:`~app.analytics.zones`: the zones' geometry (count lines, polygons) and its rescaling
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
from app.analytics.zones import CameraZones, CountLine, Polygon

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
    "line_crossings",
    "movements",
    "od_matrix",
    "zone_visits",
]
