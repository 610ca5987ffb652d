"""One colour per vehicle class and a palette for zones, shared by the plots (RGB) and the drawings (BGR)."""

from __future__ import annotations

CLASS_RGB: dict[str, tuple[int, int, int]] = {
    "car": (31, 119, 180),
    "bus": (255, 127, 14),
    "truck": (44, 160, 44),
    "van": (148, 103, 189),
    "unknown": (127, 127, 127),
}
"""Keys: every name of ``app.report.table.CLASS_COLUMNS``."""

ZONE_RGB: tuple[tuple[int, int, int], ...] = (
    (255, 221, 0),
    (0, 229, 255),
    (255, 64, 129),
    (118, 255, 3),
    (255, 145, 0),
    (213, 0, 249),
    (0, 176, 255),
    (255, 255, 255),
)
"""Bright colours that stand out on road scenes; zone ``i`` takes ``ZONE_RGB[i % len(ZONE_RGB)]``."""


def class_rgb(name: str | None) -> tuple[int, int, int]:
    """The colour of a class name (unknown for anything else)."""
    return CLASS_RGB.get(name or "unknown", CLASS_RGB["unknown"])


def class_bgr(name: str | None) -> tuple[int, int, int]:
    """:func:`class_rgb` in OpenCV's channel order."""
    r, g, b = class_rgb(name)
    return (b, g, r)


def zone_bgr(index: int) -> tuple[int, int, int]:
    """The OpenCV colour of the ``index``-th zone."""
    r, g, b = ZONE_RGB[index % len(ZONE_RGB)]
    return (b, g, r)


def class_hex(name: str | None) -> str:
    """:func:`class_rgb` as ``#rrggbb`` for matplotlib and CSS."""
    r, g, b = class_rgb(name)
    return f"#{r:02x}{g:02x}{b:02x}"
