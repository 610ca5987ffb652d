"""Reading and validating camera files: loading, one test per validation error, file-level refusals."""

from __future__ import annotations

import copy

import pytest
import yaml

from app.camera_file import load_zones, parse_zones
from app.errors import ConfigError
from tests.camera_file.helpers import EXAMPLE, write


def test_example_file_loads():
    zones = load_zones(EXAMPLE)
    assert zones.camera == "c010" and zones.frame_size == (1920, 1080) and zones.anchor == "bottom_center"
    (line,) = zones.lines
    assert line.id == "main_road" and line.directions == ("southbound", "northbound")
    assert line.points == ((80.0, 620.0), (1250.0, 560.0), (1900.0, 600.0))
    assert line.class_ids == (0, 1, 2, 3)
    (park,) = zones.polygons
    assert park.roles == ("dwell", "origin", "destination") and park.classes is None
    assert zones.polygons_with_role("origin") == (park,)


def test_defaults_and_closed_ring(tmp_path, example):
    del example["anchor"], example["lines"]
    example["polygons"][0]["points"].append([1200, 700])  # a closed ring written out
    zones = load_zones(write(tmp_path, example))
    assert zones.anchor == "bottom_center" and zones.lines == ()
    assert len(zones.polygons[0].points) == 4


def edit(path: str, value):
    """An edit of the example: set the value at a dotted path (list indices as numbers); DELETE removes it."""

    def apply(data: dict) -> dict:
        data = copy.deepcopy(data)
        *parents, leaf = [int(k) if k.isdigit() else k for k in path.split(".")]
        node = data
        for key in parents:
            node = node[key]
        if value is DELETE:
            del node[leaf]
        else:
            node[leaf] = value
        return data

    return apply


DELETE = object()

CASES = {
    "missing key": (edit("lines.0.points", DELETE), "lines[0].points", "missing"),
    "missing camera": (edit("camera", DELETE), "camera", "missing"),
    "unknown top-level key": (edit("colour", "red"), "colour", "unknown key"),
    "unknown polygon key": (edit("polygons.0.kind", "dwell"), "polygons[0].kind", "unknown key"),
    "frame size wrong type": (edit("frame_size", "1920x1080"), "frame_size", "must be [width, height]"),
    "frame size float": (edit("frame_size", [1920.5, 1080]), "frame_size", "whole pixels"),
    "frame size zero": (edit("frame_size", [0, 1080]), "frame_size", "must be positive"),
    "frame size negative": (edit("frame_size", [1920, -1]), "frame_size", "must be positive"),
    "lines not a list": (edit("lines", {"id": "x"}), "lines", "must be a list"),
    "line not a mapping": (edit("lines.0", "main_road"), "lines[0]", "must be a mapping"),
    "point wrong type": (edit("lines.0.points.1", "a"), "lines[0].points[1]", "two finite numbers"),
    "point bool": (edit("lines.0.points.1", [True, 5]), "lines[0].points[1]", "two finite numbers"),
    "points not a list": (edit("lines.0.points", 5), "lines[0].points", "must be a list"),
    "id wrong type": (edit("lines.0.id", 7), "lines[0].id", "non-empty string"),
    "self-intersecting polygon": (
        edit("polygons.0.points", [[0, 0], [100, 100], [100, 0], [0, 100]]),
        "polygons[0].points",
        "Self-intersection",
    ),
    "zero-area polygon": (
        edit("polygons.0.points", [[0, 0], [50, 50], [100, 100]]),
        "polygons[0].points",
        "its points lie on one line",
    ),
    "polygon too few points": (edit("polygons.0.points", [[0, 0], [100, 100]]), "polygons[0].points", "at least 3"),
    "polygon outside the frame": (
        edit("polygons.0.points", [[0, 0], [100, 0], [100, 1081]]),
        "polygons[0].points",
        "point [100, 1081] is outside the frame 1920x1080",
    ),
    "line outside the frame": (
        edit("lines.0.points", [[80, 620], [2000, 10]]),
        "lines[0].points",
        "point [2000, 10] is outside the frame 1920x1080",
    ),
    "line negative coordinate": (edit("lines.0.points", [[-1, 620], [200, 10]]), "lines[0].points", "outside"),
    "zero-length line": (edit("lines.0.points", [[10, 10], [10, 10]]), "lines[0].points", "repeated"),
    "repeated line point": (
        edit("lines.0.points", [[10, 10], [500, 10], [500, 10], [900, 50]]),
        "lines[0].points",
        "point [500, 10] is repeated",
    ),
    "line of one point": (edit("lines.0.points", [[10, 10]]), "lines[0].points", "at least 2"),
    "line crossing itself": (
        edit("lines.0.points", [[0, 10], [100, 10], [50, 60], [50, 0]]),
        "lines[0].points",
        "crosses itself",
    ),
    "unknown class": (edit("lines.0.classes", ["car", "bicycle"]), "lines[0].classes[1]", "unknown class 'bicycle'"),
    "empty class filter": (edit("polygons.0.classes", []), "polygons[0].classes", "non-empty list"),
    "duplicate id": (edit("polygons.0.id", "main_road"), "polygons[0].id", "duplicate id 'main_road'"),
    "unknown role": (edit("polygons.0.roles", ["dwell", "parking"]), "polygons[0].roles[1]", "unknown role 'parking'"),
    "no roles": (edit("polygons.0.roles", []), "polygons[0].roles", "non-empty list"),
    "roles not a list": (edit("polygons.0.roles", "dwell"), "polygons[0].roles", "non-empty list"),
    "one direction": (edit("lines.0.directions", ["southbound"]), "lines[0].directions", "must be two names"),
    "three directions": (edit("lines.0.directions", ["a", "b", "c"]), "lines[0].directions", "must be two names"),
    "same direction twice": (edit("lines.0.directions", ["north", "north"]), "lines[0].directions[1]", "twice"),
    "direction with spaces": (edit("lines.0.directions", ["north ", "s"]), "lines[0].directions[0]", "spaces"),
    "bad anchor": (edit("anchor", "bottom"), "anchor", "unknown anchor 'bottom'"),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_validation_error_names_file_and_field(tmp_path, example, case):
    change, field, phrase = CASES[case]
    path = write(tmp_path, change(example))
    with pytest.raises(ConfigError) as info:
        load_zones(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {field}: "), message
    assert phrase in message
    assert "\n" not in message


def test_line_outside_frame_message_exactly(example):
    example["lines"][0]["points"] = [[80, 620], [2000, 10]]
    with pytest.raises(
        ConfigError,
        match=r"^zones/c010\.yaml: lines\[0\]\.points: point \[2000, 10\] is outside "
        r"the frame 1920x1080$",
    ):
        parse_zones(example, "zones/c010.yaml")


@pytest.mark.parametrize(
    "text, phrase",
    [("camera: [c010\n", "not valid YAML at line"), ("- camera\n", "<top level>: must be a mapping"), ("", "mapping")],
)
def test_file_level_errors(tmp_path, text, phrase):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=phrase) as info:
        load_zones(path)
    assert str(info.value).startswith(str(path))


def _alias_bomb(levels: int) -> str:
    """``levels`` nested anchors of 9 aliases each: 9**levels items once expanded."""
    nested = ["&a0 [x, x, x, x, x, x, x, x, x]"] + [
        f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)
    ]
    return f"[{', '.join(nested)}]"


@pytest.mark.parametrize("key", ["name", "camera", "frame_size", "lines", "points"])
def test_an_alias_bomb_is_refused_at_its_first_alias(tmp_path, example, key):
    text = yaml.safe_dump(example)
    bomb = _alias_bomb(9)
    if key == "points":
        text = text.replace("points:", f"points: {bomb}\n  unused:", 1)
    else:
        text = f"{key}: {bomb}\n" + "\n".join(line for line in text.splitlines() if not line.startswith(f"{key}:"))
    assert len(text.encode()) < 2000
    with pytest.raises(ConfigError, match=r"aliases \(\*a0\) are not allowed") as info:
        load_zones(write(tmp_path, text))
    assert len(str(info.value)) < 200


@pytest.mark.parametrize(
    "content, phrase",
    [
        (b"camera: c010\ncamera: c011\n", "line 2: key 'camera' is given twice"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "not a UTF-8 text file"),
        ("camera: caméra\n".encode("latin-1"), "not a UTF-8 text file"),
        (b"camera: c010\nname: " + b"[" * 100_000 + b"]" * 100_000, "line 2: nested more than 32 levels"),
        (b"camera: c010\n#" + b"x" * (1 << 20), "more than the 1,048,576 bytes"),
    ],
    ids=["duplicate-key", "binary", "latin-1", "deeply-nested", "too-big"],
)
def test_refused_files_are_one_line_naming_the_file(tmp_path, content, phrase):
    path = tmp_path / "c010.yaml"
    path.write_bytes(content)
    with pytest.raises(ConfigError, match=phrase) as info:
        load_zones(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_a_duplicate_key_in_a_line_is_refused(tmp_path, example):
    text = yaml.safe_dump(example).replace("  id: main_road\n", "  id: main_road\n  id: other_road\n", 1)
    with pytest.raises(ConfigError, match="key 'id' is given twice"):
        load_zones(write(tmp_path, text))


def test_a_frame_size_beyond_16k_is_refused(tmp_path, example):
    example["frame_size"] = [10**20, 360]
    with pytest.raises(ConfigError, match=r"frame_size: width and height must be at most 16384 pixels"):
        load_zones(write(tmp_path, example))


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_zones(tmp_path / "nope.yaml")
