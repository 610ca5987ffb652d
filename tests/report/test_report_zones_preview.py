"""Zones preview: lines, arrows and polygons land on the right pixels, on a blank canvas and on a rescaled frame."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from app.analytics.zones import CountLine
from app.camera_file import parse_zones
from app.report import preview_zones
from app.report.drawing import direction_arrows

ZONES = parse_zones(
    {
        "camera": "c1",
        "frame_size": [640, 360],
        "lines": [{"id": "road", "points": [[100, 300], [540, 300]], "directions": ["southbound", "northbound"]}],
        "polygons": [{"id": "park", "points": [[40, 40], [200, 40], [200, 140], [40, 140]], "roles": ["dwell"]}],
    }
)
BACKGROUND = 48


def _changed(image: np.ndarray, x: int, y: int, background: int) -> bool:
    return bool(np.abs(image[y, x].astype(int) - background).max() > 40)


def test_blank_canvas_preview_draws_lines_and_polygons(tmp_path: Path) -> None:
    out = tmp_path / "preview.png"
    drawn = preview_zones(ZONES, None, out)
    image = cv2.imread(str(out))
    assert image.shape == (360, 640, 3) and np.array_equal(image, drawn)
    for x in (110, 200, 420, 530):  # on the line (away from the arrows in the middle)
        assert _changed(image, x, 300, BACKGROUND), x
    assert _changed(image, 41, 90, BACKGROUND)  # the polygon's left edge
    inside = image[100:130, 60:90].astype(int)  # filled, translucent: tinted, not opaque
    assert 0 < np.abs(inside - BACKGROUND).max() < 200
    assert not _changed(image, 600, 60, BACKGROUND) and not _changed(image, 400, 150, BACKGROUND)


def test_zones_are_rescaled_to_a_larger_frame(tmp_path: Path) -> None:
    frame = np.zeros((720, 1280, 3), np.uint8)
    image = preview_zones(ZONES, frame, tmp_path / "big.png")
    assert image.shape == (720, 1280, 3)
    assert frame.max() == 0  # the caller's frame is left alone
    for x in (220, 400, 840, 1060):
        assert _changed(image, x, 600, 0), x
    assert not _changed(image, 400, 300, 0)  # where the line would be without rescaling


def test_direction_arrows_follow_the_spec_convention() -> None:
    # drawn left to right: the upper side is the left, so the first name (left -> right side) points down
    (first, tail, head), (second, tail2, head2) = direction_arrows(ZONES.lines[0])
    assert (first, second) == ("southbound", "northbound")
    assert tail[1] < 300 < head[1] and head2[1] < 300 < tail2[1]
    # drawn bottom-up (like the synthetic count line): the left side is the image's left, the first name points right
    up = CountLine("count", ((320.0, 300.0), (320.0, 100.0)), ("eastbound", "westbound"))
    (name, tail, head), (_, tail2, head2) = direction_arrows(up)
    assert name == "eastbound" and tail[0] < 320 < head[0] and head2[0] < 320 < tail2[0]


def test_direction_names_stand_on_their_side(tmp_path: Path) -> None:
    image = preview_zones(ZONES, None)
    yellow = np.abs(image.astype(int) - (0, 221, 255)).sum(axis=2) < 60  # the first line's colour (BGR)
    rows = np.flatnonzero(yellow[:, 300:340].any(axis=1))  # the arrows and names stand around the middle
    assert rows.min() < 270 and rows.max() > 330  # text above and below the line
