"""Reading and validating a camera file: bytes through the strict YAML reader, then every field checked.

Every mistake is a :class:`~app.errors.ConfigError` of one line naming the file and the field, e.g.
``zones/c010.yaml: lines[0].points: point [2000, 10] is outside the frame 1920x1080``.

Example::

    zones = load_zones("zones/c010.yaml")                        # what ``traffic-job zones validate`` runs
    zones = parse_zones({"camera": "c1", "frame_size": [1280, 720]}, "test")
"""

from __future__ import annotations

import math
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
from app.analytics.zones import ROLES, CameraZones, CountLine, Polygon
from app.camera_file.strict_yaml import MAX_BYTES, StrictYamlError, load_strict_yaml
from app.errors import ConfigError

MAX_FRAME_SIDE = 16384
"""Largest frame width or height a camera file may give (pixels): beyond 16K video."""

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


def read_camera_bytes(path: str | Path) -> bytes:
    """The bytes of an existing camera file, at most one past :data:`MAX_BYTES` (so an oversized file is refused
    by the validation without being read whole); ConfigError when it cannot be read."""
    try:
        with open(path, "rb") as file:
            return file.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None


def load_zones(path: str | Path) -> CameraZones:
    """Read and validate one camera file. Raises :class:`ConfigError` naming the file and the field."""
    return parse_camera_bytes(read_camera_bytes(path), str(path))


def strict_data(content: bytes, source: str) -> Any:
    """The plain data of camera-file bytes as the strict YAML reader gives it (UTF-8, at most :data:`MAX_BYTES`,
    no aliases or repeated keys); ConfigError naming ``source`` with that reader's message."""
    try:
        return load_strict_yaml(content)
    except StrictYamlError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def parse_camera_bytes(content: bytes, source: str = "<memory>") -> CameraZones:
    """Validate the bytes of a camera file as ``traffic-job zones validate`` does: :func:`strict_data`, then
    :func:`parse_zones`. ConfigError naming ``source``."""
    return parse_zones(strict_data(content, source), source)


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
        out: list[str] = []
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
        given = entry["directions"]
        if not (isinstance(given, list) and len(given) == 2):
            self.fail(f"{where}.directions", f"must be two names [left_to_right, right_to_left], got {_kind(given)}")
        directions = self.names(given, f"{where}.directions")
        return CountLine(line_id, pts, (directions[0], directions[1]), self.classes(entry, where))

    def polygon(self, value: Any, where: str) -> Polygon:
        entry = self.mapping(value, where, _POLYGON_KEYS)
        polygon_id = self.name(entry["id"], f"{where}.id")
        pts = self.points(entry["points"], f"{where}.points", 3, "polygon")
        geometry = shapely.Polygon(pts)
        if shapely.MultiPoint(pts).convex_hull.area <= 0:
            self.fail(f"{where}.points", "the polygon has zero area: its points lie on one line")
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
        ids = [(f"lines[{i}]", z.id) for i, z in enumerate(lines)]
        ids += [(f"polygons[{i}]", z.id) for i, z in enumerate(polygons)]
        seen: dict[str, str] = {}
        for where, zone_id in ids:
            if zone_id in seen:
                self.fail(f"{where}.id", f"duplicate id {zone_id!r} (already used by {seen[zone_id]})")
            seen[zone_id] = where
        calibration = None if top.get("calibration") is None else self.calibration(top["calibration"])
        return CameraZones(camera, self.frame, anchor, lines, polygons, name, self.source, calibration)

    def calibration(self, value: Any) -> Calibration:
        block = self.mapping(value, "calibration", _CALIBRATION_KEYS)
        entries = block["points"]
        if not isinstance(entries, list):
            self.fail("calibration.points", f"must be a list of {{image, ground}} points, got {_kind(entries)}")
        image: list[tuple[float, float]] = []
        ground: list[tuple[float, float]] = []
        kinds: set[str] = set()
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
            ground = [(float(x), float(y)) for x, y in latlon_to_local(np.asarray(ground), origin).tolist()]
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


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _kind(value: Any) -> str:
    return "nothing" if value is None else f"{type(value).__name__} {value!r}"[:60]
