"""Dwell statistics per zone and class, and the origin-destination matrix, against the hand-built events."""

from __future__ import annotations

import pytest
import sqlalchemy as sa

from app.report import dwell_report, movements_report
from app.store import Database, report_queries


def test_dwell_statistics_leave_truncated_visits_out(report_db: Database) -> None:
    table = dwell_report(report_db.path, camera="c010")
    assert table.columns == (
        "camera_id",
        "zone_id",
        "class",
        "visits",
        "truncated_visits",
        "mean_dwell_s",
        "p50_dwell_s",
        "p85_dwell_s",
        "max_dwell_s",
    )
    rows = {r["class"]: r for r in table.records()}
    assert list(rows) == ["car", "bus"]  # report class order
    car = rows["car"]
    # completed car visits 10, 20, 30, 40 s (the truncated 100 s one is only counted)
    assert (car["visits"], car["truncated_visits"]) == (4, 1)
    assert car["mean_dwell_s"] == 25.0 and car["p50_dwell_s"] == 25.0 and car["max_dwell_s"] == 40.0
    assert car["p85_dwell_s"] == pytest.approx(35.5)  # interpolated: 30 + 0.55 x (40 - 30)
    bus = rows["bus"]
    assert (bus["visits"], bus["mean_dwell_s"], bus["p85_dwell_s"]) == (1, 60.0, 60.0)


def test_dwell_period_filters_on_the_enter_time(report_db: Database) -> None:
    # visits entered at 07:10, 07:13, ... 07:25: from 07:14 on, car visits 20 (07:13) and 10 (07:10) drop out
    table = dwell_report(report_db.path, camera="c010", start="2024-05-06T07:14")
    car = {r["class"]: r for r in table.records()}["car"]
    assert (car["visits"], car["truncated_visits"], car["mean_dwell_s"]) == (2, 1, 35.0)


def test_dwell_view_matches_the_report(report_db: Database) -> None:
    with report_db.transaction() as c:
        view = c.execute(sa.text("SELECT class, visits, p85_dwell_s FROM dwell_stats WHERE zone_id = 'car_park'"))
        rows = {r[0]: r for r in view.all()}
    assert rows["car"][1] == 4 and rows["car"][2] == pytest.approx(35.5)


def test_od_matrix_has_every_origin_destination_pair(report_db: Database) -> None:
    table = movements_report(report_db.path, camera="c010")
    assert table.columns == ("camera_id", "from_zone", "to_zone", "car", "bus", "truck", "van", "unknown", "total")
    cells = {(r["from_zone"], r["to_zone"]): r for r in table.records()}
    # origins: car_park, north; destinations: car_park, south
    assert set(cells) == {("car_park", "car_park"), ("car_park", "south"), ("north", "car_park"), ("north", "south")}
    assert (cells[("north", "car_park")]["car"], cells[("north", "car_park")]["total"]) == (3, 3)
    assert (cells[("north", "south")]["car"], cells[("north", "south")]["bus"], cells[("north", "south")]["total"]) == (
        2,
        1,
        3,
    )
    assert cells[("car_park", "south")]["total"] == 0 and cells[("car_park", "car_park")]["total"] == 0


def test_od_view_and_period(report_db: Database) -> None:
    with report_db.transaction() as c:
        total = c.execute(sa.text("SELECT sum(vehicles) FROM od_matrix WHERE camera_id = 'c010'")).scalar_one()
    assert total == 6
    # movements start at 07:15, 07:16, ... 07:20: before 07:18 only the first three (north -> car_park)
    early = movements_report(report_db.path, camera="c010", end="2024-05-06T07:18")
    assert sum(early.column("total")) == 3


def test_dwell_times_follow_the_verdicts_on_their_vehicles(db: Database, tmp_path) -> None:
    """A vehicle re-classed by a person waits in its new class, one judged not a vehicle has no visit, as its
    crossings and its movement already did (the dwell table disagreed with the flows of the same vehicles)."""
    before = {r["class"]: r for r in dwell_report(db.path, camera="c010").records()}
    assert (before["car"]["visits"], before["bus"]["visits"]) == (4, 1)
    with db.transaction() as c:
        video_id = c.execute(sa.text("SELECT video_id FROM videos WHERE path LIKE '%c010_a.mp4'")).scalar_one()
        for track_id, decision, cls in ((100, "not_vehicle", None), (101, "reclass", "bus")):  # cars of 10 and 20 s
            c.execute(
                sa.text(
                    "INSERT INTO tracks (video_id, track_id, class, first_frame, last_frame) "
                    "VALUES (:v, :t, 'car', 0, 9)"
                ),
                {"v": video_id, "t": track_id},
            )
            c.execute(
                sa.text(
                    "INSERT INTO crossing_reviews VALUES "
                    "(:v, :t, 'main_road', 5, 0, 9, :d, :c, 'ana', TIMESTAMP '2024-05-07 09:00')"
                ),
                {"v": video_id, "t": track_id, "d": decision, "c": cls},
            )
    after = {r["class"]: r for r in dwell_report(db.path, camera="c010").records()}
    assert (after["car"]["visits"], after["car"]["mean_dwell_s"]) == (2, 35.0)  # 30 and 40 s are left
    assert (after["bus"]["visits"], after["bus"]["mean_dwell_s"]) == (2, 40.0)  # 60 s and the re-classed 20 s
    with db.transaction() as c:
        view = dict(c.execute(sa.text("SELECT class, visits FROM dwell_stats WHERE zone_id = 'car_park'")).all())
        times = report_queries.dwell_times(c, "c010")
    assert view == {"car": 2, "bus": 2}
    assert sorted((r["class"], r["dwell_s"]) for r in times) == [
        ("bus", 20.0),
        ("bus", 60.0),
        ("car", 30.0),
        ("car", 40.0),
    ]
