"""OpenCV drawing of zones, tracks and labels on BGR images, shared by the zones preview, the trajectories picture
and the annotated video.

Count lines follow the direction convention of SPEC 6 (``app.analytics.zones``): walking along a line from its
first point to its last, the left side is on the walker's left as seen on the image (y down), that is
``cross(b - a, p - a) < 0``. ``directions[0]`` names a crossing from the left side to the right side: its arrow
crosses the line towards the right side and its name stands at the arrow head, on the right side; ``directions[1]``
the other way round. So each name stands on the side a vehicle counted under it ends up on.

Sizes (line widths, fonts, arrow lengths) scale with the image so that a preview of a 4K frame reads like one of a
640 x 360 frame. On moving pictures (the annotated video, the trajectories picture) the road must stay visible: there
the arrows carry short tags ("1", "2") that the panel spells out, and the panel goes to the corner that the vehicles'
paths cross least (:func:`quietest_corner`).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from app.analytics.zones import CameraZones, CountLine, Polygon
from app.report.colors import zone_bgr

FONT = cv2.FONT_HERSHEY_SIMPLEX
WHITE = (255, 255, 255)
BLACK = (0, 0, 0)


def blank_canvas(width: int, height: int) -> np.ndarray:
    """A dark grey (H, W, 3) uint8 BGR image, the stand-in for a frame when there is no video."""
    return np.full((int(height), int(width), 3), 48, np.uint8)


def image_scale(image: np.ndarray | Sequence[int]) -> float:
    """Drawing scale of an image (or of its shape): 1.0 for 640 pixels on the long side, at least 0.5."""
    shape = image.shape if isinstance(image, np.ndarray) else image
    return max(0.5, max(int(v) for v in shape[:2]) / 640.0)


def _px(point: Sequence[float] | np.ndarray) -> tuple[int, int]:
    return int(round(float(point[0]))), int(round(float(point[1])))


def _font(image: np.ndarray, scale: float | None) -> tuple[float, int]:
    s = image_scale(image) if scale is None else scale
    return 0.45 * s, max(1, int(round(1.2 * s)))


def label_size(image: np.ndarray, text: str, scale: float | None = None) -> tuple[int, int]:
    """(width, height) in pixels that :func:`put_label` takes for ``text``, its dark backing included."""
    font_scale, thickness = _font(image, scale)
    (w, h), baseline = cv2.getTextSize(text, FONT, font_scale, thickness)
    return w + 6, h + baseline + 4


def put_label(
    image: np.ndarray,
    text: str,
    at: Sequence[float],
    color: tuple[int, int, int] = WHITE,
    scale: float | None = None,
    centered: bool = True,
) -> None:
    """Write ``text`` on a dark translucent backing at ``at`` (its centre, or its bottom-left corner), inside the
    image."""
    font_scale, thickness = _font(image, scale)
    (w, h), baseline = cv2.getTextSize(text, FONT, font_scale, thickness)
    box_w, box_h = w + 6, h + baseline + 4
    x, y = float(at[0]), float(at[1])
    if centered:
        x, y = x - box_w / 2, y - box_h / 2
    else:
        y -= box_h
    height, width = image.shape[:2]
    x0 = int(round(min(max(x, 0), max(0, width - box_w))))
    y0 = int(round(min(max(y, 0), max(0, height - box_h))))
    region = image[y0 : y0 + box_h, x0 : x0 + box_w]
    region[:] = (region * 0.4).astype(np.uint8)
    cv2.putText(image, text, (x0 + 3, y0 + 2 + h), FONT, font_scale, color, thickness, cv2.LINE_AA)


def left_normal(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit normal of segment a -> b pointing to its left side (SPEC 6 convention, image y down).

    >>> left_normal(np.array([0.0, 0.0]), np.array([10.0, 0.0])).tolist()   # left to right: left is up
    [0.0, -1.0]
    """
    d = (b - a) / np.linalg.norm(b - a)
    return np.array([d[1], -d[0]])


def direction_arrows(line: CountLine, scale: float = 1.0) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``(name, tail, head)`` of the arrow of each direction of a line, ``directions[0]`` first.

    The arrows stand on the longest segment, either side of its midpoint, across the line: ``directions[0]``
    from the left side to the right side, ``directions[1]`` back. Points are (2,) float pixels; ``scale`` is the
    drawing scale (:func:`image_scale`).

    >>> line = CountLine("l", ((0.0, 100.0), (200.0, 100.0)), ("southbound", "northbound"))
    >>> [(name, bool(head[1] > 100)) for name, _, head in direction_arrows(line)]   # left to right: left is up
    [('southbound', True), ('northbound', False)]
    """
    coords = line.coords
    lengths = np.linalg.norm(np.diff(coords, axis=0), axis=1)
    k = int(np.argmax(lengths))
    a, b = coords[k], coords[k + 1]
    mid, along = (a + b) / 2, (b - a) / lengths[k]
    normal = left_normal(a, b)
    half = min(20.0 * scale, 0.35 * lengths[k] + 6.0)
    offset = along * min(0.25 * lengths[k], 18.0 * scale)
    return [
        (line.directions[0], mid + offset + normal * half, mid + offset - normal * half),
        (line.directions[1], mid - offset - normal * half, mid - offset + normal * half),
    ]


def direction_tag(k: int) -> str:
    """The short tag of ``directions[k]`` drawn at its arrow when names would cover the road: "1", "2"."""
    return str(k + 1)


def draw_count_line(image: np.ndarray, line: CountLine, color: tuple[int, int, int], tags: bool = False) -> None:
    """The polyline, its id before its first point, and per direction an arrow with the name at its head (with
    ``tags``, :func:`direction_tag` instead of the name)."""
    s = image_scale(image)
    coords = line.coords
    cv2.polylines(image, [np.round(coords).astype(np.int32)], False, color, max(2, int(round(2.5 * s))), cv2.LINE_AA)
    for vertex in coords:
        cv2.circle(image, _px(vertex), max(2, int(round(3 * s))), color, -1, cv2.LINE_AA)
    for k, (name, tail, head) in enumerate(direction_arrows(line, s)):
        name = direction_tag(k) if tags else name
        cv2.arrowedLine(image, _px(tail), _px(head), color, max(1, int(round(2 * s))), cv2.LINE_AA, tipLength=0.3)
        beyond = (head - tail) / np.linalg.norm(head - tail)
        w, h = label_size(image, name, s)
        reach = abs(beyond[0]) * w / 2 + abs(beyond[1]) * h / 2 + 3.0 * s  # centre far enough to clear the head
        put_label(image, name, head + beyond * reach, color)
    before = (coords[0] - coords[1]) / np.linalg.norm(coords[0] - coords[1])  # the id stands before the first point
    w, h = label_size(image, line.id, s)
    put_label(image, line.id, coords[0] + before * (abs(before[0]) * w / 2 + abs(before[1]) * h / 2 + 4.0 * s), color)


def draw_polygon(
    image: np.ndarray, polygon: Polygon, color: tuple[int, int, int], alpha: float = 0.3, roles: bool = True
) -> None:
    """The polygon filled with ``alpha`` opacity, its outline, and ``id (roles)`` (or the id alone) at its
    centroid."""
    s = image_scale(image)
    ring = np.round(np.asarray(polygon.points, np.float64)).astype(np.int32)
    overlay = image.copy()
    cv2.fillPoly(overlay, [ring], color, cv2.LINE_AA)
    cv2.addWeighted(overlay, alpha, image, 1.0 - alpha, 0.0, dst=image)
    cv2.polylines(image, [ring], True, color, max(1, int(round(1.5 * s))), cv2.LINE_AA)
    centroid = polygon.geometry.centroid
    label = f"{polygon.id} ({', '.join(polygon.roles)})" if roles else polygon.id
    put_label(image, label, (centroid.x, centroid.y), WHITE)


def draw_zones(image: np.ndarray, zones: CameraZones, alpha: float = 0.3, tags: bool = False) -> np.ndarray:
    """Draw every polygon, then every count line (on top), in place; ``zones`` must be in the image's pixels.
    tags: short direction tags at the arrows instead of the names (see :func:`draw_count_line`), and polygons
    labelled by id alone."""
    for i, polygon in enumerate(zones.polygons):
        draw_polygon(image, polygon, zone_bgr(len(zones.lines) + i), alpha, roles=not tags)
    for i, line in enumerate(zones.lines):
        draw_count_line(image, line, zone_bgr(i), tags)
    return image


def draw_box(image: np.ndarray, xyxy: Sequence[float], label: str, color: tuple[int, int, int]) -> None:
    """A box with a filled label tab above it."""
    s = image_scale(image)
    p1, p2 = _px(xyxy[:2]), _px(xyxy[2:])
    cv2.rectangle(image, p1, p2, color, max(1, int(round(1.5 * s))), cv2.LINE_AA)
    font_scale, thickness = 0.4 * s, max(1, int(round(s)))
    (w, h), baseline = cv2.getTextSize(label, FONT, font_scale, thickness)
    top = max(0, p1[1] - h - baseline - 2)
    cv2.rectangle(image, (p1[0], top), (p1[0] + w + 4, top + h + baseline + 2), color, -1)
    cv2.putText(image, label, (p1[0] + 2, top + h + 1), FONT, font_scale, WHITE, thickness, cv2.LINE_AA)


PANEL_MARGIN = 8


def _panel_font(image: np.ndarray | Sequence[int]) -> tuple[float, int]:
    s = image_scale(image)
    return 0.45 * s, max(1, int(round(1.2 * s)))


def _panel_layout(image: np.ndarray | Sequence[int], lines: Sequence[str]) -> tuple[int, int, int]:
    """(width, height, line step) in pixels of the panel for ``lines`` on ``image`` (or its shape)."""
    font_scale, thickness = _panel_font(image)
    sizes = [cv2.getTextSize(text, FONT, font_scale, thickness)[0] for text in lines] or [(0, 0)]
    step = int(max(h for _, h in sizes) * 1.7)
    return max(w for w, _ in sizes) + 12, step * len(lines) + 8, step


def panel_size(image: np.ndarray | Sequence[int], lines: Sequence[str]) -> tuple[int, int]:
    """(width, height) in pixels of the panel :func:`draw_panel` draws for ``lines`` on ``image`` (or its shape)."""
    return _panel_layout(image, lines)[:2]


def quietest_corner(image_shape: Sequence[int], size: tuple[int, int], points: np.ndarray) -> tuple[int, int]:
    """Top-left pixel of a ``size`` (width, height) panel in the image corner that covers the fewest ``points``.

    points: (N, 2) pixel positions the panel should leave visible (the vehicles' anchor points over the video).
    Corners are tried top-left, top-right, bottom-left, bottom-right; a tie keeps the earlier one.

    >>> quietest_corner((100, 200), (50, 20), np.array([[10.0, 10.0], [20.0, 15.0]]))   # busy top-left
    (142, 8)
    """
    height, width = int(image_shape[0]), int(image_shape[1])
    w, h = size
    right, bottom = max(0, width - w - PANEL_MARGIN), max(0, height - h - PANEL_MARGIN)
    corners = [(PANEL_MARGIN, PANEL_MARGIN), (right, PANEL_MARGIN), (PANEL_MARGIN, bottom), (right, bottom)]
    xy = np.asarray(points, np.float64).reshape(-1, 2)

    def covered(corner: tuple[int, int]) -> int:
        x0, y0 = corner
        inside = (xy[:, 0] >= x0) & (xy[:, 0] < x0 + w) & (xy[:, 1] >= y0) & (xy[:, 1] < y0 + h)
        return int(inside.sum())

    return min(corners, key=covered)


def draw_panel(
    image: np.ndarray,
    lines: Sequence[str],
    colors: Sequence[tuple[int, int, int]] | None = None,
    corner: tuple[int, int] = (PANEL_MARGIN, PANEL_MARGIN),
) -> None:
    """Lines of text (each in its colour of ``colors``, default white) on a darkened panel at ``corner``."""
    if not lines:
        return
    font_scale, thickness = _panel_font(image)
    width, height, step = _panel_layout(image, lines)
    x0, y0 = corner
    x1, y1 = min(image.shape[1], x0 + width), min(image.shape[0], y0 + height)
    region = image[y0:y1, x0:x1]
    region[:] = (region * 0.35).astype(np.uint8)
    for i, text in enumerate(lines):
        color = colors[i] if colors is not None else WHITE
        cv2.putText(image, text, (x0 + 6, y0 + step * (i + 1)), FONT, font_scale, color, thickness, cv2.LINE_AA)
