"""Line, polygon and direction names must be printable text (issue 30): `zones validate` refuses a lone
surrogate, NUL or a control character, which `process` could not store (pyarrow cannot encode a lone surrogate,
and NUL was stored as an empty line id)."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from app.cli import main

CAMERA = """camera: c1
frame_size: [100, 100]
lines:
  - id: {line}
    points: [[1, 1], [50, 50]]
    directions: [{direction}, b]
polygons:
  - id: {polygon}
    points: [[10, 60], [40, 60], [40, 90]]
    roles: [dwell]
"""


@pytest.mark.parametrize(
    "field, value, where",
    [
        ("line", '"\\ud800"', "lines[0].id"),
        ("line", '"\\0"', "lines[0].id"),
        ("line", '"main\\x07road"', "lines[0].id"),
        ("polygon", '"park\\nexit"', "polygons[0].id"),
        ("direction", '"north\\x1b[31m"', "lines[0].directions[0]"),
    ],
)
def test_zones_validate_refuses_unprintable_names(tmp_path, field, value, where):
    names = {"line": "main", "polygon": "park", "direction": "north", field: value}
    path = tmp_path / "c1.yaml"
    path.write_text(CAMERA.format(**names))
    result = CliRunner().invoke(main, ["zones", "validate", str(path)])
    assert result.exit_code == 2, result.output
    assert f"{where}: " in result.output and "unprintable character U+" in result.output
    assert len(result.output.strip().splitlines()) == 1
    names[field] = {"line": "Hauptstraße_Nord", "polygon": "parking", "direction": "vers_l'est"}[field]
    path.write_text(CAMERA.format(**names))  # printable text, any script, stays valid
    assert CliRunner().invoke(main, ["zones", "validate", str(path)]).exit_code == 0
