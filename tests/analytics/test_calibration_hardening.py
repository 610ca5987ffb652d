"""Calibrations that validate but measure badly (issue 30): impossible speeds dropped with the measurement kept,
warnings for count lines outside the calibrated area or near the horizon and for a horizon inside the frame,
huge ground coordinates refused in one line, surveys across the antimeridian."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from app.analytics.calibration import Calibration, calibration_warnings
from app.analytics.events import compute_events
from app.analytics.zones import CameraZones, CountLine
from app.camera_file import load_zones, parse_zones
from app.cli import main
from app.config import AnalyticsConfig, load_job
from app.errors import ConfigError
from app.job.event_rows import event_tables
from tests.analytics.helpers import summary, track_points

# 10 px per metre, no perspective (as in test_speeds).
FLAT = Calibration(
    ((0.0, 0.0), (1000.0, 0.0), (1000.0, 500.0), (0.0, 500.0)), ((0.0, 0.0), (100.0, 0.0), (100.0, 50.0), (0.0, 50.0))
)
FRAME = (1000, 500)

# A plane whose horizon is the image row 100 of a 1280x720 frame: ground (x, y) metres -> image (u, v) pixels.
HORIZON_H_INV = np.array([[40.0, -8.0, 640.0], [0.0, 5.0, 700.0], [0.0, 0.05, 1.0]])
NEAR_GROUND = np.array([[-3.5, 0.0], [3.5, 0.0], [3.5, 4.0], [-3.5, 4.0], [0.0, 2.0], [-1.75, 3.0]])
"""Six surveyed points within 4 m of the camera's nearest view: all in the bottom 120 rows of the image."""


def _project(ground: np.ndarray) -> np.ndarray:
    g = np.c_[ground, np.ones(len(ground))] @ HORIZON_H_INV.T
    return g[:, :2] / g[:, 2:]


def _horizon_camera(lines: list[dict]) -> dict:
    image = _project(NEAR_GROUND)
    return {
        "camera": "hz", "frame_size": [1280, 720], "lines": lines,
        "calibration": {"points": [{"image": [float(u), float(v)], "ground": [float(x), float(y)]}
                                   for (u, v), (x, y) in zip(image, NEAR_GROUND)]},
    }  # fmt: skip


def _line(line_id: str, v: float, u0: float = 300.0, u1: float = 1000.0) -> dict:
    return {"id": line_id, "points": [[u0, v], [u1, v]], "directions": ["down", "up"]}


def test_speeds_beyond_the_physical_bound_are_dropped_with_the_measurement_kept():
    t = np.arange(30) / 10.0
    slow = np.c_[100 + 150.0 * t, np.full_like(t, 300.0)]  # 15 m/s: 54 km/h
    fast = np.c_[10 + 1500.0 * t[:7], np.full(7, 200.0)]  # 150 m/s: 540 km/h, a track jumping between vehicles
    points = track_points({1: slow, 2: fast})
    line = CountLine("gate", ((400.0, 10.0), (400.0, 490.0)), ("east", "west"))
    zones = CameraZones("c1", FRAME, lines=(line,), calibration=FLAT)
    events = compute_events(points, summary(points), zones, AnalyticsConfig(max_speed_kmh=300.0), 3.0)
    by_track = dict(zip(events.crossings.track_id.tolist(), zip(events.crossing_speed_kmh, events.dropped_speed_kmh)))
    assert by_track[1][0] == pytest.approx(54.0) and np.isnan(by_track[1][1])
    assert np.isnan(by_track[2][0]) and by_track[2][1] == pytest.approx(540.0)
    assert events.speeds.track_id.tolist() == [1]  # no mean speed stored for the impossible track
    rows = event_tables(5, np.datetime64("2026-12-12T06:00:00").astype(object), events)["line_crossings"]
    stored = dict(
        zip(rows["track_id"].to_pylist(), zip(rows["speed_kmh"].to_pylist(), rows["dropped_speed_kmh"].to_pylist()))
    )
    assert stored[1][0] == pytest.approx(54.0) and stored[1][1] is None
    assert stored[2][0] is None and stored[2][1] == pytest.approx(540.0)
    lenient = compute_events(points, summary(points), zones, AnalyticsConfig(max_speed_kmh=1000.0), 3.0)
    assert np.isfinite(lenient.crossing_speed_kmh).all() and np.isnan(lenient.dropped_speed_kmh).all()


def test_max_speed_is_a_positive_setting_and_part_of_the_rows_hash():
    with pytest.raises(ConfigError, match="max_speed_kmh"):
        load_job(None, {"analytics": {"max_speed_kmh": 0}})
    assert load_job(None, {"analytics": {"max_speed_kmh": 200}}).analytics.max_speed_kmh == 200.0
    assert AnalyticsConfig(max_speed_kmh=200.0).rows_hash() != AnalyticsConfig().rows_hash()


def _warnings(zones: CameraZones) -> list[str]:
    return calibration_warnings(zones.calibration, zones.frame_size, [(line.id, line.points) for line in zones.lines])


def test_validate_warns_about_lines_near_the_horizon_and_outside_the_calibrated_area(tmp_path):
    path = tmp_path / "hz.yaml"
    path.write_text(yaml.safe_dump(_horizon_camera([_line("far", 110.0), _line("near", 640.0, 450.0, 750.0)])))
    warnings = _warnings(load_zones(path))
    assert any("horizon crosses the frame" in w for w in warnings)
    far = [w for w in warnings if w.startswith("lines[0] (far)")]
    assert any("outside the calibrated area" in w for w in far)
    assert any("near the horizon, one pixel is" in w for w in far)
    assert not [w for w in warnings if "(near)" in w]
    result = CliRunner().invoke(main, ["zones", "validate", str(path)])
    assert result.exit_code == 0
    assert f"warning: {path}: lines[0] (far): near the horizon" in result.output


def test_validate_warns_about_a_line_beyond_the_horizon():
    zones = parse_zones(_horizon_camera([_line("sky", 50.0)]))
    assert any(
        "lines[0] (sky): part of it is on or beyond the calibrated plane's horizon" in w for w in _warnings(zones)
    )


def test_a_well_placed_calibration_gets_no_warning():
    line = CountLine("gate", ((400.0, 10.0), (400.0, 490.0)), ("east", "west"))
    assert _warnings(CameraZones("c1", FRAME, lines=(line,), calibration=FLAT)) == []


def test_huge_ground_coordinates_are_one_line_without_numpy_warnings(tmp_path, recwarn):
    data = _horizon_camera([])
    data["calibration"]["points"][1]["ground"] = [1e300, 0.0]
    with pytest.raises(ConfigError, match=r"calibration.points\[1\].ground: \[1e\+300, 0\] is beyond 1e\+08 m"):
        parse_zones(data, "hz.yaml")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_a_survey_across_the_antimeridian_is_a_few_metres_wide():
    image = [[100, 700], [1200, 700], [1100, 300], [200, 300], [650, 500]]
    latlon = [[-16.0, 179.9999], [-16.0, -179.9999], [-15.9995, -179.9999], [-15.9995, 179.9999], [-15.99975, 180.0]]
    data = {
        "camera": "fiji",
        "frame_size": [1280, 720],
        "calibration": {"points": [{"image": i, "latlon": p} for i, p in zip(image, latlon)]},
    }
    calibration = parse_zones(data).calibration
    ground = np.asarray(calibration.ground_points)
    assert calibration.origin_latlon[1] == pytest.approx(180.0) or calibration.origin_latlon[1] == pytest.approx(-180.0)
    width = ground[:, 0].max() - ground[:, 0].min()
    assert width == pytest.approx(2 * 0.0001 * 111_320 * np.cos(np.radians(16.0)), rel=0.01)  # about 21.4 m
    assert ground[:, 1].max() - ground[:, 1].min() == pytest.approx(55.3, abs=0.5)
