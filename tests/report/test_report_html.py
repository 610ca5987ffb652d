"""HTML report: one self-contained file with every section; PNG plots."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.report import dwell_report, flows_report, movements_report, write_html, write_png
from app.store import Database

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_html_report_is_self_contained(report_db: Database, tmp_path: Path) -> None:
    path = write_html(report_db.path, tmp_path / "out" / "report.html", camera="c010", interval_min=15)
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    assert "http://" not in text and "https://" not in text
    assert not re.search(r"<(link|script|iframe|object)\b", text) and "url(" not in text and "@import" not in text
    assert all(src.startswith("data:image/png;base64,") for src in re.findall(r'src="([^"]*)"', text))
    assert all(href.startswith("#") for href in re.findall(r'href="([^"]*)"', text))
    images = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(images) == 4  # flows, O-D, dwell, trajectories
    for data in images:
        picture = cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)
        assert picture is not None and picture.shape[0] > 100
    for heading in ("Summary", "Flows", "Turning movements", "Dwell", "Trajectories"):
        assert f"<h3>{heading}</h3>" in text
    assert "blank canvas" in text  # the video file of the test database does not exist
    assert "0.625" in text  # southbound PHF in the summary table


def test_html_report_of_every_camera_links_their_sections(report_db: Database, tmp_path: Path) -> None:
    text = write_html(report_db.path, tmp_path / "all.html").read_text()
    assert 'href="#camera-c010"' in text and 'id="camera-c020"' in text


def test_trajectories_are_drawn_over_the_blank_canvas(report_db: Database, tmp_path: Path) -> None:
    text = write_html(report_db.path, tmp_path / "r.html", camera="c010").read_text()
    last = re.findall(r'data:image/png;base64,([A-Za-z0-9+/=]+)"', text)[-1]
    image = cv2.imdecode(np.frombuffer(base64.b64decode(last), np.uint8), cv2.IMREAD_COLOR)
    assert image.shape[:2] == (360, 640)  # the camera's size
    # track 1 drives down x = 100 from y = 50 to 330: car blue (BGR 180, 119, 31) on its path
    distance = np.abs(image[120:300, 99:102].astype(int) - (180, 119, 31)).sum(axis=2).min(axis=1)
    assert (distance < 60).mean() > 0.9


def test_png_plots(report_db: Database, tmp_path: Path) -> None:
    flows = write_png(flows_report(report_db.path, interval_min=30), tmp_path / "flows.png")
    od = write_png(movements_report(report_db.path, camera="c010"), tmp_path / "od.png")
    for path in (flows, od):
        assert path.read_bytes().startswith(PNG_SIGNATURE)
        assert cv2.imread(str(path)).shape[0] > 200
    with pytest.raises(ValueError, match="no PNG plot for a dwell report"):
        write_png(dwell_report(report_db.path), tmp_path / "dwell.png")
