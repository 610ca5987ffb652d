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


@pytest.mark.parametrize(
    ("kind", "headings", "n_images", "text"),
    [
        ("summary", ["Summary", "Trajectories"], 1, "0.625"),  # southbound PHF
        ("flows", ["Flows"], 1, "per hour of recorded video"),
        ("movements", ["Turning movements"], 1, "car_park"),
        ("dwell", ["Dwell"], 1, "truncated_visits"),
        ("speeds", ["Speeds"], 1, "p85_speed_kmh"),
    ],
)
def test_each_html_kind_is_its_own_self_contained_report(
    report_db: Database, tmp_path: Path, kind: str, headings: list[str], n_images: int, text: str
) -> None:
    path = write_html(report_db.path, tmp_path / "out" / f"{kind}.html", kind, camera="c010", interval_min=15)
    html = path.read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    assert "http://" not in html and "https://" not in html
    assert not re.search(r"<(link|script|iframe|object)\b", html) and "url(" not in html and "@import" not in html
    assert all(src.startswith("data:image/png;base64,") for src in re.findall(r'src="([^"]*)"', html))
    assert all(href.startswith("#") for href in re.findall(r'href="([^"]*)"', html))
    images = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(images) == n_images
    for data in images:
        picture = cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)
        assert picture is not None and picture.shape[0] > 100
    all_headings = {"Summary", "Flows", "Turning movements", "Dwell", "Speeds", "Trajectories"}
    for heading in all_headings:
        assert (f"<h3>{heading}</h3>" in html) == (heading in headings), heading
    assert text in html
    if kind == "summary":
        assert "blank canvas" in html  # the video file of the test database does not exist


def test_html_report_of_every_camera_links_their_sections(report_db: Database, tmp_path: Path) -> None:
    text = write_html(report_db.path, tmp_path / "all.html").read_text()
    assert 'href="#camera-c010"' in text and 'id="camera-c020"' in text


def test_trajectories_are_drawn_over_the_blank_canvas(report_db: Database, tmp_path: Path) -> None:
    text = write_html(report_db.path, tmp_path / "r.html", "summary", camera="c010").read_text()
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


def test_each_report_states_the_period_it_counted(report_db: Database, tmp_path: Path) -> None:
    """Flows and the summary count whole intervals, so they say how they widened the period asked; the other
    reports count the period asked and print it (a speeds report of 07:02-07:07 said 07:00 to 07:15)."""
    asked = {"start": "2024-05-06T07:02", "end": "2024-05-06T07:07", "interval_min": 15}
    period = {}
    for kind in ("flows", "summary", "speeds", "movements", "dwell"):
        html = write_html(report_db.path, tmp_path / f"{kind}.html", kind, camera="c010", **asked).read_text()
        period[kind] = re.search(r"Period: ([^;]*);", html).group(1)
    widened = "2024-05-06 07:00 to 2024-05-06 07:15 (2024-05-06 07:02 to 2024-05-06 07:07 asked, widened to whole"
    assert period["flows"].startswith(widened) and period["summary"].startswith(widened)
    assert {period[kind] for kind in ("speeds", "movements", "dwell")} == {"2024-05-06 07:02 to 2024-05-06 07:07"}


def test_a_flows_plot_of_recorded_intervals_only_leaves_the_unrecorded_as_gaps() -> None:
    """--only-recorded leaves the unrecorded intervals out of the rows; the plot drew the interval before a gap
    on over it, as if its traffic went on."""
    from datetime import datetime, timedelta

    import numpy as np
    from matplotlib.dates import num2date
    from matplotlib.figure import Figure

    from app.report.plots import plot_flows
    from app.report.table import CLASS_COLUMNS

    def row(minutes: int, cars: int) -> dict:
        counts = {name: 0 for name in CLASS_COLUMNS} | {"car": cars, "total": cars}
        return counts | {"interval_start": datetime(2024, 5, 6, 7) + timedelta(minutes=minutes), "video_min": 15.0}

    ax = Figure().subplots()
    plot_flows(ax, [row(0, 10), row(15, 20), row(45, 30)], "flows", 15, per="interval")  # 07:30 unrecorded
    total = next(p for p in ax.patches if p.get_label() == "total")
    values, edges = total.get_data()[:2]
    assert [e.minute for e in num2date(edges)] == [0, 15, 30, 45, 0]
    assert np.isnan(values[2]) and list(values[[0, 1, 3]]) == [10, 20, 30]


def test_times_in_html_tables_keep_what_a_minute_would_cut() -> None:
    """A tally window of seconds shows its seconds (it read 06:00 to 06:00), and a whole minute stays short."""
    from datetime import datetime

    from app.report.html_report import html_table
    from app.report.table import ReportTable

    times = (datetime(2026, 12, 12, 6), datetime(2026, 12, 12, 6, 0, 10), datetime(2026, 12, 12, 6, 0, 0, 550000))
    html = html_table(ReportTable("accuracy", ("a", "b", "c"), (times,), {}))
    assert "2026-12-12 06:00<" in html and "2026-12-12 06:00:10<" in html and "2026-12-12 06:00:00.550<" in html
