"""The zones' geometry: rescaling to another frame size, and frozen values."""

from __future__ import annotations

import pytest

from app.analytics.zones import CameraZones
from app.camera_file import load_zones
from tests.camera_file.helpers import EXAMPLE


def test_rescaled_scales_every_coordinate():
    zones = load_zones(EXAMPLE)
    assert zones.rescaled(1920, 1080) is zones
    half = zones.rescaled(960, 540)
    assert half.frame_size == (960, 540)
    assert half.lines[0].points == ((40.0, 310.0), (625.0, 280.0), (950.0, 300.0))
    assert half.polygons[0].points[2] == (950.0, 540.0)
    assert half.polygons[0].geometry.area == pytest.approx(zones.polygons[0].geometry.area / 4)
    wide = zones.rescaled(3840, 1080)  # a different aspect ratio scales each axis on its own
    assert wide.lines[0].points[0] == (160.0, 620.0)
    assert half.lines[0].directions == zones.lines[0].directions and half.polygons[0].roles == zones.polygons[0].roles


def test_camera_zones_are_frozen():
    zones = load_zones(EXAMPLE)
    assert isinstance(zones, CameraZones)
    with pytest.raises(AttributeError):
        zones.camera = "other"  # type: ignore[misc]
