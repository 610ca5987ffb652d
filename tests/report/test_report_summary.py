"""Summary report: totals, peak hour on interval boundaries, and the peak-hour factor worked out by hand."""

from __future__ import annotations

from dataclasses import replace
from datetime import timedelta

import pytest

from app.report import flows_report, summary_report
from app.report.summary import ALL, PeakHour, peak_hour, summary_table

from .report_builders import CROSSINGS, START


@pytest.mark.parametrize(
    ("totals", "interval", "expected"),
    [
        # 100 vehicles in the first hour, 40 in its busiest quarter: PHF = 100 / (4 x 40)
        ([10, 20, 30, 40, 5], 15, PeakHour(0, 100, 40, 0.625)),
        # even flow: PHF 1
        ([0, 5, 5, 5, 5, 0], 15, PeakHour(1, 20, 5, 1.0)),
        # a tie keeps the earliest hour
        ([1, 1, 1, 1, 1], 15, PeakHour(0, 4, 1, 1.0)),
        # 5-minute intervals: quarters are sums of three (3, 9, 3, 3): hour 18, PHF = 18 / (4 x 9)
        ([1] * 3 + [3] * 3 + [1] * 6 + [0] * 6, 5, PeakHour(0, 18, 9, 0.5)),
        # 30-minute intervals: the peak hour is found, PHF cannot be
        ([10, 30, 20], 30, PeakHour(1, 50, None, None)),
        # 65 / (4 x 20) = 0.8125 rounds half up, as by hand, not half to even (0.812)
        ([20, 15, 15, 15], 15, PeakHour(0, 65, 20, 0.813)),
        # an empty hour has no PHF
        ([0, 0, 0, 0], 15, PeakHour(0, 0, 0, None)),
    ],
)
def test_peak_hour_by_hand(totals, interval, expected) -> None:
    assert peak_hour(totals, interval) == expected


def test_no_peak_hour_for_a_short_series_or_an_interval_that_does_not_divide_an_hour() -> None:
    assert peak_hour([1, 2, 3], 15) is None
    assert peak_hour([1] * 30, 48) is None


def test_summary_of_the_database(report_db) -> None:
    table = summary_report(report_db.path, camera="c010")
    rows = {(r["line_id"], r["direction"]): r for r in table.records()}
    assert list(rows) == [("main_road", "northbound"), ("main_road", "southbound"), (ALL, ALL)]
    south = rows[("main_road", "southbound")]
    assert south["total"] == 14
    assert south["car"] == sum(1 for d, _, c in CROSSINGS if d == "southbound" and c == "car")
    # quarters 3 1 0 2 | 4 2 2 0: the busiest hour is 07:45-08:45 with 2+4+2+2 = 10, busiest quarter 4
    assert south["peak_hour_start"] == START + timedelta(minutes=45)
    assert south["peak_hour_end"] == START + timedelta(minutes=105)
    assert (south["peak_hour_vehicles"], south["peak_15min_vehicles"], south["phf"]) == (10, 4, 0.625)
    both = rows[(ALL, ALL)]
    assert both["total"] == len(CROSSINGS)
    # both directions per quarter: 3 1 1 2 | 4 3 2 0 -> 07:45-08:45: 11, busiest quarter 4
    assert (both["peak_hour_vehicles"], both["peak_15min_vehicles"], both["phf"]) == (11, 4, 0.688)


def test_five_minute_intervals_find_a_peak_hour_between_quarters(report_db) -> None:
    table = summary_report(report_db.path, "c010", interval_min=5)
    rows = {(r["line_id"], r["direction"]): r for r in table.records()}
    south = rows[("main_road", "southbound")]
    # 07:40-08:40 holds 10 crossings (as does 07:45-08:45, later); its quarters from 07:40 hold 1 4 2 3
    assert south["peak_hour_start"] == START + timedelta(minutes=40)
    assert (south["peak_hour_vehicles"], south["peak_15min_vehicles"], south["phf"]) == (10, 4, 0.625)


def test_thirty_minute_intervals_leave_phf_empty(report_db) -> None:
    table = summary_report(report_db.path, "c010", interval_min=30)
    rows = {(r["line_id"], r["direction"]): r for r in table.records()}
    south = rows[("main_road", "southbound")]
    assert south["peak_hour_start"] == START + timedelta(minutes=30)  # 30-min totals 4 2 6 2
    assert south["peak_hour_vehicles"] == 8 and south["phf"] is None
    assert south["note"] == "no PHF: it needs the busiest 15 min, which 30-min intervals cannot give"


def test_the_all_row_of_a_camera_with_two_lines_says_it_adds_crossings(report_db) -> None:
    """Its total is crossings: a vehicle over both lines is in it twice, which a reader of "vehicles" would miss."""
    flows = flows_report(report_db.path, camera="c010")
    line = flows.columns.index("line_id")
    second = tuple((*row[:line], "side_road", *row[line + 1 :]) for row in flows.rows)
    rows = {
        (r["line_id"], r["direction"]): r for r in summary_table(replace(flows, rows=flows.rows + second)).records()
    }
    both = rows[(ALL, ALL)]
    assert both["total"] == 2 * len(CROSSINGS)
    assert both["note"].startswith("crossings of 2 lines: a vehicle that crosses two of them counts at both")
    assert "crossings of" not in (rows[("side_road", "southbound")]["note"] or "")  # one approach: vehicles
    one_line = {(r["line_id"], r["direction"]): r for r in summary_table(flows).records()}
    assert "crossings of" not in (one_line[(ALL, ALL)]["note"] or "")
