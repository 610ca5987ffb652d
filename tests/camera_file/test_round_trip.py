"""The page's edit of a camera file, without the page: only changed nodes rewritten, validated before written."""

from __future__ import annotations

import pytest

from app.camera_file import load_zones
from app.camera_file.round_trip import save_edit
from app.errors import ConfigError
from tests.camera_file.helpers import EXAMPLE

ROAD = {"id": "main_road", "points": [[80, 620], [1250, 560], [1900, 600]], "directions": ["southbound", "northbound"]}
PARK = {
    "id": "car_park",
    "points": [[1200, 700], [1900, 700], [1900, 1080], [1200, 1080]],
    "roles": ["dwell", "origin", "destination"],
}


def content(*lines: dict) -> dict:
    road = {**ROAD, "classes": ["car", "bus", "truck", "van"]}
    return {"frame_size": [1920, 1080], "anchor": "bottom_center", "lines": [road, *lines], "polygons": [PARK]}


def test_a_save_without_an_edit_leaves_the_file_byte_for_byte(tmp_path):
    path = tmp_path / "c010.yaml"
    path.write_bytes(EXAMPLE.read_bytes())
    zones, saved = save_edit(path, content(), "c010")
    assert not saved and path.read_bytes() == EXAMPLE.read_bytes()
    assert zones == load_zones(EXAMPLE)


def test_an_edit_is_written_with_the_comments_kept(tmp_path):
    path = tmp_path / "c010.yaml"
    path.write_bytes(EXAMPLE.read_bytes())
    exit_line = {"id": "exit", "points": [[0, 0], [100, 100]], "directions": ["in", "out"], "classes": None}
    zones, saved = save_edit(path, content(exit_line), "c010")
    assert saved and [line.id for line in zones.lines] == ["main_road", "exit"]
    assert load_zones(path) == zones
    assert "# a polyline" in path.read_text() and "# optional filter" in path.read_text()


def test_a_line_renamed_in_place_keeps_its_comments(tmp_path):
    path = tmp_path / "c010.yaml"
    path.write_bytes(EXAMPLE.read_bytes())
    renamed = {**ROAD, "id": "high_street", "classes": ["car", "bus", "truck", "van"]}
    zones, saved = save_edit(path, {**content(), "lines": [renamed]}, "c010")
    assert saved and [line.id for line in zones.lines] == ["high_street"]
    text = path.read_text()
    assert "id: high_street" in text and "main_road" not in text
    assert "# a polyline" in text and "# optional filter" in text and "# names for crossing" in text
    # a new line beside the kept one is a new entry: the kept line's comments stay on the kept line
    exit_line = {"id": "exit", "points": [[0, 0], [100, 100]], "directions": ["in", "out"], "classes": None}
    zones, _ = save_edit(path, {**content(exit_line), "lines": [renamed, exit_line]}, "c010")
    assert [line.id for line in zones.lines] == ["high_street", "exit"]
    assert path.read_text().count("# a polyline") == 1


def test_a_new_file_is_named_for_its_camera(tmp_path):
    path = tmp_path / "cam_new.yaml"
    zones, saved = save_edit(path, {"frame_size": [640, 360], "lines": [], "polygons": []}, "cam_new")
    assert saved and zones.camera == "cam_new" and load_zones(path).frame_size == (640, 360)


def test_content_the_validation_refuses_writes_nothing(tmp_path):
    path = tmp_path / "c010.yaml"
    path.write_bytes(EXAMPLE.read_bytes())
    outside = {"id": "far", "points": [[0, 0], [5000, 10]], "directions": ["in", "out"], "classes": None}
    with pytest.raises(ConfigError, match=r"c010\.yaml: lines\[1\]\.points: point \[5000, 10\] is outside the frame"):
        save_edit(path, content(outside), "c010")
    assert path.read_bytes() == EXAMPLE.read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.name != "c010.yaml"]
