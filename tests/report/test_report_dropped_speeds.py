"""Impossible speeds and calibration warnings in the speeds report, and the zones preview of a calibration
spanning a huge ground area (issue 30)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import sqlalchemy as sa
from click.testing import CliRunner

from app.camera_file import calibration_row, parse_zones, zone_rows, zones_hash
from app.cli import main
from app.report import speeds_report
from app.report.zones_preview import MAX_GRID_LINES, draw_ground_grid
from app.store import cameras

from .report_builders import ZONES, build_database


def _speeds_cli(db, tmp_path: Path) -> tuple[str, str]:
    """``report speeds`` to a CSV and to an HTML file: what the first printed, and the HTML page."""
    printed = []
    for name in ("s.csv", "s.html"):
        result = CliRunner().invoke(main, ["report", "speeds", "--db", str(db.path), "--out", str(tmp_path / name)])
        assert result.exit_code == 0, result.output
        printed.append(result.output)
    return printed[0], (tmp_path / "s.html").read_text()


def test_speeds_report_says_how_many_impossible_speeds_were_dropped(tmp_path: Path) -> None:
    db = build_database(tmp_path / "traffic.duckdb")
    before = {(r["direction"], r["class"]): r["vehicles"] for r in speeds_report(db.path, camera="c010").records()}
    with db.transaction() as connection:  # two crossings as a max_speed_kmh of their analysis leaves them
        connection.execute(
            sa.text(
                "UPDATE line_crossings SET dropped_speed_kmh = 9000 + speed_kmh, speed_kmh = NULL WHERE rowid IN "
                "(SELECT rowid FROM line_crossings WHERE speed_kmh IS NOT NULL AND direction = 'southbound' "
                "ORDER BY ts LIMIT 2)"
            )
        )
    table = speeds_report(db.path, camera="c010")
    assert table.params["dropped_speeds"] == 2
    after = {(r["direction"], r["class"]): r["vehicles"] for r in table.records()}
    assert after[("southbound", "(all)")] == before[("southbound", "(all)")] - 2
    assert max(r["max_speed_kmh"] for r in table.records()) < 1000
    printed, page = _speeds_cli(db, tmp_path)
    assert "note: 2 crossings have no speed in it: measured faster than [analytics] max_speed_kmh" in printed
    assert "2 crossings have no speed: measured faster than" in page
    flows = CliRunner().invoke(main, ["report", "flows", "--db", str(db.path), "--out", str(tmp_path / "f.csv")])
    assert flows.exit_code == 0 and "note:" not in flows.output


def test_preview_of_a_calibration_spanning_100_km_draws_a_coarser_grid() -> None:
    span = 100_000.0
    zones = parse_zones({"camera": "wide", "frame_size": [1280, 720], "calibration": {"points": [
        {"image": [100, 700], "ground": [0, 0]}, {"image": [1200, 700], "ground": [span, 0]},
        {"image": [1100, 300], "ground": [span, span]}, {"image": [200, 300], "ground": [0, span]},
    ]}})  # fmt: skip
    image = np.zeros((720, 1280, 3), np.uint8)
    spacing = draw_ground_grid(image, zones.calibration)
    assert spacing == 1000.0 and span / spacing <= MAX_GRID_LINES
    assert image.any()


def _calibrate(db, points: list[list[float]]) -> None:
    """Store camera c010 (one line, main_road at y = 200 across the frame) calibrated on these image points."""
    square = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]
    zones = parse_zones(
        {**ZONES, "calibration": {"points": [{"image": p, "ground": g} for p, g in zip(points, square)]}}, "test"
    )
    db.run(
        cameras.upsert_camera, "c010", 640, 360, zones_hash(zones), zone_rows(zones), calibration=calibration_row(zones)
    )


def test_speeds_report_warns_where_zones_validate_does(tmp_path: Path) -> None:
    """A count line mostly outside the calibration points' hull measures extrapolated speeds: `zones validate`
    said so, but the report of those speeds carried no mark (the database did not keep the points)."""
    db = build_database(tmp_path / "traffic.duckdb")
    _calibrate(db, [[250, 150], [390, 150], [390, 250], [250, 250]])  # covers the middle of main_road only
    table = speeds_report(db.path, camera="c010")
    assert table.params["speed_warnings"] == {
        "c010": [
            "lines[0] (main_road): 77% of it lies outside the calibrated area (the hull of the calibration points), "
            "so its speeds are extrapolated"
        ]
    }
    printed, page = _speeds_cli(db, tmp_path)
    assert "warning: camera c010: lines[0] (main_road): 77% of it lies outside the calibrated area" in printed
    assert "Warning: camera c010: lines[0] (main_road): 77% of it lies outside" in page

    _calibrate(db, [[0, 100], [640, 100], [640, 300], [0, 300]])  # around the whole line: nothing to warn of
    assert speeds_report(db.path, camera="c010").params["speed_warnings"] == {}
    quiet = CliRunner().invoke(main, ["report", "speeds", "--db", str(db.path), "--out", str(tmp_path / "s.csv")])
    assert quiet.exit_code == 0 and "warning:" not in quiet.output

    db.run(lambda c: c.execute(sa.text("UPDATE calibrations SET speed_warnings = NULL")))  # stored before 0015
    old = CliRunner().invoke(main, ["report", "speeds", "--db", str(db.path), "--out", str(tmp_path / "s.csv")])
    assert "warning: camera c010: its calibration was stored before speed warnings were" in old.output
