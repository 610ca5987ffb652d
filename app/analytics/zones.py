"""Camera files ``zones/<camera_id>.yaml``: count lines and polygons, validated on load (SPEC 6).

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

Direction convention: walk along a line from its first point to its last; "left" is the left-hand side as seen on
the image (whose y axis points down). ``directions[0]`` names a crossing from the left side to the right side,
``directions[1]`` the way back. For a line drawn left to right across the screen the upper side is its left, so
``directions[0]`` means moving down the image.

Every mistake is a :class:`~app.errors.ConfigError` of one line naming the file and the field, e.g.
``zones/c010.yaml: lines[0].points: point [2000, 10] is outside the frame 1920x1080``.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import shapely

from app import CLASS_NAMES
from app.analytics.calibration import (
    MAX_GROUND_M,
    Calibration,
    CalibrationError,
    check_points,
    latlon_centre,
    latlon_to_local,
)
from app.analytics.points import ANCHORS
from app.common.strict_yaml import MAX_BYTES, StrictYamlError, load_strict_yaml
from app.config import camera_id_problem
from app.errors import ConfigError

ROLES: tuple[str, ...] = ("dwell", "origin", "destination")

_TOP_KEYS = {
    "camera": True,
    "frame_size": True,
    "anchor": False,
    "name": False,
    "lines": False,
    "polygons": False,
    "calibration": False,
}
_CALIBRATION_KEYS = {"points": True, "origin": False}
_CALIBRATION_POINT_KEYS = {"image": True, "ground": False, "latlon": False}
_LINE_KEYS = {"id": True, "points": True, "directions": True, "classes": False}
_POLYGON_KEYS = {"id": True, "points": True, "roles": True, "classes": False}
"""Allowed keys of each mapping -> whether it is required."""


def _class_ids(classes: tuple[str, ...] | None) -> tuple[int, ...] | None:
    return None if classes is None else tuple(CLASS_NAMES.index(c) for c in classes)


@dataclass(frozen=True)
class CountLine:
    """A count line: a polyline with a name for each crossing direction.

    points: ((x, y), ...) at least two pixel vertices, no two consecutive ones equal, not crossing itself.
    directions: (left_to_right, right_to_left) names, see the module docstring for which side is left.
    classes: class names it counts, None for every class (unknown included).
    """

    id: str
    points: tuple[tuple[float, float], ...]
    directions: tuple[str, str]
    classes: tuple[str, ...] | None = None

    @property
    def coords(self) -> np.ndarray:
        """(V, 2) float64 vertices in pixels."""
        return np.asarray(self.points, np.float64).reshape(-1, 2)

    @property
    def class_ids(self) -> tuple[int, ...] | None:
        return _class_ids(self.classes)


@dataclass(frozen=True)
class Polygon:
    """A polygon zone: a dwell zone and/or an origin or destination of turning movements.

    points: ((x, y), ...) at least three pixel vertices, not closed (the last is not the first again), valid
    (not self-intersecting). roles: a subset of ``ROLES`` in that order. classes: as for :class:`CountLine`.
    """

    id: str
    points: tuple[tuple[float, float], ...]
    roles: tuple[str, ...]
    classes: tuple[str, ...] | None = None

    @cached_property
    def geometry(self) -> shapely.Polygon:
        """The shapely polygon, prepared for fast ``contains_xy``."""
        polygon = shapely.Polygon(self.points)
        shapely.prepare(polygon)
        return polygon

    @property
    def class_ids(self) -> tuple[int, ...] | None:
        return _class_ids(self.classes)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Which points lie inside the polygon or on its edge. xy: (M, 2) pixels -> (M,) bool.

        The edge counts as inside so that a zone drawn up to the frame border catches boxes clipped to that border.
        """
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        return shapely.intersects_xy(self.geometry, xy[:, 0], xy[:, 1])


@dataclass(frozen=True)
class CameraZones:
    """A camera's lines and polygons in the pixels of ``frame_size`` (width, height)."""

    camera: str
    frame_size: tuple[int, int]
    anchor: str = "bottom_center"
    lines: tuple[CountLine, ...] = ()
    polygons: tuple[Polygon, ...] = ()
    name: str | None = None
    source: str = field(default="<memory>", compare=False)
    """The file it came from, for messages."""
    calibration: Calibration | None = None
    """Image -> ground mapping in the pixels of ``frame_size``; None when the camera is not calibrated."""

    def rescaled(self, width: int, height: int) -> CameraZones:
        """The same zones in the pixels of a ``width`` x ``height`` video (self when the size already matches)."""
        if (width, height) == tuple(self.frame_size):
            return self
        if width <= 0 or height <= 0:
            raise ValueError(f"cannot rescale zones to a {width}x{height} frame")
        sx, sy = width / self.frame_size[0], height / self.frame_size[1]

        def scale(points: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
            return tuple((x * sx, y * sy) for x, y in points)

        return replace(
            self,
            frame_size=(width, height),
            lines=tuple(replace(line, points=scale(line.points)) for line in self.lines),
            polygons=tuple(replace(p, points=scale(p.points)) for p in self.polygons),
            calibration=None if self.calibration is None else self.calibration.rescaled(sx, sy),
        )

    def polygons_with_role(self, role: str) -> tuple[Polygon, ...]:
        return tuple(p for p in self.polygons if role in p.roles)

    def to_rows(self) -> list[dict[str, Any]]:
        """Rows for the ``zones`` table, lines first, in file order.

        Keys: camera_id, zone_id, kind ('line' | 'polygon'), geometry_wkt (LINESTRING / POLYGON in the pixels of
        ``frame_size``), directions ([left_to_right, right_to_left] for lines, None for polygons), roles (list
        for polygons, None for lines), classes (list of names, None for every class).
        """
        rows = []
        for line in self.lines:
            rows.append(
                {
                    "camera_id": self.camera,
                    "zone_id": line.id,
                    "kind": "line",
                    "geometry_wkt": shapely.to_wkt(shapely.LineString(line.points), rounding_precision=3),
                    "directions": list(line.directions),
                    "roles": None,
                    "classes": None if line.classes is None else list(line.classes),
                }
            )
        for polygon in self.polygons:
            rows.append(
                {
                    "camera_id": self.camera,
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
    origin_lon (None unless the points were WGS84)."""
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
    }


def zones_hash(camera_zones: CameraZones) -> str:
    """sha256 hex of the normalised content: what changes events changes the hash, nothing else does.

    Normalised: coordinates as floats, lines and polygons sorted by id, the source path and display name left out.
    """

    def points(pts: tuple[tuple[float, float], ...]) -> list[list[float]]:
        return [[float(x), float(y)] for x, y in pts]

    content = {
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


def load_zones(path: str | Path) -> CameraZones:
    """Read and validate one camera file. Raises :class:`ConfigError` naming the file and the field."""
    source = str(path)
    try:
        with open(path, "rb") as file:
            content = file.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read: {exc.strerror or exc}") from exc
    return parse_camera_bytes(content, source)


def parse_camera_bytes(content: bytes, source: str = "<memory>") -> CameraZones:
    """Validate the bytes of a camera file as ``traffic-job zones validate`` does: the strict YAML reader (UTF-8,
    at most :data:`MAX_BYTES`, no aliases or repeated keys), then :func:`parse_zones`. ConfigError naming ``source``."""
    try:
        data = load_strict_yaml(content)
    except StrictYamlError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return parse_zones(data, source)


def find_camera_zones(zones_dir: str | Path, camera_id: str) -> CameraZones | None:
    """The zones of ``zones_dir/<camera_id>.yaml``, None when the camera has no file.

    The file's ``camera`` must be ``camera_id``: a copied file left with another camera's id is an error, and so
    is an id that is no file name (``../other``).
    """
    problem = camera_id_problem(camera_id)
    if problem:
        raise ConfigError(f"{zones_dir}: camera {camera_id[:60]!r} {problem}")
    path = Path(zones_dir) / f"{camera_id}.yaml"
    if not path.is_file():
        return None
    zones = load_zones(path)
    if zones.camera != camera_id:
        raise ConfigError(f"{path}: camera: is {zones.camera!r} but the file is named for camera {camera_id!r}")
    return zones


def parse_zones(data: Any, source: str = "<memory>") -> CameraZones:
    """Validate the parsed YAML of a camera file (``source`` names it in messages)."""
    return _Parser(source).camera(data)


class _Parser:
    """Checks one camera file; every ``fail`` is one line ``<file>: <field>: <what is wrong>``."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.frame = (0, 0)

    def fail(self, where: str, message: str) -> NoReturn:
        raise ConfigError(f"{self.source}: {where}: {message}")

    def mapping(self, value: Any, where: str, keys: dict[str, bool]) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(where, f"must be a mapping with keys {', '.join(keys)}, got {_kind(value)}")
        prefix = f"{where}." if where != "<top level>" else ""
        for key in value:
            if key not in keys:
                self.fail(f"{prefix}{key}", f"unknown key (expected one of {', '.join(keys)})")
        for key, required in keys.items():
            if required and key not in value:
                self.fail(f"{prefix}{key}", "missing (required)")
        return value

    def name(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(where, f"must be a non-empty string, got {_kind(value)}")
        if value != value.strip():
            self.fail(where, f"{value!r} must not start or end with spaces")
        if not value.isprintable():
            bad = next(c for c in value if not c.isprintable())
            self.fail(
                where,
                f"{value[:60]!r} holds the unprintable character U+{ord(bad):04X} (control characters, "
                "NUL and lone surrogates are refused)",
            )
        return value

    def names(
        self, value: Any, where: str, allowed: tuple[str, ...] | None = None, noun: str = "name"
    ) -> tuple[str, ...]:
        if not isinstance(value, list) or not value:
            self.fail(where, f"must be a non-empty list, got {_kind(value)}")
        out = []
        for i, item in enumerate(value):
            item = self.name(item, f"{where}[{i}]")
            if allowed is not None and item not in allowed:
                self.fail(f"{where}[{i}]", f"unknown {noun} {item!r} (expected one of {', '.join(allowed)})")
            if item in out:
                self.fail(f"{where}[{i}]", f"{item!r} is listed twice")
            out.append(item)
        return tuple(out)

    def points(self, value: Any, where: str, minimum: int, what: str) -> tuple[tuple[float, float], ...]:
        if not isinstance(value, list):
            self.fail(where, f"must be a list of [x, y] points, got {_kind(value)}")
        width, height = self.frame
        pts: list[tuple[float, float]] = []
        for i, p in enumerate(value):
            if not (isinstance(p, list) and len(p) == 2 and all(_is_number(v) for v in p)):
                self.fail(f"{where}[{i}]", f"must be [x, y] with two finite numbers, got {_kind(p)}")
            if not (0 <= p[0] <= width and 0 <= p[1] <= height):
                self.fail(where, f"point [{p[0]}, {p[1]}] is outside the frame {width}x{height}")
            if pts and (float(p[0]), float(p[1])) == pts[-1]:
                self.fail(where, f"point [{p[0]}, {p[1]}] is repeated (consecutive points must differ)")
            pts.append((float(p[0]), float(p[1])))
        if what == "polygon" and len(pts) > 1 and pts[0] == pts[-1]:
            pts.pop()  # a closed ring written out: drop the closing point
        if len(pts) < minimum:
            self.fail(where, f"a {what} needs at least {minimum} distinct points, got {len(pts)}")
        return tuple(pts)

    def classes(self, entry: dict[str, Any], where: str) -> tuple[str, ...] | None:
        if entry.get("classes") is None:  # left out (or null): every class
            return None
        return self.names(entry["classes"], f"{where}.classes", CLASS_NAMES, "class")

    def line(self, value: Any, where: str) -> CountLine:
        entry = self.mapping(value, where, _LINE_KEYS)
        line_id = self.name(entry["id"], f"{where}.id")
        pts = self.points(entry["points"], f"{where}.points", 2, "line")
        if not shapely.LineString(pts).is_simple:
            self.fail(f"{where}.points", "the polyline crosses itself")
        directions = entry["directions"]
        if not (isinstance(directions, list) and len(directions) == 2):
            self.fail(
                f"{where}.directions", f"must be two names [left_to_right, right_to_left], got {_kind(directions)}"
            )
        directions = self.names(directions, f"{where}.directions")
        return CountLine(line_id, pts, (directions[0], directions[1]), self.classes(entry, where))

    def polygon(self, value: Any, where: str) -> Polygon:
        entry = self.mapping(value, where, _POLYGON_KEYS)
        polygon_id = self.name(entry["id"], f"{where}.id")
        pts = self.points(entry["points"], f"{where}.points", 3, "polygon")
        geometry = shapely.Polygon(pts)
        if not geometry.is_valid:
            reason = shapely.is_valid_reason(geometry)
            self.fail(f"{where}.points", f"the polygon is not valid: {reason} (is it self-intersecting?)")
        if geometry.area <= 0:
            self.fail(f"{where}.points", "the polygon has zero area")
        roles = self.names(entry["roles"], f"{where}.roles", ROLES, "role")
        roles = tuple(r for r in ROLES if r in roles)
        return Polygon(polygon_id, pts, roles, self.classes(entry, where))

    def camera(self, data: Any) -> CameraZones:
        top = self.mapping(data, "<top level>", _TOP_KEYS)
        camera = self.name(top["camera"], "camera")
        size = top["frame_size"]
        if not (isinstance(size, list) and len(size) == 2 and all(_is_int(v) for v in size)):
            self.fail("frame_size", f"must be [width, height] in whole pixels, got {_kind(size)}")
        if size[0] <= 0 or size[1] <= 0:
            self.fail("frame_size", f"width and height must be positive, got {size!r}")
        if max(size) > MAX_FRAME_SIDE:
            self.fail("frame_size", f"width and height must be at most {MAX_FRAME_SIDE} pixels, got {_kind(size)}")
        self.frame = (int(size[0]), int(size[1]))
        anchor = top.get("anchor", "bottom_center")
        if not isinstance(anchor, str) or anchor not in ANCHORS:
            self.fail("anchor", f"unknown anchor {str(anchor)[:60]!r} (expected one of {', '.join(ANCHORS)})")
        name = None if top.get("name") is None else self.name(top["name"], "name")
        lines = tuple(self.line(v, f"lines[{i}]") for i, v in enumerate(self.entries(top, "lines")))
        polygons = tuple(self.polygon(v, f"polygons[{i}]") for i, v in enumerate(self.entries(top, "polygons")))
        seen: dict[str, str] = {}
        for kind, zones in (("lines", lines), ("polygons", polygons)):
            for i, zone in enumerate(zones):
                if zone.id in seen:
                    self.fail(f"{kind}[{i}].id", f"duplicate id {zone.id!r} (already used by {seen[zone.id]})")
                seen[zone.id] = f"{kind}[{i}]"
        calibration = None if top.get("calibration") is None else self.calibration(top["calibration"])
        return CameraZones(camera, self.frame, anchor, lines, polygons, name, self.source, calibration)

    def calibration(self, value: Any) -> Calibration:
        block = self.mapping(value, "calibration", _CALIBRATION_KEYS)
        entries = block["points"]
        if not isinstance(entries, list):
            self.fail("calibration.points", f"must be a list of {{image, ground}} points, got {_kind(entries)}")
        image, ground, kinds = [], [], set()
        for i, entry in enumerate(entries):
            where = f"calibration.points[{i}]"
            entry = self.mapping(entry, where, _CALIBRATION_POINT_KEYS)
            given = [k for k in ("ground", "latlon") if k in entry]
            if len(given) != 1:
                self.fail(where, "needs exactly one of ground: [x, y] (metres) or latlon: [lat, lon] (WGS84)")
            kinds.add(given[0])
            image.append(self.points([entry["image"]], f"{where}.image", 1, "calibration point")[0])
            ground.append(self.pair(entry[given[0]], f"{where}.{given[0]}", given[0] == "latlon"))
        if len(kinds) > 1:
            self.fail("calibration.points", "mixes ground and latlon points: give every point the same way")
        origin = None
        if kinds == {"latlon"}:
            origin = (
                self.pair(block["origin"], "calibration.origin", True)
                if block.get("origin") is not None
                else latlon_centre(np.asarray(ground))
            )
            ground = [tuple(p) for p in latlon_to_local(np.asarray(ground), origin).tolist()]
        elif block.get("origin") is not None:
            self.fail("calibration.origin", "only means something for latlon points")
        try:
            check_points(np.asarray(image, np.float64).reshape(-1, 2), np.asarray(ground, np.float64).reshape(-1, 2))
        except CalibrationError as exc:
            self.fail("calibration.points", str(exc))
        return Calibration(tuple(image), tuple(ground), origin)

    def pair(self, value: Any, where: str, latlon: bool) -> tuple[float, float]:
        if not (isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)):
            self.fail(where, f"must be [{'lat, lon' if latlon else 'x, y'}] with two finite numbers, got {value!r}")
        if latlon and not (-90 <= value[0] <= 90 and -180 <= value[1] <= 180):
            self.fail(where, f"[{value[0]}, {value[1]}] is not a WGS84 [lat, lon] in degrees")
        if not latlon and max(abs(value[0]), abs(value[1])) > MAX_GROUND_M:
            self.fail(where, f"[{value[0]:g}, {value[1]:g}] is beyond {MAX_GROUND_M:g} m from the plane's origin")
        return float(value[0]), float(value[1])

    def entries(self, top: dict[str, Any], key: str) -> list[Any]:
        value = top.get(key)
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(key, f"must be a list, got {_kind(value)}")
        return value


MAX_FRAME_SIDE = 16384
"""Largest frame width or height a camera file may give (pixels): beyond 16K video."""


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _kind(value: Any) -> str:
    return "nothing" if value is None else f"{type(value).__name__} {value!r}"[:60]
