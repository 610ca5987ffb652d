"""The geometry of a camera's zones: count lines and polygons in the pixels of one frame size (SPEC 6).

:class:`CameraZones` is the ready value every stage is handed; :mod:`app.camera_file` reads, validates, hashes and
writes the camera files (``zones/<camera_id>.yaml``) it comes from, and turns it into the database's rows.

Direction convention: walk along a line from its first point to its last; "left" is the left-hand side as seen on
the image (whose y axis points down). ``directions[0]`` names a crossing from the left side to the right side,
``directions[1]`` the way back. For a line drawn left to right across the screen the upper side is its left, so
``directions[0]`` means moving down the image.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import shapely

from app import CLASS_NAMES
from app.analytics.calibration import Calibration

ROLES: tuple[str, ...] = ("dwell", "origin", "destination")
"""What a polygon can be, in this order: a dwell zone, an origin and a destination of turning movements."""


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


BORDER_PX = 3.0
"""A count line whose vertices all lie this close to one edge of the frame lies on it (``min_crossing_distance_px``'s
default: a clipped box's anchor never gets that far past a line on the border)."""


def border_line_warnings(zones: CameraZones) -> list[str]:
    """One line per count line lying on an edge of the frame (:data:`BORDER_PX`): a box clipped by the edge never
    gets past it, so vehicles leaving there are not counted, and those entering only by the entry rule."""
    width, height = zones.frame_size
    out = []
    for i, line in enumerate(zones.lines):
        x, y = line.coords[:, 0], line.coords[:, 1]
        edges = {
            "left": (x <= BORDER_PX).all(),
            "right": (x >= width - BORDER_PX).all(),
            "top": (y <= BORDER_PX).all(),
            "bottom": (y >= height - BORDER_PX).all(),
        }
        for edge in (name for name, on in edges.items() if on):
            out.append(
                f"lines[{i}] ({line.id}): lies on the frame's {edge} edge, where a box is clipped and its anchor never "
                "gets past the line: vehicles leaving there are not counted, and those entering only by the entry "
                "rule (draw it a vehicle's length inside the frame)"
            )
    return out
