"""audit import: manual counts in every documented layout land as the same rows; a bad file is refused in one line
naming the row and the column, and stores nothing."""

from __future__ import annotations

import json
from datetime import datetime, timedelta
from pathlib import Path

import pytest
import sqlalchemy as sa

from app.audit.manual_counts import import_manual_counts, parse_timezone, read_manual_counts
from app.errors import ConfigError, InputFormatError
from app.store import Database
from app.store.audits import ManualCount
from app.store.schema import manual_counts

LINES = {"main_road": ["southbound", "northbound"]}
T0, T1, T2 = datetime(2024, 5, 6, 7, 0), datetime(2024, 5, 6, 7, 15), datetime(2024, 5, 6, 7, 30)

EXPECTED = {
    ManualCount("c010", "main_road", "southbound", "car", T0, T1, 2),
    ManualCount("c010", "main_road", "southbound", "bus", T0, T1, 1),
    ManualCount("c010", "main_road", "southbound", "car", T1, T2, 0),
    ManualCount("c010", "main_road", "southbound", "bus", T1, T2, 0),
}

CANONICAL = """start,end,line,direction,class,count
2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,car,2
2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,bus,1
2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,0
2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,bus,0
"""

LAYOUTS = {
    "canonical": (CANONICAL, None),
    "start and minutes, other header names, semicolons, offset times, a spreadsheet's BOM and line ends": (
        "\ufeffInterval_Start;Minutes;Line_ID;Dir;Vehicle_Class;Vehicles\r\n"
        "2024-05-06T09:00+02:00;15;main_road;Southbound;Car;2\r\n"
        "2024-05-06T09:00+02:00;15;main_road;southbound;BUS;1\r\n"
        "2024-05-06 07:15:00Z;15;main_road;southbound;car;0\r\n"
        "2024-05-06 07:15:00;15.0;main_road;southbound;bus;0\r\n",
        None,
    ),
    "wide: a column per class": (
        "start,end,line,direction,car,bus\n"
        "2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,2,1\n"
        "\n"
        "2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,0,0\n",
        None,
    ),
    "a date column and times of day": (
        "Date,Time,End,Line,Direction,Car,Bus\n"
        "2024-05-06,7:00,07:15,main_road,southbound,2,1\n"
        "2024-05-06,07:15,07:30:00,main_road,southbound,0,0\n",
        None,
    ),
    "wide, no line column (--line), tabs": (
        "start\tminutes\tdirection\tcar\tbus\n"
        "2024-05-06T07:00\t15\tsouthbound\t2\t1\n"
        "2024-05-06T07:15\t15\tsouthbound\t0\t0\n",
        "main_road",
    ),
}


def _write(tmp_path: Path, text: str, name: str = "counts.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_every_layout_imports_the_same_rows(audit_db: Database, tmp_path: Path, layout: str) -> None:
    text, line = LAYOUTS[layout]
    path = _write(tmp_path, text)
    assert set(read_manual_counts(path, "c010", LINES, line)) == EXPECTED
    assert import_manual_counts(audit_db.path, path, "c010", line).rows == 4
    assert {ManualCount(*row[:7]) for row in _stored(audit_db)} == EXPECTED


def test_times_without_an_offset_are_in_the_time_zone_given(tmp_path: Path) -> None:
    local = "start,minutes,line,car\n2024-05-06T09:00,15,main_road,2\n2024-05-06T08:15+01:00,15,main_road,0\n"
    path = _write(tmp_path, local)
    for zone in ("Europe/Rome", "+02:00", "+0200"):
        rows = read_manual_counts(path, "c010", LINES, zone=parse_timezone(zone))
        assert [(r.start_ts, r.end_ts) for r in rows] == [(T0, T1), (T1, T2)]  # CEST is UTC+2 in May
    with pytest.raises(ConfigError, match="--timezone: 'Mars/Olympus' is not a time zone"):
        parse_timezone("Mars/Olympus")


@pytest.mark.parametrize(
    ("start", "words"),
    [
        ("2026-03-29T02:00", "'2026-03-29T02:00' does not exist in Europe/Rome (the clocks went forward"),
        ("2026-10-25T02:45", "happens twice in Europe/Rome (the clocks went back that day): give it with its UTC "
                             "offset, 2026-10-25T02:45+02:00 or 2026-10-25T02:45+01:00"),
    ],
)  # fmt: skip
def test_a_local_time_the_clock_change_skips_or_repeats_is_refused(tmp_path: Path, start: str, words: str) -> None:
    """Stored as UTC, such a time would be a silent guess: the skipped hour taken as the next one, the repeated
    one as its first pass (a 02:45-03:00 window of 75 minutes)."""
    path = _write(tmp_path, f"start,minutes,line,car\n2026-03-29T01:00,15,main_road,2\n{start},15,main_road,1\n")
    with pytest.raises(InputFormatError) as caught:
        read_manual_counts(path, "c010", LINES, zone=parse_timezone("Europe/Rome"))
    assert str(caught.value).startswith(f"{path} row 3, column start: '{start}' ") and words in str(caught.value)
    offsets = _write(tmp_path, f"start,minutes,line,car\n{start}+01:00,15,main_road,1\n", "offsets.csv")
    (row,) = read_manual_counts(offsets, "c010", LINES, zone=parse_timezone("Europe/Rome"))
    assert row.start_ts == datetime.fromisoformat(start) - timedelta(hours=1)  # an offset names one moment


def test_a_date_column_takes_24_00_as_the_midnight_after(tmp_path: Path) -> None:
    path = _write(tmp_path, "date,start,end,line,total\n2024-05-06,23:45,24:00,main_road,4\n")
    (row,) = read_manual_counts(path, "c010", LINES)
    assert (row.start_ts, row.end_ts) == (datetime(2024, 5, 6, 23, 45), datetime(2024, 5, 7))
    assert (row.cls, row.count) == ("all", 4)
    path = _write(tmp_path, "date,start,end,line,total\n06/05/2024,23:45,24:00,main_road,4\n")
    with pytest.raises(InputFormatError, match="row 2, column date: '06/05/2024' is not an ISO 8601 date"):
        read_manual_counts(path, "c010", LINES)


def test_all_directions_and_classes_and_a_total_column(tmp_path: Path) -> None:
    text = "start,minutes,line,car,total\n2024-05-06T07:00,15,main_road,3,5\n"
    rows = read_manual_counts(_write(tmp_path, text), "c010", LINES)
    assert {(r.direction, r.cls, r.count) for r in rows} == {("all", "car", 3), ("all", "all", 5)}


def _stored(db: Database) -> list[tuple]:
    m = manual_counts.c
    with db.transaction() as c:
        return [tuple(r) for r in c.execute(
            sa.select(m.camera_id, m.line_id, m.direction, m["class"], m.start_ts, m.end_ts, m.count, m.source)
            .order_by(m.start_ts, m["class"])
        )]  # fmt: skip


def test_import_stores_the_rows_and_a_reimport_replaces_them(audit_db: Database, tmp_path: Path) -> None:
    path = _write(tmp_path, CANONICAL)
    result = import_manual_counts(audit_db.path, path, "c010")
    assert (result.rows, result.first_start, result.last_end) == (4, T0, T2)
    assert {ManualCount(*row[:7]) for row in _stored(audit_db)} == EXPECTED
    assert (result.replaced, result.changed) == (0, 0)
    fixed = _write(tmp_path, CANONICAL.replace("southbound,bus,1", "southbound,bus,3"), "fixed.csv")
    again = import_manual_counts(audit_db.path, fixed, "c010")
    assert (again.rows, again.replaced, again.changed) == (4, 4, 1)
    stored = _stored(audit_db)
    assert len(stored) == 4
    assert [(r[3], r[6], r[7]) for r in stored if r[4] == T0] == [("bus", 3, "fixed.csv"), ("car", 2, "fixed.csv")]


GOOD_ROW = "2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,car,2"
MALFORMED = {
    # the bad cell's row: the header is row 1, GOOD_ROW row 2
    "bad time": (
        "2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,1\n"
        "07:30,2024-05-06T07:45,main_road,southbound,car,1",
        "row 4, column start",
    ),
    "negative count": ("2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,-3", "row 3, column count"),
    "fractional count": ("2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,2.5", "row 3, column count"),
    "unknown class": ("2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,lorry,1", "row 3, column class"),
    "unknown line": ("2024-05-06T07:15,2024-05-06T07:30,side_road,southbound,car,1", "row 3, column line"),
    "unknown direction": ("2024-05-06T07:15,2024-05-06T07:30,main_road,eastbound,car,1", "row 3, column direction"),
    "end before start": ("2024-05-06T07:15,2024-05-06T07:00,main_road,southbound,car,1", "row 3, column end"),
    "empty cell": ("2024-05-06T07:15,2024-05-06T07:30,main_road,,car,1", "row 3, column direction"),
    "repeated row": (GOOD_ROW.rpartition(",")[0] + ",5", "row 3, column class"),
    "a cell past the header": ("2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,1,041", "row 3, column 7"),
    "a count past 32 bits": (
        "2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,99999999999",
        "row 3, column count",
    ),
    "a count with a thousands comma": (
        '2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,"1,000"',
        "row 3, column count",
    ),
    "a count with a thousands point": (
        "2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,2.000",
        "row 3, column count",
    ),
    "a superscript digit": ("2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,\u00b2", "row 3, column count"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_a_malformed_row_is_refused_naming_row_and_column_and_nothing_is_stored(
    audit_db: Database, tmp_path: Path, case: str
) -> None:
    rows, where = MALFORMED[case]
    path = _write(tmp_path, f"start,end,line,direction,class,count\n{GOOD_ROW}\n{rows}\n")
    with pytest.raises(InputFormatError) as caught:
        import_manual_counts(audit_db.path, path, "c010")
    message = str(caught.value)
    assert message.startswith(f"{path} {where}: ") and "\n" not in message
    assert _stored(audit_db) == []


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("start,minutes,line,car\n2024-05-06T07:00,0,main_road,1\n", "row 2, column minutes"),
        ("start,minutes,line,car\n2024-05-06T07:00,quarter,main_road,1\n", "row 2, column minutes"),
        ("start,minutes,line,car\n2024-05-06T07:00,1e9,main_road,1\n", "row 2, column minutes"),
        ('start,minutes,line,car\n2024-05-06T07:00,"1,440",main_road,1\n', "row 2, column minutes"),
        ("start,minutes,line,car,van\n2024-05-06T07:00,15,main_road,1,\n", "row 2, column van"),
        ("start,minutes,line,car,van\n2024-05-06T07:00,15,main_road,1\n", "row 2, column van"),
    ],
)
def test_bad_minutes_and_empty_class_cells_are_refused(tmp_path: Path, text: str, where: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(InputFormatError) as caught:
        read_manual_counts(path, "c010", LINES)
    assert str(caught.value).startswith(f"{path} {where}: ")


@pytest.mark.parametrize(
    ("header", "row", "where"),
    [
        ("start,end,line,direction,class", GOOD_ROW.rpartition(",")[0], "row 1, column count"),
        ("start,line,direction,class,count", "2024-05-06T07:00,main_road,southbound,car,2", "row 1, column end"),
        ("start,end,direction,class,count", "2024-05-06T07:00,2024-05-06T07:15,southbound,car,2", "row 1, column line"),
        (
            "start,end,minutes,line,class,count",
            "2024-05-06T07:00,2024-05-06T07:15,15,main_road,car,2",
            "row 1, column minutes",
        ),
        (
            "start,end,line,class,count,car",
            "2024-05-06T07:00,2024-05-06T07:15,main_road,car,2,2",
            "row 1, column class",
        ),
    ],
)
def test_a_bad_header_is_refused_naming_the_column(tmp_path: Path, header: str, row: str, where: str) -> None:
    path = _write(tmp_path, f"{header}\n{row}\n")
    with pytest.raises(InputFormatError) as caught:
        read_manual_counts(path, "c010", LINES)
    assert str(caught.value).startswith(f"{path} {where}")


def test_unknown_camera_or_line_option_is_a_config_error(audit_db: Database, tmp_path: Path) -> None:
    path = _write(tmp_path, CANONICAL)
    with pytest.raises(ConfigError, match="--camera: unknown camera 'c999'"):
        import_manual_counts(audit_db.path, path, "c999")
    with pytest.raises(ConfigError, match="--camera: camera 'c020' has no count lines"):
        import_manual_counts(audit_db.path, path, "c020")
    wide = _write(tmp_path, "start,minutes,car\n2024-05-06T07:00,15,2\n", "wide.csv")
    with pytest.raises(ConfigError, match="--line: camera 'c010' has no count line 'side'"):
        import_manual_counts(audit_db.path, wide, "c010", "side")
    assert _stored(audit_db) == []


@pytest.mark.parametrize(
    ("header", "row", "where", "words"),
    [
        ("start,end,line,direction,car,vans,HGV", "2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,13,2,3",
         "row 1, column vans", "not a column audit import reads"),
        ("start,end,line,direction,car,unknown", "2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,13,5",
         "row 1, column unknown", "--ignore-column 'unknown'"),
        ("start,end,line,direction,car,", "2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,13,4",
         "row 2, column 6", "'4' lies in a column without a header name"),
        ("camera,start,end,line,car", "c020,2024-05-06T07:00,2024-05-06T07:15,main_road,13",
         "row 2, column camera", "'c020' is not the camera imported, 'c010'"),
        ("date,start,end,line,car", "2024-05-07,2024-05-06T07:00,2024-05-06T07:15,main_road,13",
         "row 2, column start", "'2024-05-06T07:00' is on another day than the row's date, 2024-05-07"),
        ("start,end,line,car", "2024-05-06T07:00,2024-05-09T07:00,main_road,13",
         "row 2, column end", "2024-05-09 07:00:00 is more than a day after its start"),
        ("start,end,to,line,direction,car", "2024-05-06T07:00,2024-05-06T07:15,x,main_road,southbound,13",
         "row 1, column line", "a file counts lines or movements, not both"),
    ],
)  # fmt: skip
def test_no_count_is_left_behind_unread(tmp_path: Path, header: str, row: str, where: str, words: str) -> None:
    """A column the layouts do not name held counts once (vans, HGV: 5 vehicles imported as none at all): it is
    refused, and so are cells under no header name, another camera's rows and a date the start contradicts."""
    path = _write(tmp_path, f"{header}\n{row}\n")
    with pytest.raises(InputFormatError) as caught:
        read_manual_counts(path, "c010", LINES)
    assert str(caught.value).startswith(f"{path} {where}: ") and words in str(caught.value), caught.value


def test_columns_named_to_be_ignored_and_an_empty_unnamed_one_are_left_unread(tmp_path: Path) -> None:
    text = (
        "Camera,Start Time,End Time,Line,Direction,Vehicle Class,Count,Observer,\n"
        "c010,2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,car,2,Ann,\n"
        "c010,2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,bus,1.0,Ann,\n"
        "c010,2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,car,0,Bob,\n"
        "c010,2024-05-06T07:15,2024-05-06T07:30,main_road,southbound,bus,0,Bob,\n"
    )
    path = _write(tmp_path, text)
    with pytest.raises(InputFormatError, match="row 1, column Observer: not a column audit import reads"):
        read_manual_counts(path, "c010", LINES)
    assert set(read_manual_counts(path, "c010", LINES, ignore=["observer"])) == EXPECTED


def test_a_count_board_end_of_00_00_is_the_midnight_after(tmp_path: Path) -> None:
    text = (
        "date,start,end,line,total\n2024-05-06,23:45,00:00,main_road,4\n2024-05-06,23:30,2024-05-06T24:00,main_road,9\n"
    )
    first, second = read_manual_counts(_write(tmp_path, text), "c010", LINES)
    assert (first.start_ts, first.end_ts) == (datetime(2024, 5, 6, 23, 45), datetime(2024, 5, 7))
    assert (second.start_ts, second.end_ts, second.count) == (datetime(2024, 5, 6, 23, 30), datetime(2024, 5, 7), 9)
    in_rome = read_manual_counts(_write(tmp_path, text, "rome.csv"), "c010", LINES, zone=parse_timezone("+02:00"))
    assert in_rome[0].end_ts == datetime(2024, 5, 6, 22)  # local midnight, stored as UTC
    iso = _write(tmp_path, "start,end,line,total\n2024-05-06T23:45,2024-05-06T24:00,main_road,4\n", "iso.csv")
    assert read_manual_counts(iso, "c010", LINES)[0].end_ts == datetime(2024, 5, 7)
    semicolons = _write(tmp_path, "start;minutes;line;total\n2024-05-06T07:00;15,0;main_road;4\n", "semi.csv")
    assert read_manual_counts(semicolons, "c010", LINES)[0].end_ts == T1  # a decimal comma


def test_counts_of_another_interval_length_over_stored_ones_are_noted_and_a_source_can_be_listed_and_deleted(
    audit_db: Database, tmp_path: Path
) -> None:
    from click.testing import CliRunner

    from app.cli import main

    def run(*args: object):
        return CliRunner().invoke(main, [str(a) for a in args])

    quarters = _write(tmp_path, CANONICAL, "quarters.csv")
    assert run("audit", "import", quarters, "--db", audit_db.path, "--camera", "c010").exit_code == 0
    hourly = _write(tmp_path, "start,minutes,line,direction,car\n2024-05-06T07:00,60,main_road,southbound,9\n", "h.csv")
    result = run("audit", "import", hourly, "--db", audit_db.path, "--camera", "c010")
    assert result.exit_code == 0, result.output
    assert "note: 2 stored count(s) of the same places and classes overlap the file's windows" in result.stderr
    listed = run("audit", "list", "--db", audit_db.path, "--camera", "c010", "--json")
    assert listed.exit_code == 0, listed.output
    sources = [(r["source"], r["kind"], r["rows"], r["vehicles"]) for r in json.loads(listed.stdout)]
    assert sources == [("quarters.csv", "line", 4, 3), ("h.csv", "line", 1, 9)]
    refused = run("audit", "delete", "--db", audit_db.path, "--camera", "c010", "--source", "nosuch.csv")
    assert refused.exit_code == 2 and "has no manual counts from 'nosuch.csv' (it has: h.csv, quarters.csv)" in (
        refused.output
    )
    deleted = run("audit", "delete", "--db", audit_db.path, "--camera", "c010", "--source", "h.csv")
    assert deleted.exit_code == 0 and "deleted 1 manual count(s) of camera c010 from h.csv" in deleted.output
    assert {ManualCount(*row[:7]) for row in _stored(audit_db)} == EXPECTED
    again = run("audit", "import", hourly, "--db", audit_db.path, "--camera", "c010", "--line", "main_road")
    assert again.exit_code == 2  # the file has a line column: refused, nothing stored
    late = run("audit", "delete", "--db", audit_db.path, "--camera", "c010", "--from", "2024-05-06T07:15")
    assert late.exit_code == 0 and "deleted 2 manual count(s)" in late.output
    assert {r[4] for r in _stored(audit_db)} == {T0}
