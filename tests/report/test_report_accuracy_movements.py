"""report accuracy over turning movements: manual movement counts against the tool's movements of the hand-built
database (reviews applied through the track), in the windows, totals, CSV, JSON and the HTML flow report's box."""

from __future__ import annotations

import json
from datetime import datetime, timedelta
from pathlib import Path

from click.testing import CliRunner

from app.cli import main
from app.report import write_html
from app.report.accuracy import accuracy_report, format_accuracy, ratio_interval
from app.store import Database
from app.store.audits import ManualCount, MovementCount, replace_manual_counts, replace_movement_counts
from app.store.schema import crossing_reviews, tracks

from .report_builders import at

C010 = 379997678894529555
"""video_id of camera c010's video in the builder's database. Its movements (tracks 200-205) start at 07:15,
07:16, 07:17 (north->car_park, cars), 07:18, 07:19 (north->south, cars) and 07:20 (north->south, bus)."""


def _manual(db: Database, *rows: tuple[str, str, str, float, float, int]) -> None:
    counts = [MovementCount("c010", o, d, cls, at(a), at(b), n) for o, d, cls, a, b, n in rows]
    db.run(replace_movement_counts, counts, "tmc.csv", datetime(2024, 6, 1))


DECISION_ORDER = ("confirm", "reclass", "not_vehicle", "duplicate")


def _review(db: Database, track_id: int, decision: str, cls: str | None, extent: tuple[int, int] = (0, 19)) -> None:
    """A review of one of the track's crossings (a crossing per decision, the later in DECISION_ORDER the newer);
    the track is stored with frames 0-19."""
    frame = DECISION_ORDER.index(decision)

    def write(c) -> None:
        if not c.execute(tracks.select().where(tracks.c.video_id == C010, tracks.c.track_id == track_id)).first():
            c.execute(tracks.insert().values(video_id=C010, track_id=track_id, first_frame=0, last_frame=19,
                                             n_points=20, **{"class": "car"}))  # fmt: skip
        c.execute(crossing_reviews.insert().values(
            video_id=C010, track_id=track_id, line_id="main_road", frame=frame, first_frame=extent[0],
            last_frame=extent[1], decision=decision, **{"class": cls}, reviewed_by="ana",
            reviewed_at=datetime(2024, 6, 1) + timedelta(minutes=frame),
        ))  # fmt: skip

    db.run(write)


def _movements(table) -> dict[tuple, dict]:
    return {(r["from_zone"], r["to_zone"], r["class"], r["interval_start"]): r
            for r in table.records() if r["from_zone"] is not None}  # fmt: skip


def test_movement_windows_compare_manual_and_counted(db: Database) -> None:
    _manual(
        db,
        ("north", "south", "car", 15, 30, 3),  # 07:18, 07:19
        ("north", "south", "all", 15, 30, 3),  # and the bus at 07:20
        ("north", "car_park", "car", 0, 15, 1),  # the first starts at 07:15: not in [07:00, 07:15)
        ("north", "car_park", "car", 15, 30, 3),
        ("north", "south", "bus", 125, 130, 1),  # after the video: nothing recorded
    )
    report = accuracy_report(db)
    rows = _movements(report.windows)
    car = rows[("north", "south", "car", at(15))]
    assert (car["manual"], car["counted"], car["error"], car["error_pct"]) == (3, 2, -1, -33.3)
    assert (car["ratio"], car["ratio_low"], car["ratio_high"]) == (0.667, *ratio_interval(2, 3))
    assert (car["line_id"], car["direction"], car["interval_end"], car["video_min"], car["reviewed"]) == (
        None, None, at(30), 15.0, 0,
    )  # fmt: skip
    assert car["source"] == "tmc.csv"
    assert rows[("north", "south", "all", at(15))]["counted"] == 3
    assert rows[("north", "car_park", "car", at(0))]["counted"] == 0
    assert rows[("north", "car_park", "car", at(15))]["error"] == 0
    late = rows[("north", "south", "bus", at(125))]
    assert (late["counted"], late["error"], late["video_min"]) == (None, None, 0.0)  # nothing recorded to count
    totals = {(r["from_zone"], r["to_zone"], r["class"]): r for r in report.totals.records()}
    park = totals[("north", "car_park", "car")]
    assert (park["windows"], park["manual"], park["counted"], park["first_start"], park["last_end"]) == (
        2, 4, 3, at(0), at(30),
    )  # fmt: skip
    text = format_accuracy(report)
    assert "north->car_park" in text and "north->south" in text


def test_lines_come_before_movements_and_keep_their_columns(db: Database) -> None:
    replace = [ManualCount("c010", "main_road", "southbound", "car", at(0), at(15), 2)]
    db.run(replace_manual_counts, replace, "hand.csv", datetime(2024, 6, 1))
    _manual(db, ("north", "south", "car", 15, 30, 2))
    windows = accuracy_report(db).windows.records()
    assert [(w["line_id"], w["direction"], w["from_zone"], w["to_zone"]) for w in windows] == [
        ("main_road", "southbound", None, None),
        (None, None, "north", "south"),
    ]


def test_reviews_reach_a_movement_through_its_track(db: Database) -> None:
    _manual(db, ("north", "south", "car", 15, 30, 1), ("north", "south", "van", 15, 30, 1),
            ("north", "south", "all", 15, 30, 2), ("north", "south", "bus", 15, 30, 0))  # fmt: skip
    _review(db, 204, "not_vehicle", None)  # the car at 07:19: no vehicle, no movement
    _review(db, 205, "confirm", "bus")  # the bus at 07:20, confirmed, then re-classed: the newest review wins
    _review(db, 205, "reclass", "van")
    _review(db, 203, "duplicate", None)  # one crossing counted twice: the car's movement still counts
    _review(db, 202, "not_vehicle", None, extent=(0, 25))  # a review of a track a rerun replaced: no effect
    rows = {r["class"]: (r["counted"], r["reviewed"], r["error"]) for r in accuracy_report(db).windows.records()}
    assert rows == {"car": (1, 1, 0), "van": (1, 1, 0), "bus": (0, 0, 0), "all": (2, 2, 0)}


def test_csv_json_and_html_hold_the_movements(db: Database, tmp_path: Path) -> None:
    _manual(db, ("north", "south", "car", 15, 30, 4))
    out = tmp_path / "accuracy.csv"
    result = CliRunner().invoke(main, ["report", "accuracy", "--db", str(db.path), "--out", str(out), "--json"])
    assert result.exit_code == 0, result.output
    payload = json.loads(result.output)
    assert [(w["from_zone"], w["to_zone"], w["manual"], w["counted"], w["error"]) for w in payload["windows"]] == [
        ("north", "south", 4, 2, -2)
    ]
    header, row = out.read_text().splitlines()
    assert header == ("camera_id,line_id,direction,from_zone,to_zone,class,interval_start,interval_end,manual,"
                      "counted,error,error_pct,ratio,ratio_low,ratio_high,reviewed,video_min,source")  # fmt: skip
    assert row.startswith("c010,,,north,south,car,2024-05-06 07:15:00,2024-05-06 07:30:00,4,2,-2,-50.0,")
    html = write_html(db, tmp_path / "flows.html", "flows").read_text()
    c010 = html.split('id="camera-c010"')[1].split('id="camera-c020"')[0]
    box = c010.split("<h3>Audited accuracy</h3>")[1]
    assert "<th>from_zone</th>" in box and "<td>north</td>" in box and "line_id" not in box


def test_manual_counts_of_a_zone_the_camera_file_no_longer_has_are_pointed_out(db: Database) -> None:
    """An exit zone renamed (south to exit_zone): its movement counts would read as 100 % missed."""
    _manual(db, ("north", "south", "car", 15, 30, 3), ("north", "exit_zone", "car", 15, 30, 2))
    report = accuracy_report(db)
    assert report.totals.params["lost_zones"] == ["c010:exit_zone"]
    assert "note: manual counts of 1 zone(s) the camera file no longer has (c010:exit_zone)" in format_accuracy(report)
