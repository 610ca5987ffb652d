"""What the database keeps of a camera file: the content hash, the ``zones`` rows, and the way back."""

from __future__ import annotations

import copy
from dataclasses import replace

from app.camera_file import load_zones, zone_rows, zones_from_rows, zones_hash
from tests.camera_file.helpers import EXAMPLE, write


def test_zones_hash_is_stable_and_sees_changes(tmp_path, example):
    base = zones_hash(load_zones(EXAMPLE))
    assert base == zones_hash(load_zones(EXAMPLE)) and len(base) == 64
    # The same content written differently: floats for ints, another order of zones, a display name, another path.
    same = copy.deepcopy(example)
    same["lines"][0]["points"] = [[80.0, 620.0], [1250, 560], [1900, 600]]
    same["lines"].append({"id": "aaa", "points": [[0, 0], [10, 10]], "directions": ["in", "out"]})
    same["name"] = "Junction 10"
    reordered = copy.deepcopy(same)
    reordered["lines"].reverse()
    assert zones_hash(load_zones(write(tmp_path, same, "a.yaml"))) == zones_hash(
        load_zones(write(tmp_path, reordered, "b.yaml"))
    )
    moved = copy.deepcopy(example)
    moved["lines"][0]["points"][1] = [1250, 561]
    assert zones_hash(load_zones(write(tmp_path, moved))) != base
    renamed = copy.deepcopy(example)
    renamed["lines"][0]["directions"] = ["down", "up"]
    assert zones_hash(load_zones(write(tmp_path, renamed))) != base
    assert zones_hash(load_zones(EXAMPLE).rescaled(960, 540)) != base


def test_zone_rows():
    rows = zone_rows(load_zones(EXAMPLE))
    assert [(r["zone_id"], r["kind"]) for r in rows] == [("main_road", "line"), ("car_park", "polygon")]
    line, park = rows
    assert line["camera_id"] == "c010"
    assert line["geometry_wkt"] == "LINESTRING (80 620, 1250 560, 1900 600)"
    assert line["directions"] == ["southbound", "northbound"] and line["roles"] is None
    assert line["classes"] == ["car", "bus", "truck", "van"]
    assert park["geometry_wkt"] == "POLYGON ((1200 700, 1900 700, 1900 1080, 1200 1080, 1200 700))"
    assert park["roles"] == ["dwell", "origin", "destination"]
    assert park["directions"] is None and park["classes"] is None


def test_zones_back_from_their_rows_are_the_zones_without_the_file_only_parts():
    zones = load_zones(EXAMPLE)
    back = zones_from_rows("c010", (1920, 1080), zone_rows(zones))
    assert back is not None and back.source == "database"
    assert back == replace(zones, name=None, calibration=None)
    assert zones_from_rows("c010", (1920, 1080), []) is None
