"""Flows report: continuous series per approach, class columns and totals, intervals, periods, CSV."""

from __future__ import annotations

import csv
from datetime import datetime, timedelta
from pathlib import Path

import pytest
import sqlalchemy as sa

from app.errors import ConfigError, DatabaseError
from app.report import dwell_report, flows_report, write_csv
from app.report.table import CLASS_COLUMNS
from app.store import Database

from .report_builders import CROSSINGS, DAY, SOUTHBOUND_15MIN, START


def _series(table, camera="c010", line="main_road", direction="southbound", column="total") -> list:
    return [
        r[column]
        for r in table.records()
        if (r["camera_id"], r["line_id"], r["direction"]) == (camera, line, direction)
    ]


def test_fifteen_minute_rows_cover_the_video_with_zero_intervals(report_db: Database) -> None:
    table = flows_report(report_db.path, camera="c010")
    assert table.columns == (
        "camera_id",
        "line_id",
        "direction",
        "interval_start",
        "interval_end",
        "car",
        "bus",
        "truck",
        "van",
        "unknown",
        "total",
        "video_min",
    )
    assert len(table) == 2 * 8  # two directions x 07:00 .. 08:45
    assert _series(table) == SOUTHBOUND_15MIN
    assert _series(table, direction="northbound") == [0, 0, 1, 0, 0, 1, 0, 0]
    rows = {(r["direction"], r["interval_start"]): r for r in table.records()}
    first = rows[("southbound", START)]
    assert (first["car"], first["bus"], first["truck"], first["van"], first["unknown"]) == (2, 1, 0, 0, 0)
    assert first["interval_end"] == START + timedelta(minutes=15)
    empty = rows[("southbound", START + timedelta(minutes=30))]
    assert [empty[c] for c in (*CLASS_COLUMNS, "total")] == [0] * 6
    assert rows[("southbound", START + timedelta(minutes=90))]["unknown"] == 1
    assert set(table.column("video_min")) == {15.0}
    for r in table.records():
        assert r["total"] == sum(r[c] for c in CLASS_COLUMNS)


def test_csv_has_the_header_every_row_and_the_totals(report_db: Database, tmp_path: Path) -> None:
    path = write_csv(flows_report(report_db.path, camera="c010"), tmp_path / "flows.csv")
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 16
    assert rows[0]["interval_start"] == "2024-05-06 07:00:00"
    assert sum(int(r["total"]) for r in rows) == len(CROSSINGS)
    assert sum(int(r["car"]) for r in rows) == sum(c == "car" for _, _, c in CROSSINGS)
    assert [int(r["total"]) for r in rows if r["direction"] == "southbound"] == SOUTHBOUND_15MIN


def test_csv_of_an_empty_report_still_has_its_header(report_db: Database, tmp_path: Path) -> None:
    path = write_csv(dwell_report(report_db.path, start="2030-01-01"), tmp_path / "empty.csv")
    assert path.read_text().splitlines() == [",".join(dwell_report(report_db.path).columns)]


@pytest.mark.parametrize(
    ("interval", "expected"),
    [(30, [4, 2, 6, 2]), ("30min", [4, 2, 6, 2]), ("1h", [6, 8]), ("1d", [14]), (5, None)],
)
def test_custom_intervals(report_db: Database, interval, expected) -> None:
    table = flows_report(report_db.path, camera="c010", interval_min=interval)
    series = _series(table)
    if expected is None:  # 5 minutes: 24 intervals, each crossing in the one holding its minute
        assert len(series) == 24 and sum(series) == 14
        assert series[:5] == [1, 1, 1, 0, 1]  # 07:02, 07:05, 07:10, -, 07:20
    else:
        assert series == expected
    assert table.params["interval_min"] in (5, 30, 60, 1440)


def test_flows_agree_with_the_flows_view(report_db: Database) -> None:
    with report_db.transaction() as c:
        view = c.execute(sa.text("SELECT camera_id, sum(vehicles) FROM flows_15min GROUP BY ALL ORDER BY ALL")).all()
    table = flows_report(report_db.path)
    by_camera = {cam: sum(r["total"] for r in table.records() if r["camera_id"] == cam) for cam, _ in view}
    assert by_camera == dict(view)


def test_a_requested_period_wider_than_the_video_is_zero_filled(report_db: Database) -> None:
    table = flows_report(report_db.path, camera="c010", start="2024-05-06T06:00", end="2024-05-06T09:30")
    starts = _series(table, column="interval_start")
    assert starts[0] == DAY.replace(hour=6) and starts[-1] == DAY.replace(hour=9, minute=15)
    assert len(starts) == 14
    covered = dict(zip(starts, _series(table, column="video_min")))
    assert covered[DAY.replace(hour=6, minute=45)] == 0 and covered[START] == 15.0
    assert covered[DAY.replace(hour=9)] == 0
    assert sum(_series(table)) == sum(SOUTHBOUND_15MIN)


def test_a_period_is_widened_to_whole_intervals(report_db: Database) -> None:
    table = flows_report(report_db.path, camera="c010", start="2024-05-06 07:05", end=datetime(2024, 5, 6, 7, 50))
    assert _series(table, column="interval_start") == [START + timedelta(minutes=15 * i) for i in range(4)]
    assert _series(table) == SOUTHBOUND_15MIN[:4]  # 07:02 counts: the 07:00 interval is reported whole
    assert table.params["start"] == START and table.params["end"] == DAY.replace(hour=8)


def test_a_bare_end_date_includes_that_day(report_db: Database) -> None:
    table = flows_report(report_db.path, camera="c010", start="2024-05-06", end="2024-05-06", interval_min="1h")
    assert len(_series(table)) == 24
    assert _series(table)[7:9] == [6, 8]


def test_camera_filter_and_all_cameras(report_db: Database) -> None:
    other = flows_report(report_db.path, camera="c020")
    assert {(r["line_id"], r["direction"]) for r in other.records()} == {("bridge", "east")}
    assert sum(other.column("total")) == 1 and len(other) == 4  # 07:00 .. 08:00, one hour of video
    everything = flows_report(report_db.path)
    assert set(everything.column("camera_id")) == {"c010", "c020"}
    assert sum(everything.column("total")) == len(CROSSINGS) + 1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"interval_min": "7min"}, "--interval"),
        ({"interval_min": "quarter"}, "--interval"),
        ({"interval_min": 0}, "--interval"),
        ({"start": "2024-13-01"}, "--from"),
        ({"end": "yesterday"}, "--to"),
        ({"start": "2024-05-06T09:00", "end": "2024-05-06T08:00"}, "is not before --to 2024-05-06T08:00"),
        (
            {"start": "2024-05-07", "end": "2024-05-06"},
            r"--from 2024-05-07 \(2024-05-07 00:00:00\) is not before --to 2024-05-06 \(the end of that day",
        ),
    ],
)
def test_bad_values_are_config_errors(report_db: Database, kwargs, message) -> None:
    with pytest.raises(ConfigError, match=message):
        flows_report(report_db.path, **kwargs)


def test_a_missing_database_is_reported_not_created(tmp_path: Path) -> None:
    with pytest.raises(DatabaseError, match="no such database"):
        flows_report(tmp_path / "typo.duckdb")
    assert not (tmp_path / "typo.duckdb").exists()


def test_a_video_being_detected_again_keeps_its_minutes_while_its_counts_are_still_stored(db: Database) -> None:
    """A --force or a new model re-detects stored videos: until the new result lands, the old one is counted, so
    its minutes of video are too (they read 0 once, so the flows said 'no video' beside counted vehicles)."""

    def minutes() -> float:
        return sum(r["video_min"] for r in flows_report(db, "c010", interval_min=60).records() if r["line_id"])

    recorded = minutes()
    assert recorded > 0
    db.run(lambda c: c.execute(sa.text("UPDATE videos SET status = 'processing' WHERE camera_id = 'c010'")))
    assert minutes() == recorded
    db.run(lambda c: c.execute(sa.text("DELETE FROM tracks")))  # a new video claimed: nothing of it stored yet
    assert minutes() == 0
