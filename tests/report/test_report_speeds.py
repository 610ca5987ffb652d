"""Speeds report, flows per approach with video coverage, --only-recorded, the summary's notes, and the CLI's
one-line errors for unknown cameras and output suffixes."""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from matplotlib.figure import Figure

from app.cli import main
from app.errors import ConfigError
from app.report import flows_report, speeds_report, summary_report
from app.report.flows import flow_table
from app.report.plots import flows_figure, speeds_figure
from app.report.speeds import ALL_CLASSES
from app.report.summary import summary_table
from app.store import Database, report_queries

from .report_builders import CROSSING_SPEEDS, CROSSINGS


def test_speeds_report_matches_the_view_and_adds_all_classes(report_db: Database) -> None:
    table = speeds_report(report_db.path, camera="c010")
    rows = {(r["direction"], r["class"]): r for r in table.records()}
    south_cars = [s for (d, _, c), s in zip(CROSSINGS, CROSSING_SPEEDS) if d == "southbound" and c == "car"]
    car = rows[("southbound", "car")]
    assert car["vehicles"] == len(south_cars) == 10
    assert car["mean_speed_kmh"] == pytest.approx(round(float(np.mean(south_cars)), 1))
    assert car["p85_speed_kmh"] == pytest.approx(round(float(np.percentile(south_cars, 85)), 1))
    assert car["max_speed_kmh"] == 62.0
    south = [s for (d, _, _), s in zip(CROSSINGS, CROSSING_SPEEDS) if d == "southbound" and s is not None]
    every = rows[("southbound", ALL_CLASSES)]
    assert every["vehicles"] == len(south) == 14
    assert rows[("northbound", ALL_CLASSES)]["vehicles"] == 1  # the crossing without a speed is left out
    assert every["p15_speed_kmh"] == pytest.approx(round(float(np.percentile(south, 15)), 1))
    with report_db.transaction() as connection:
        view = {(r["direction"], r["class"]): r for r in report_queries.speed_stats(connection, "c010")}
    assert view[("southbound", "car")]["p85_speed_kmh"] == pytest.approx(car["p85_speed_kmh"], abs=0.05)
    assert speeds_report(report_db.path, camera="c020").rows == ()  # not calibrated: no speeds


def test_speed_histograms_mark_the_85th_percentile(report_db: Database) -> None:
    with report_db.transaction() as connection:
        speeds = report_queries.crossing_speeds(connection, "c010")
    figure = speeds_figure(speeds, "Speeds")
    axes = [ax for ax in figure.axes if ax.get_title()]
    assert [ax.get_title().split(": ")[1] for ax in axes] == [
        "main_road northbound (1 vehicles)",
        "main_road southbound (14 vehicles)",
    ]
    south = [s for (d, _, _), s in zip(CROSSINGS, CROSSING_SPEEDS) if d == "southbound" and s is not None]
    v85 = [line for line in axes[1].get_lines() if line.get_label().startswith("v85")]
    assert len(v85) == 1 and v85[0].get_xdata()[0] == pytest.approx(np.percentile(south, 85))


def test_flow_plots_have_a_panel_per_approach_with_coverage(report_db: Database) -> None:
    flows = flows_report(report_db.path, camera="c010", start="2024-05-06T06:00", end="2024-05-06T10:00")
    figure: Figure = flows_figure(flows, per="hour")
    titled = [ax for ax in figure.axes if ax.get_title()]
    assert [ax.get_title() for ax in titled] == [
        "Flows, camera c010, main_road southbound",
        "Flows, camera c010, main_road northbound",
    ]
    south = titled[0]
    total = next(p for p in south.patches if p.get_label() == "total")
    heights = np.asarray(total.get_data().values)
    # 07:00-07:15 had 3 vehicles in 15 min of video: 12 per hour; 06:00 had no video: no value, hatched
    assert heights[4] == pytest.approx(12.0) and np.isnan(heights[0])
    assert sum(p.get_hatch() == "///" for p in south.patches) == 8  # 06:00-07:00 and 09:00-10:00
    per_interval = flows_figure(flows, per="interval").axes[0]
    assert np.asarray(next(p for p in per_interval.patches if p.get_label() == "total").get_data().values)[4] == 3


def test_only_recorded_drops_intervals_without_video(report_db: Database) -> None:
    wide = dict(camera="c010", start="2024-05-06T06:00", end="2024-05-06T10:00")
    every = flows_report(report_db.path, **wide)
    recorded = flows_report(report_db.path, only_recorded=True, **wide)
    assert len(every) == 2 * 16 and len(recorded) == 2 * 8
    assert all(r["video_min"] > 0 for r in recorded.records())
    assert sum(r["total"] for r in recorded.records()) == sum(r["total"] for r in every.records())


def test_summary_explains_empty_peak_hour_cells_on_a_short_clip() -> None:
    start = datetime(2024, 5, 6, 7, 0)
    counts = [
        {"camera_id": "c", "line_id": "l", "direction": "east", "class": "car", "interval_start": start, "vehicles": 95}
    ]
    lines = [{"camera_id": "c", "line_id": "l", "directions": ["east", "west"]}]
    short = flow_table(counts, lines, {"c": [(start, start + timedelta(seconds=33))]}, 15)
    notes = {(r["line_id"], r["direction"]): r["note"] for r in summary_table(short).records()}
    assert notes[("l", "east")] == "no peak hour: the period has 15 min (0.6 min of video), a peak hour needs 60"
    long = flow_table(counts, lines, {"c": [(start, start + timedelta(hours=2))]}, 15)
    notes = {(r["line_id"], r["direction"]): r["note"] for r in summary_table(long).records()}
    assert notes[("l", "east")] is None and notes[("l", "west")] == "no PHF: no vehicle in the peak hour"
    half_hour = {"c": [(start, start + timedelta(minutes=30))]}
    half = flow_table(counts, lines, half_hour, 15, start=start, end=start + timedelta(hours=1))
    note = summary_table(half).records()[0]["note"]
    assert note == "the peak hour has only 30.0 min of video: its volume is not an hourly count"


def test_summary_of_the_database_has_no_note_on_two_full_hours(report_db: Database) -> None:
    assert {r["note"] for r in summary_report(report_db.path, "c010").records()} == {None}


def test_unknown_camera_is_a_one_line_error(report_db: Database, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"--camera: unknown camera 'c999' \(the database has c010, c020\)"):
        flows_report(report_db.path, camera="c999")
    result = CliRunner().invoke(
        main, ["report", "flows", "--db", str(report_db.path), "--camera", "c999", "--out", str(tmp_path / "f.csv")]
    )
    assert result.exit_code == 2 and len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "f.csv").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--out", "x.xlsx"], "--out: x.xlsx must end in .csv, .html or .png"),
        (["--out", "x.csv", "--format", "html"], "does not end in .html"),
        (["--out", "x.png", "speeds"], "--format png: no plot for a speeds report"),
    ],
)
def test_bad_output_is_a_one_line_error(report_db: Database, tmp_path: Path, monkeypatch, args, message) -> None:
    monkeypatch.chdir(tmp_path)
    kind = [a for a in args if a == "speeds"] or ["flows"]
    options = [a for a in args if a != "speeds"]
    result = CliRunner().invoke(main, ["report", *kind, "--db", str(report_db.path), *options])
    assert result.exit_code == 2 and message in result.output and len(result.output.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_format_follows_the_suffix(report_db: Database, tmp_path: Path) -> None:
    out = tmp_path / "speeds.html"
    result = CliRunner().invoke(main, ["report", "speeds", "--db", str(report_db.path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_text().startswith("<!DOCTYPE html>") and "<h3>Speeds</h3>" in out.read_text()


def test_an_interval_with_a_moment_of_video_does_not_read_as_unrecorded() -> None:
    """0.2 s of video at an interval's end, with a crossing in it: video_min showed 0.0 ("no recording") beside
    the vehicle, and the plots drew the interval as one without video."""
    start = datetime(2024, 5, 6, 7, 0)
    counts = [
        {"camera_id": "c", "line_id": "l", "direction": "east", "class": "car", "interval_start": start, "vehicles": 1}
    ]
    lines = [{"camera_id": "c", "line_id": "l", "directions": ["east"]}]
    moment = {"c": [(start + timedelta(minutes=14, seconds=59.8), start + timedelta(minutes=15))]}
    (row,) = flow_table(counts, lines, moment, 15).records()
    assert (row["total"], row["video_min"]) == (1, 0.01)
    assert [
        r["video_min"]
        for r in flow_table([], lines, {"c": []}, 15, start=start, end=start + timedelta(minutes=15)).records()
    ] == [0.0]
