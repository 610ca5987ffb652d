"""audit import of turning-movement counts: every documented layout lands as the same manual_movement_counts rows;
a bad file is refused in one line naming the row and the column (exit 2), and stores nothing."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import pytest
import sqlalchemy as sa
from click.testing import CliRunner

from app.audit.manual_counts import OdZones, import_manual_counts, parse_movement_names, read_manual_counts
from app.cli import main
from app.errors import ConfigError, InputFormatError
from app.store import Database
from app.store.audits import ManualCount, MovementCount
from app.store.schema import manual_counts, manual_movement_counts

# the zones of report_builders' camera c010: car_park (origin and destination), north (origin), south (destination)
ROLES = {"car_park": ["dwell", "origin", "destination"], "north": ["origin"], "south": ["destination"]}
BOARD = {"NBT": "north->south", "NBR": "north->car_park"}
T0, T1, T2 = datetime(2024, 5, 6, 7, 0), datetime(2024, 5, 6, 7, 15), datetime(2024, 5, 6, 7, 30)

EXPECTED = {
    MovementCount("c010", "north", "south", "car", T0, T1, 2),
    MovementCount("c010", "north", "south", "bus", T0, T1, 1),
    MovementCount("c010", "north", "car_park", "car", T1, T2, 3),
    MovementCount("c010", "north", "car_park", "bus", T1, T2, 0),
}

ZEROS = {
    MovementCount("c010", "north", "car_park", "car", T0, T1, 0),
    MovementCount("c010", "north", "car_park", "bus", T0, T1, 0),
    MovementCount("c010", "north", "south", "car", T1, T2, 0),
    MovementCount("c010", "north", "south", "bus", T1, T2, 0),
}
"""What a column per movement adds: the other movement's zeros (an empty cell is refused, as for lines)."""

CANONICAL = """start,end,movement,class,count
2024-05-06T07:00,2024-05-06T07:15,north->south,car,2
2024-05-06T07:00,2024-05-06T07:15,north->south,bus,1
2024-05-06T07:15,2024-05-06T07:30,north->car_park,car,3
2024-05-06T07:15,2024-05-06T07:30,north->car_park,bus,0
"""

LAYOUTS = {
    "canonical": CANONICAL,
    "from and to columns beside interval_start and minutes, semicolons, any case, offset times": (
        "Interval_Start;Minutes;From;To;Vehicle_Class;Vehicles\n"
        "2024-05-06T09:00+02:00;15;North;south;car;2\n"
        "2024-05-06T09:00+02:00;15;north;South;BUS;1\n"
        "2024-05-06T07:15Z;15;north;car_park;car;3\n"
        "2024-05-06T07:15;15;north;car_park;bus;0\n"
    ),
    "origin and destination, a count column per class": (
        "start,end,origin,destination,car,bus\n"
        "2024-05-06T07:00,2024-05-06T07:15,north,south,2,1\n"
        "2024-05-06T07:15,2024-05-06T07:30,north,car_park,3,0\n"
    ),
    "a count column per movement, one row per class": (
        "start,minutes,class,north->south,north -> car_park\n"
        "2024-05-06T07:00,15,car,2,0\n"
        "2024-05-06T07:00,15,bus,1,0\n"
        "2024-05-06T07:15,15,car,0,3\n"
        "2024-05-06T07:15,15,bus,0,0\n"
    ),
    "a count board's movement names as columns": (
        "Date,Time,End,Class,NBT,NBR\n"
        "2024-05-06,07:00,07:15,car,2,0\n"
        "2024-05-06,07:00,07:15,bus,1,0\n"
        "2024-05-06,07:15,07:30,car,0,3\n"
        "2024-05-06,07:15,07:30,bus,0,0\n"
    ),
    "a count board's movement names in a turning_movement column": (
        "start,end,turning_movement,class,count\n"
        "2024-05-06T07:00,2024-05-06T07:15,nbt,car,2\n"
        "2024-05-06T07:00,2024-05-06T07:15,NBT,bus,1\n"
        "2024-05-06T07:15,2024-05-06T07:30,NBR,car,3\n"
        "2024-05-06T07:15,2024-05-06T07:30,north->car_park,bus,0\n"
    ),
}


def _write(tmp_path: Path, text: str, name: str = "tmc.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _stored(db: Database) -> list[tuple]:
    m = manual_movement_counts.c
    with db.transaction() as c:
        return [tuple(r) for r in c.execute(
            sa.select(m.camera_id, m.from_zone, m.to_zone, m["class"], m.start_ts, m.end_ts, m.count, m.source)
            .order_by(m.start_ts, m.from_zone, m.to_zone, m["class"])
        )]  # fmt: skip


def _read(path: Path) -> list[ManualCount | MovementCount]:
    return read_manual_counts(path, "c010", {"main_road": ["southbound", "northbound"]}, od_zones=OdZones.of(ROLES))


def _run(*args) -> tuple[int, str]:
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result.exit_code, result.output


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_every_movement_layout_imports_the_same_rows(tmp_path: Path, layout: str) -> None:
    path = _write(tmp_path, LAYOUTS[layout])
    rows = read_manual_counts(path, "c010", {}, od_zones=OdZones.of(ROLES, BOARD))
    wide = "per movement" in layout or "names as columns" in layout
    assert len(rows) == len(set(rows)) and set(rows) == (EXPECTED | ZEROS if wide else EXPECTED)


def test_a_movement_file_lands_in_its_own_table(audit_db: Database, tmp_path: Path) -> None:
    result = import_manual_counts(audit_db.path, _write(tmp_path, CANONICAL), "c010")
    assert (result.rows, result.first_start, result.last_end, result.movements) == (4, T0, T2, True)
    assert {MovementCount(*row[:7]) for row in _stored(audit_db)} == EXPECTED
    assert {row[7] for row in _stored(audit_db)} == {"tmc.csv"}
    with audit_db.transaction() as c:
        assert c.execute(sa.select(sa.func.count()).select_from(manual_counts)).scalar() == 0
    fixed = _write(tmp_path, CANONICAL.replace("north->south,bus,1", "north->south,bus,4"), "fixed.csv")
    import_manual_counts(audit_db.path, fixed, "c010")
    stored = _stored(audit_db)
    assert len(stored) == 4 and ("c010", "north", "south", "bus", T0, T1, 4, "fixed.csv") in stored


def test_board_names_through_the_command_line(audit_db: Database, tmp_path: Path) -> None:
    path = _write(tmp_path, LAYOUTS["a count board's movement names in a turning_movement column"])
    code, out = _run("audit", "import", path, "--db", audit_db.path, "--camera", "c010",
                     "--movement", "NBT=north->south", "--movement", "nbr = north->car_park")  # fmt: skip
    assert code == 0 and "4 turning-movement counts for camera c010, 2024-05-06 07:00 to 2024-05-06 07:30" in out
    assert "replaced" not in out
    assert {MovementCount(*row[:7]) for row in _stored(audit_db)} == EXPECTED
    code, out = _run("audit", "import", path, "--db", audit_db.path, "--camera", "c010",
                     "--movement", "NBT=north->south", "--movement", "nbr = north->car_park")  # fmt: skip
    assert code == 0 and out.rstrip().endswith(
        "; 4 of them replaced stored counts of the same windows, all with the same count"
    ), out
    code, out = _run("audit", "import", path, "--db", audit_db.path, "--camera", "c010", "--movement", "NBT")
    assert code == 2 and out == "error: --movement: 'NBT' is not NAME=FROM->TO (e.g. NBL=south->west)\n"


def test_from_and_to_are_still_the_interval_when_nothing_else_names_it(tmp_path: Path) -> None:
    text = "from,to,line,direction,class,count\n2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,car,2\n"
    assert _read(_write(tmp_path, text)) == [ManualCount("c010", "main_road", "southbound", "car", T0, T1, 2)]


GOOD = "2024-05-06T07:00,2024-05-06T07:15,north->south,car,2"
MALFORMED = {
    # (file, where): the header is row 1, GOOD row 2
    "not a movement": (f"{CANONICAL.splitlines()[0]}\n{GOOD}\n2024-05-06T07:15,2024-05-06T07:30,north-south,car,1",
                       "row 3, column movement"),
    "an origin that is only a destination": (f"{CANONICAL.splitlines()[0]}\n{GOOD}\n"
                                             "2024-05-06T07:15,2024-05-06T07:30,south->north,car,1",
                                             "row 3, column movement"),
    "an unknown destination zone": ("start,end,from_zone,to_zone,class,count\n"
                                    "2024-05-06T07:00,2024-05-06T07:15,north,east,car,1", "row 2, column to_zone"),
    "an empty zone cell": ("start,end,from_zone,to_zone,class,count\n"
                           "2024-05-06T07:00,2024-05-06T07:15,,south,car,1", "row 2, column from_zone"),
    "a negative count": (f"{CANONICAL.splitlines()[0]}\n{GOOD}\n"
                         "2024-05-06T07:15,2024-05-06T07:30,north->south,car,-3", "row 3, column count"),
    "a repeated row": (f"{CANONICAL.splitlines()[0]}\n{GOOD}\n{GOOD}", "row 3, column class"),
    "a movement column of an unknown zone": ("start,minutes,class,north->east\n2024-05-06T07:00,15,car,1",
                                             "row 1, column north->east"),
    "a direction column": ("start,end,movement,direction,class,count\n"
                           "2024-05-06T07:00,2024-05-06T07:15,north->south,southbound,car,2",
                           "row 1, column direction"),
    "a line column": ("start,end,line,movement,class,count\n"
                      "2024-05-06T07:00,2024-05-06T07:15,main_road,north->south,car,2", "row 1, column line"),
    "movement and zone columns": ("start,end,movement,origin,class,count\n"
                                  "2024-05-06T07:00,2024-05-06T07:15,north->south,north,car,2", "row 1, column origin"),
    "an origin without a destination": ("start,end,origin,class,count\n2024-05-06T07:00,2024-05-06T07:15,north,car,2",
                                        "row 1, column to_zone"),
    "movement columns and a count column": ("start,minutes,class,count,north->south\n2024-05-06T07:00,15,car,1,1",
                                            "row 1, column count"),
    "movement columns and class columns": ("start,minutes,north->south,car\n2024-05-06T07:00,15,1,1",
                                           "row 1, column car"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(MALFORMED))
def test_a_malformed_movement_file_is_one_line_exit_2_and_stores_nothing(
    audit_db: Database, tmp_path: Path, case: str
) -> None:
    text, where = MALFORMED[case]
    path = _write(tmp_path, text + "\n")
    with pytest.raises(InputFormatError) as caught:
        _read(path)
    assert str(caught.value).startswith(f"{path} {where}: ") and "\n" not in str(caught.value)
    code, out = _run("audit", "import", path, "--db", audit_db.path, "--camera", "c010")
    assert code == 2 and out.startswith(f"error: {path} {where}: ") and out.count("\n") == 1
    assert _stored(audit_db) == []


def test_a_camera_without_origin_and_destination_zones_or_with_line_is_refused(
    audit_db: Database, tmp_path: Path
) -> None:
    path = _write(tmp_path, CANONICAL)
    with pytest.raises(ConfigError, match="--camera: camera 'c020' has no origin and destination zones"):
        import_manual_counts(audit_db.path, path, "c020")
    with pytest.raises(InputFormatError, match="row 1, column movement: the file counts movements, so --line"):
        import_manual_counts(audit_db.path, path, "c010", "main_road")
    assert _stored(audit_db) == []


def test_movement_names_are_checked() -> None:
    assert parse_movement_names(["NBL = south->west"]) == {"NBL": "south->west"}
    with pytest.raises(ConfigError, match="'nbl' is given twice"):
        parse_movement_names(["NBL=south->west", "nbl=south->east"])
    with pytest.raises(ConfigError, match="is not NAME=FROM->TO"):
        parse_movement_names(["NBL=south"])


def test_a_board_name_without_its_movement_is_refused_not_dropped(audit_db: Database, tmp_path: Path) -> None:
    """`start,minutes,class,NBT,SBT` with --movement for NBT only once imported NBT and lost SBT's vehicles."""
    path = _write(tmp_path, "start,minutes,class,NBT,SBT\n2024-05-06T07:00,15,car,50,8\n")
    code, out = _run(
        "audit", "import", path, "--db", audit_db.path, "--camera", "c010", "--movement", "NBT=north->south"
    )
    assert code == 2 and out.startswith(f"error: {path} row 1, column SBT: not a column audit import reads"), out
    assert "if it is a count board's movement name, give --movement SBT=FROM->TO" in out
    code, out = _run("audit", "import", path, "--db", audit_db.path, "--camera", "c010",
                     "--movement", "NBT=north->south", "--movement", "SBT=north->south")  # fmt: skip
    assert code == 2 and "row 1, column SBT: counts the movement north->south, as column 'NBT' does" in out, out
    assert _stored(audit_db) == []
    code, out = _run("audit", "import", path, "--db", audit_db.path, "--camera", "c010",
                     "--movement", "NBT=north->south", "--ignore-column", "sbt")  # fmt: skip
    assert code == 0 and "1 turning-movement count for camera c010" in out, out
