"""Camera calibration: the homography fit, WGS84 input, degenerate point sets, rescaling, and the camera file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.analytics.calibration import Calibration, CalibrationError, check_points, latlon_to_local
from app.camera_file import parse_zones, zones_hash
from app.errors import ConfigError

# A plane seen in perspective: ground (x, y) metres -> image (u, v) pixels through this homography.
TRUE_H_INV = np.array([[40.0, -8.0, 640.0], [0.0, -6.0, 700.0], [0.0, 0.02, 1.0]])


def project(ground: np.ndarray) -> np.ndarray:
    g = np.c_[ground, np.ones(len(ground))] @ TRUE_H_INV.T
    return g[:, :2] / g[:, 2:]


GROUND = np.array([[-3.5, 0.0], [3.5, 0.0], [3.5, 30.0], [-3.5, 30.0], [0.0, 12.0], [-1.75, 20.0]])


def block(image: np.ndarray, ground: np.ndarray, key: str = "ground") -> dict:
    return {
        "points": [{"image": [float(u), float(v)], key: [float(x), float(y)]} for (u, v), (x, y) in zip(image, ground)]
    }


def camera_file(calibration: dict) -> dict:
    return {"camera": "c1", "frame_size": [1280, 720], "calibration": calibration}


def test_fit_recovers_ground_and_reports_the_error():
    image = project(GROUND)
    cal = parse_zones(camera_file(block(image, GROUND))).calibration
    assert cal.residuals_m().max() < 1e-4  # 0.1 mm
    probe = np.array([[1.0, 5.0], [-2.0, 25.0]])
    np.testing.assert_allclose(cal.to_ground(project(probe)), probe, atol=1e-4)
    np.testing.assert_allclose(cal.to_image(probe), project(probe), atol=1e-3)
    # A survey 0.3 m off on one point shows as a residual of that size on the ground.
    off = GROUND.copy()
    off[4, 0] += 0.3
    residuals = parse_zones(camera_file(block(image, off))).calibration.residuals_m()
    assert 0.1 < residuals.max() < 0.3


def test_points_above_the_horizon_have_no_ground():
    # Far along the road v tends to -6 / 0.02 = -300 px: the horizon. Rows above it are not on the ground.
    cal = Calibration(tuple(map(tuple, project(GROUND))), tuple(map(tuple, GROUND)))
    ground = cal.to_ground(np.array([[640.0, -1000.0], [640.0, -290.0]]))
    assert np.isnan(ground[0]).all() and ground[1, 1] > 1000


def test_latlon_points_are_converted_to_local_metres():
    origin = (52.0907, 5.1214)
    # 1 degree of latitude at 52 N is about 111.25 km; of longitude, 68.6 km.
    local = latlon_to_local(np.array([[52.0917, 5.1214], [52.0907, 5.1224]]), origin)
    assert local[0] == pytest.approx([0.0, 111.25], abs=0.1)
    assert local[1] == pytest.approx([68.6, 0.0], abs=0.1)
    lat = origin[0] + GROUND[:, 1] / 111_250.0
    lon = origin[1] + GROUND[:, 0] / (111_320.0 * math.cos(math.radians(origin[0])))
    data = block(project(GROUND), np.c_[lat, lon], key="latlon")
    cal = parse_zones(camera_file({**data, "origin": list(origin)})).calibration
    assert cal.origin_latlon == origin
    np.testing.assert_allclose(np.asarray(cal.ground_points), GROUND, atol=0.05)


@pytest.mark.parametrize(
    "ground, message",
    [
        (GROUND[:3], "at least 4 points"),
        (np.array([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0.0]]), "all ground points lie on one line"),
        (np.array([[0, 0], [5, 0], [10, 0], [0, 10.0]]), "points 0, 1 and 2 lie on one line"),
        (np.array([[0, 0], [5, 0], [5, 5], [5, 5.0]]), "same ground position"),
    ],
)
def test_degenerate_sets_are_refused(ground, message):
    image = np.array([[100, 600], [900, 620], [1000, 300], [200, 280], [600, 450.0]])[: len(ground)]
    with pytest.raises(CalibrationError, match=message):
        check_points(image, np.asarray(ground, np.float64))


def test_duplicate_image_points_name_the_field():
    image = project(GROUND)
    image[3] = image[1]
    with pytest.raises(ConfigError, match=r"c\.yaml: calibration\.points: points 1 and 3 have the same image"):
        parse_zones(camera_file(block(image, GROUND)), "c.yaml")


@pytest.mark.parametrize(
    "calibration, field",
    [
        ({"points": [{"image": [1, 2]}]}, "calibration.points[0]: needs exactly one of ground"),
        ({"points": [{"image": [1, 2], "ground": [0, 0], "latlon": [1, 1]}]}, "needs exactly one"),
        ({"points": [{"image": [5000, 2], "ground": [0, 0]}]}, "outside the frame"),
        ({"points": [{"image": [1, 2], "latlon": [95, 0]}]}, "not a WGS84"),
        ({"points": "x"}, "calibration.points: must be a list"),
        ({"points": [], "scale": 2}, "calibration.scale: unknown key"),
    ],
)
def test_bad_blocks_are_one_line_errors(calibration, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]").replace(".", r"\.")):
        parse_zones(camera_file(calibration))


def test_rescaling_keeps_the_ground_and_the_hash_follows_the_calibration():
    image = project(GROUND)
    zones = parse_zones(camera_file(block(image, GROUND)))
    half = zones.rescaled(640, 360)
    np.testing.assert_allclose(half.calibration.to_ground(image / 2), GROUND, atol=1e-4)
    plain = parse_zones({"camera": "c1", "frame_size": [1280, 720]})
    moved = GROUND.copy()
    moved[0, 0] -= 0.5
    assert len({zones_hash(zones), zones_hash(plain), zones_hash(parse_zones(camera_file(block(image, moved))))}) == 3


def test_the_saoyan_camera_file_is_calibrated_from_its_lane_markings():
    from pathlib import Path

    from app.camera_file import load_zones

    zones = load_zones(Path(__file__).resolve().parents[2] / "zones" / "saoyan.yaml")
    residuals = zones.calibration.residuals_m()
    assert len(residuals) == 16 and residuals.max() < 0.35
    # One lane (3.66 m) between neighbouring broken lines at the count line's row.
    ground = zones.calibration.to_ground(np.array([[246.0, 210.0], [350.0, 210.0]]))
    assert 2.5 < abs(ground[1, 0] - ground[0, 0]) < 5.0
