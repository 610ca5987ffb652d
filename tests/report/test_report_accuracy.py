"""report accuracy: manual counts against the tool's counts of the hand-built database, reviews applied, with an
exact Poisson interval, the confusion of reviewed crossings, and the audited accuracy beside the flows in HTML."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

from app.report import write_html
from app.report.accuracy import accuracy_report, format_accuracy, ratio_interval
from app.store import Database
from app.store.audits import ManualCount, audited_windows, replace_manual_counts
from app.store.schema import crossing_reviews

from .report_builders import at

C010 = 379997678894529555
"""video_id of camera c010's video in the builder's database (its tracks 1-3 cross main_road southbound at 07:02
as car, 07:05 as car and 07:10 as bus, frames 1200, 3000 and 6000)."""


def _manual(db: Database, *rows: tuple[str, str, str, float, float, int], camera: str = "c010") -> None:
    counts = [ManualCount(camera, line, d, cls, at(a), at(b), n) for line, d, cls, a, b, n in rows]
    db.run(replace_manual_counts, counts, "hand.csv", datetime(2024, 6, 1))


def _review(db: Database, track_id: int, frame: int, decision: str, cls: str | None, extent: tuple[int, int]) -> None:
    db.run(lambda c: c.execute(crossing_reviews.insert().values(
        video_id=C010, track_id=track_id, line_id="main_road", frame=frame, first_frame=extent[0],
        last_frame=extent[1], decision=decision, **{"class": cls}, reviewed_by="ana", reviewed_at=datetime(2024, 6, 1),
    )))  # fmt: skip


def _by_key(table) -> dict[tuple, dict]:
    return {(r["direction"], r["class"], r["interval_start"]): r for r in table.records()}


def test_ratio_interval_is_the_exact_poisson_one() -> None:
    # Garwood's 95 % limits for 0 and 10 events (0, 3.689) and (4.795, 18.390), as tabulated
    assert ratio_interval(0, 5) == (0.0, round(3.6889 / 5, 3))
    assert ratio_interval(10, 10) == (round(4.7954 / 10, 3), round(18.3904 / 10, 3))
    assert ratio_interval(3, 0) == (None, None)
    low, high = ratio_interval(400, 400)
    assert 0.9 < low < 1.0 < high < 1.11  # narrows as the sample grows


def test_windows_compare_manual_and_counted_per_line_direction_and_class(db: Database) -> None:
    _manual(
        db,
        ("main_road", "southbound", "car", 0, 15, 3),  # counted: cars at 07:02 and 07:05
        ("main_road", "southbound", "all", 0, 60, 10),  # 3 + 1 + 0 + 2
        ("main_road", "all", "all", 45, 60, 2),  # 07:50 van, 07:55 car; no northbound in it
        ("main_road", "northbound", "bus", 75, 90, 0),  # the bus at 08:20
        ("main_road", "southbound", "car", 110, 130, 4),  # video ends at 09:00: 10 of the 20 minutes recorded
        ("main_road", "southbound", "all", 90, 105, 2),  # 08:31 car, 08:35 of unknown class
    )
    report = accuracy_report(db)
    rows = _by_key(report.windows)
    car = rows[("southbound", "car", at(0))]
    assert (car["manual"], car["counted"], car["error"], car["error_pct"]) == (3, 2, -1, -33.3)
    assert (car["ratio"], car["ratio_low"], car["ratio_high"]) == (0.667, *ratio_interval(2, 3))
    assert (car["interval_end"], car["video_min"], car["reviewed"], car["source"]) == (at(15), 15.0, 0, "hand.csv")
    assert rows[("southbound", "all", at(0))]["counted"] == 6
    assert rows[("all", "all", at(45))]["counted"] == 2
    assert rows[("southbound", "all", at(90))]["counted"] == 2
    bus = rows[("northbound", "bus", at(75))]
    assert (bus["counted"], bus["error"], bus["error_pct"], bus["ratio"], bus["ratio_low"]) == (1, 1, None, None, None)
    late = rows[("southbound", "car", at(110))]
    assert (late["counted"], late["video_min"]) == (0, 10.0)
    totals = {(r["direction"], r["class"]): r for r in report.totals.records()}
    car_total = totals[("southbound", "car")]
    assert (car_total["windows"], car_total["first_start"], car_total["last_end"]) == (2, at(0), at(130))
    assert (car_total["manual"], car_total["counted"], car_total["error"], car_total["video_min"]) == (7, 2, -5, 25.0)
    assert report.confusion.rows == ()
    assert "note: 1 of 6 windows are only partly covered by processed video" in format_accuracy(report)
    assert report.windows.params["partial_windows"] == 1


def test_every_format_says_which_windows_are_only_partly_recorded(db: Database, tmp_path: Path) -> None:
    _manual(db, ("main_road", "southbound", "car", 110, 130, 4))  # the video ends at 09:00, 10 of 20 minutes in
    html = write_html(db, tmp_path / "accuracy.html", "accuracy").read_text()
    assert "1 of 1 windows are only partly covered by processed video (see video_min)" in html
    flows = write_html(db, tmp_path / "flows.html", "flows").read_text()
    assert "1 of 1 windows are only partly covered by processed video (see video_min)" in flows


def test_every_format_says_when_windows_of_one_total_overlap(db: Database, tmp_path: Path) -> None:
    """A tally inside an imported quarter-hour: its vehicles are in the total twice, which the report must say."""
    _manual(
        db,
        ("main_road", "southbound", "car", 0, 15, 3),
        ("main_road", "southbound", "car", 1, 6, 1),  # inside the first: the cars at 07:02 and 07:05
        ("main_road", "southbound", "car", 15, 30, 0),  # beside it, touching: no overlap
        ("main_road", "northbound", "car", 0, 15, 0),  # another direction: another total
        ("main_road", "southbound", "car", 150, 165, 5),  # after the video ended: in no total, so not added twice
        ("main_road", "southbound", "car", 155, 160, 2),
    )
    assert accuracy_report(db, end="2024-05-06T07:01").totals.params["overlapping_windows"] == {}
    report = accuracy_report(db)
    total = next(r for r in report.totals.records() if r["direction"] == "southbound")
    assert (total["windows"], total["manual"], total["counted"]) == (3, 4, 4)  # both cars twice
    assert report.totals.params["overlapping_windows"] == {"c010": 1}
    note = "camera c010: 1 audited window(s) overlap another of the same line or movement, direction and class"
    assert f"note: {note}" in format_accuracy(report)
    assert note[1:] in write_html(db, tmp_path / "accuracy.html", "accuracy").read_text()


def test_a_window_without_video_is_left_out_of_the_totals(db: Database, tmp_path: Path) -> None:
    _manual(
        db,
        ("main_road", "southbound", "car", 0, 15, 2),  # counted: cars at 07:02 and 07:05
        ("main_road", "southbound", "car", 150, 165, 40),  # 09:30, after the video ended at 09:00
        ("main_road", "northbound", "car", 150, 165, 9),  # the only window of its total
    )
    report = accuracy_report(db)
    figures = [(w["direction"], w["video_min"], w["counted"], w["error"], w["ratio"]) for w in report.windows.records()]
    assert figures == [
        ("southbound", 15.0, 2, 0, 1.0), ("northbound", 0.0, None, None, None), ("southbound", 0.0, None, None, None),
    ]  # fmt: skip
    totals = [(r["direction"], r["windows"], r["manual"], r["counted"], r["error"]) for r in report.totals.records()]
    assert totals == [("southbound", 1, 2, 2, 0)]  # not 42 manual against 2 counted
    text = format_accuracy(report)
    assert "note: 2 of 3 windows hold no processed video and are left out of the totals" in text
    assert "partly covered" not in text and "no manual counts" not in text
    html = write_html(db, tmp_path / "flows.html", "flows").read_text()
    assert "2 audited windows of this camera hold no processed video and are left out of these totals" in html


def test_camera_and_period_select_the_windows(db: Database) -> None:
    _manual(db, ("main_road", "southbound", "car", 0, 15, 2), ("main_road", "southbound", "car", 60, 75, 4))
    _manual(db, ("bridge", "east", "truck", 15, 45, 1), camera="c020")
    assert len(accuracy_report(db).windows) == 3
    only = accuracy_report(db, camera="c020").windows.records()
    assert [(r["camera_id"], r["counted"]) for r in only] == [("c020", 1)]
    later = accuracy_report(db, start="2024-05-06T07:30", end="2024-05-06T09:00").windows.records()
    assert [(r["interval_start"], r["counted"]) for r in later] == [(at(60), 4)]  # 08:01, 08:03, 08:07, 08:14


def test_reviews_change_counted_and_give_the_confusion(db: Database) -> None:
    _manual(
        db,
        ("main_road", "southbound", "car", 0, 15, 1),
        ("main_road", "southbound", "bus", 0, 15, 0),
        ("main_road", "southbound", "van", 0, 15, 1),
    )
    before = {r["class"]: r["counted"] for r in accuracy_report(db).windows.records()}
    assert before == {"car": 2, "bus": 1, "van": 0}
    _review(db, 1, 1200, "confirm", "car", (0, 19))
    _review(db, 2, 3000, "duplicate", None, (5, 24))
    _review(db, 3, 6000, "reclass", "van", (10, 29))
    report = accuracy_report(db)
    after = {r["class"]: (r["counted"], r["reviewed"], r["error"]) for r in report.windows.records()}
    assert after == {"car": (1, 1, 0), "bus": (0, 0, 0), "van": (1, 1, 0)}
    assert [(r["counted_class"], r["reviewed_as"], r["crossings"], r["share"]) for r in report.confusion.records()] == [
        ("car", "car", 1, 0.5),
        ("car", "counted twice", 1, 0.5),
        ("bus", "van", 1, 1.0),
    ]


def test_a_review_of_a_track_a_rerun_replaced_changes_nothing(db: Database) -> None:
    _manual(db, ("main_road", "southbound", "bus", 0, 15, 0))
    _review(db, 3, 6000, "not_vehicle", None, (10, 30))  # the track spans frames 10-29 now
    report = accuracy_report(db)
    assert report.windows.records()[0]["counted"] == 1 and report.confusion.rows == ()


def test_flows_html_shows_each_cameras_audited_accuracy_or_that_none_was(db: Database, tmp_path: Path) -> None:
    _manual(db, ("main_road", "southbound", "car", 0, 15, 3))
    _review(db, 2, 3000, "duplicate", None, (5, 24))
    html = write_html(db, tmp_path / "flows.html", "flows").read_text()
    c010, c020 = html.split('id="camera-c010"')[1].split('id="camera-c020"')
    assert (
        "<h3>Audited accuracy</h3>" in c010
        and "-66.7" in c010
        and "1 crossing reviewed by a person, 1 of them no longer counted" in c010
    )
    assert "No manual counts audited for this camera" in c020
    report = write_html(db, tmp_path / "accuracy.html", "accuracy").read_text()
    assert "Audited windows (1)" in report and "counted twice" in report and "hand.csv" in report


def test_the_flows_html_audits_the_period_it_shows_widened_to_whole_intervals(db: Database, tmp_path: Path) -> None:
    """Asked 07:05-07:20, the flows show 07:00-07:30: the audit of 07:00-07:15 is beside them, as its flows are."""
    _manual(db, ("main_road", "southbound", "car", 0, 15, 3))
    html = write_html(db, tmp_path / "flows.html", "flows", "c010", at(5), at(20), 15).read_text()
    assert "widened to whole 15-min intervals" in html
    assert "No manual counts audited" not in html
    assert "-33.3" in html  # 2 cars counted 07:00-07:15 (07:02, 07:05) against 3


def test_a_window_holds_its_start_and_not_its_end(db: Database) -> None:
    _manual(db, ("main_road", "southbound", "all", 5, 10, 1), ("main_road", "southbound", "all", 10, 20, 2))
    rows = db.run(audited_windows, "c010")
    # 07:05 counts in the first, 07:10 in the second, 07:20 in neither
    assert [(r["start_ts"], r["counted"]) for r in rows] == [(at(5), 1), (at(10), 1)]


def test_the_terminal_table_keeps_its_columns_for_long_names(db: Database) -> None:
    _manual(
        db,
        ("main_road", "southbound", "car", 0, 15, 3),
        ("main_road", "southbound_toward_the_city_centre", "all", 0, 15, 12),  # longer than the column's header
    )
    report = accuracy_report(db)
    table = format_accuracy(report).splitlines()[: 1 + len(report.totals)]  # the header, then a row per total
    assert len(table) == 3 and "southbound_toward_the_city_centre" in table[2]
    ratio = table[0].index("ratio (95% interval)")
    assert [line.rindex("  ") + 2 for line in table] == [ratio] * 3, table
    manual = table[0].index("manual") + len("manual")
    assert [line[manual - 2 : manual] for line in table[1:]] == [" 3", "12"], table


def test_manual_counts_of_a_line_the_camera_file_no_longer_has_are_pointed_out(db: Database, tmp_path: Path) -> None:
    _manual(db, ("main_road", "southbound", "car", 0, 15, 2), ("old_road", "all", "all", 0, 15, 7))
    report = accuracy_report(db)
    assert report.totals.params["lost_lines"] == ["c010:old_road"]
    assert "note: manual counts of 1 line(s) the camera file no longer has (c010:old_road)" in format_accuracy(report)
    html = write_html(db, tmp_path / "flows.html", "flows").read_text()
    assert "Manual counts of 1 line(s) the camera file no longer has (old_road)" in html


def test_manual_counts_of_a_direction_the_line_no_longer_has_are_pointed_out(db: Database, tmp_path: Path) -> None:
    """The line's directions renamed (southbound to down): its manual counts would read as 100 % missed."""
    _manual(db, ("main_road", "down", "car", 0, 15, 2), ("main_road", "all", "all", 0, 15, 3))
    report = accuracy_report(db)
    assert report.totals.params["lost_directions"] == ["c010:main_road:down"] and not report.totals.params["lost_lines"]
    text = format_accuracy(report)
    assert "note: manual counts of 1 direction(s) the camera file no longer has (c010:main_road:down)" in text
    html = write_html(db, tmp_path / "flows.html", "flows").read_text()
    assert "Manual counts of 1 direction(s) the camera file no longer has (main_road:down)" in html


def test_a_class_the_tool_never_counted_where_the_manual_counts_have_some_is_explained(
    db: Database, tmp_path: Path
) -> None:
    """Manual vans against no van counted at all read as a 100 % miss of the counter: the note says why."""
    _manual(
        db,
        ("main_road", "southbound", "van", 0, 15, 3),  # the tool's only van is at 07:50
        ("main_road", "southbound", "car", 0, 15, 2),
        ("main_road", "southbound", "truck", 0, 15, 0),  # none counted, none there: nothing to explain
    )
    report = accuracy_report(db)
    assert report.totals.params["uncounted_classes"] == {"c010": {"van": 3}}
    assert "note: camera c010: the manual counts hold 3 van, and the tool counted none of them: COCO weights" in (
        format_accuracy(report)
    )
    html = write_html(db, tmp_path / "flows.html", "flows").read_text()
    assert "Camera c010: the manual counts hold 3 van, and the tool counted none of them" in html
