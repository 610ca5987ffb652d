"""`zones preview` of a calibrated camera: calibration points and a 10 m ground grid; `zones validate` reports
the reprojection error and refuses degenerate point sets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from click.testing import CliRunner

from app.camera_file import parse_zones
from app.cli import main
from app.report import preview_zones
from app.report.zones_preview import GRID_BGR, POINT_BGR
from app.video.scene import SceneSpec, ground_from_image, zones_config


def scene_camera() -> dict:
    return zones_config(SceneSpec(), "synth")


def colour_mask(image: np.ndarray, bgr: tuple[int, int, int]) -> np.ndarray:
    return np.abs(image.astype(int) - bgr).sum(axis=2) < 40


def test_preview_draws_points_and_a_ten_metre_grid() -> None:
    zones = parse_zones(scene_camera())
    plain = preview_zones(parse_zones({k: v for k, v in scene_camera().items() if k != "calibration"}))
    image = preview_zones(zones)
    assert not colour_mask(plain, GRID_BGR).any() and not colour_mask(plain, POINT_BGR).any()
    for u, v in zones.calibration.image_points:  # a ring round every calibration point
        ring = colour_mask(image, POINT_BGR)[int(v) - 8 : int(v) + 9, int(u) - 8 : int(u) + 9]
        assert ring.sum() > 10
    # Lines across the road lie at ground x = 0, +-10 m, ...: on the near kerb (row 281) that is every 161 px,
    # on row 100, far away, every 99 px (x = 320 itself is under the count line).
    for row, expected in ((281, 2), (100, 4)):
        along = ground_from_image(SceneSpec(), np.c_[np.arange(640), np.full(640, row)])[:, 0]
        columns = np.flatnonzero(colour_mask(image, GRID_BGR)[row])
        metres = along[columns]
        assert len(columns) >= expected and np.abs(metres / 10 - np.round(metres / 10)).max() < 0.05, (row, metres)


def test_validate_reports_the_reprojection_error_and_refuses_degenerate_sets(tmp_path: Path) -> None:
    good = tmp_path / "synth.yaml"
    good.write_text(yaml.safe_dump(scene_camera()))
    result = CliRunner().invoke(main, ["zones", "validate", str(good)])
    assert result.exit_code == 0, result.output
    assert "calibration: 6 points, reprojection error rms 0.00 m, max 0.00 m" in result.output
    bad = scene_camera()
    for point in bad["calibration"]["points"]:
        point["image"][1] = 200.0  # every point on one image row
    degenerate = tmp_path / "bad.yaml"
    degenerate.write_text(yaml.safe_dump(bad))
    result = CliRunner().invoke(main, ["zones", "validate", str(degenerate)])
    assert result.exit_code == 2
    assert "calibration.points: points" in result.output or "on one line" in result.output
