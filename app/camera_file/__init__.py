"""Camera files ``zones/<camera_id>.yaml``: the one place that reads, validates, hashes, finds and writes them and
turns them into the database's rows; everyone else gets a ready :class:`~app.analytics.zones.CameraZones` (SPEC 6).

::

    camera: c010
    frame_size: [1920, 1080]          # the coordinates below refer to this size
    anchor: bottom_center             # the point of a box that crosses lines and enters zones
    lines:
      - id: main_road
        points: [[80, 620], [1250, 560], [1900, 600]]
        directions: [southbound, northbound]
        classes: [car, bus, truck, van]     # optional filter
    polygons:
      - id: car_park
        points: [[1200, 700], [1900, 700], [1900, 1080], [1200, 1080]]
        roles: [dwell, origin, destination]
    calibration:                        # optional: image points and where they lie on the road
      points:
        - {image: [412, 630], ground: [0.0, 0.0]}   # metres in a local plane, or latlon: [lat, lon] (WGS84)
        - ...                                        # at least 4, see app.analytics.calibration

``directions`` name the two ways across a line as :mod:`app.analytics.zones` defines its sides. Every mistake is
a :class:`~app.errors.ConfigError` of one line naming the file and the field, e.g.
``zones/c010.yaml: lines[0].points: point [2000, 10] is outside the frame 1920x1080``.

- :mod:`~app.camera_file.strict_yaml`: the YAML reader for files people write by hand (no aliases, no repeated keys)
- :mod:`~app.camera_file.parse`: reading and validating one file (``load_zones``, ``parse_zones``)
- :mod:`~app.camera_file.folder`: the file of a camera in the zones folder, the editor's file names, atomic writes
- :mod:`~app.camera_file.rows`: the ``zones`` and ``calibrations`` rows, the content hash, and rows back to zones
- :mod:`~app.camera_file.round_trip`: the page's edit of a file, comments and untouched nodes kept (ruamel.yaml,
  loaded only by the page)

It imports the geometry types of ``analytics`` and nothing of ``store``: ``store`` takes its rows as plain dicts.
"""

from app.camera_file.folder import camera_path, find_camera_zones, write_atomically
from app.camera_file.parse import load_zones, parse_camera_bytes, parse_zones, read_camera_bytes
from app.camera_file.rows import calibration_row, zone_rows, zones_from_rows, zones_hash

__all__ = [
    "calibration_row",
    "camera_path",
    "find_camera_zones",
    "load_zones",
    "parse_camera_bytes",
    "parse_zones",
    "read_camera_bytes",
    "write_atomically",
    "zone_rows",
    "zones_from_rows",
    "zones_hash",
]
