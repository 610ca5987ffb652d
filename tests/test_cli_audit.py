"""The command line of issue 27's audit loop: audit import, report accuracy (--json), labels import|export."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from report.report_builders import build_database

from app.cli import main

CSV = """start,end,line,direction,class,count
2024-05-06T07:00,2024-05-06T07:15,main_road,southbound,car,3
2024-05-06T07:00,2024-05-06T07:15,main_road,all,all,3
"""


def _run(*args) -> tuple[int, str]:
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result.exit_code, result.output


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_database(tmp_path_factory.mktemp("cli_audit") / "traffic.duckdb").path


def test_audit_import_then_report_accuracy(db: Path, tmp_path: Path) -> None:
    counts = tmp_path / "counts.csv"
    counts.write_text(CSV)
    code, out = _run("audit", "import", counts, "--db", db, "--camera", "c010")
    assert code == 0 and "2 manual counts for camera c010, 2024-05-06 07:00 to 2024-05-06 07:15" in out
    code, out = _run("report", "accuracy", "--db", db, "--out", tmp_path / "a.csv", "--json")
    assert code == 0
    payload = json.loads(out)
    assert _run("report", "accuracy", "--db", db, "--json") == (0, out)  # the same tables, with no file written
    windows = {(w["direction"], w["class"]): (w["manual"], w["counted"], w["error"]) for w in payload["windows"]}
    assert windows == {("southbound", "car"): (3, 2, -1), ("all", "all"): (3, 3, 0)}
    assert payload["confusion"] == [] and len(payload["totals"]) == 2
    lines = (tmp_path / "a.csv").read_text().splitlines()
    assert (
        lines[0]
        == (
            "camera_id,line_id,direction,class,interval_start,interval_end,manual,counted,error,"
            "error_pct,ratio,ratio_low,ratio_high,reviewed,video_min,source"
        )
        and len(lines) == 3
    )
    code, out = _run("report", "accuracy", "--db", db, "--camera", "c010", "--out", tmp_path / "a.html")
    assert code == 0 and "southbound" in out and (tmp_path / "a.html").read_text().startswith("<!DOCTYPE html>")


def test_a_malformed_csv_is_one_line_and_exit_2(db: Path, tmp_path: Path) -> None:
    counts = tmp_path / "bad.csv"
    counts.write_text(CSV.replace("car,3", "car,-3"))
    code, out = _run("audit", "import", counts, "--db", db, "--camera", "c010")
    assert code == 2
    assert out == f"error: {counts} row 2, column count: '-3' is not a count (a whole number >= 0; write 0 for none)\n"
    code, out = _run("audit", "import", counts, "--db", db, "--camera", "nowhere")
    assert code == 2 and out.startswith("error: --camera: unknown camera 'nowhere'") and len(out.splitlines()) == 1


def test_report_accuracy_options_are_checked(db: Path, tmp_path: Path) -> None:
    code, out = _run("report", "accuracy", "--db", db, "--out", tmp_path / "a.png")
    assert code == 2 and "must end in .csv or .html" in out
    code, out = _run("report", "accuracy", "--db", db, "--format", "html", "--out", tmp_path / "a.csv")
    assert code == 2 and "--format html" in out
    code, out = _run("report", "flows", "--db", db, "--out", tmp_path / "f.csv", "--json")
    assert code == 2 and "--json: report flows" in out
    code, out = _run("report", "accuracy", "--db", db)
    assert code == 2 and "Missing option '--out' (report accuracy without it needs --json)" in out
    code, out = _run("report", "flows", "--db", db)
    assert code == 2 and "Missing option '--out'." in out


def test_labels_export_and_import(db: Path, tmp_path: Path) -> None:
    labels = tmp_path / "labels.csv"
    labels.write_text("video,track_id,class\nc010_a.mp4,2,van\n")
    code, out = _run("labels", "import", labels, "--db", db, "--user", "ana")
    assert code == 0 and out.strip() == f"{labels}: 1 label -> {db}"
    code, out = _run("labels", "export", "--db", db, "--out", tmp_path / "out.csv")
    assert code == 0 and (tmp_path / "out.csv").read_text().splitlines()[1:] == ["/videos/c010_a.mp4,2,van,ana"]
    labels.write_text("video,track_id,class\nc010_a.mp4,2,lorry\n")
    code, out = _run("labels", "import", labels, "--db", db)
    assert code == 2 and out.startswith(f"error: {labels} row 2, column class: unknown class 'lorry'")


def test_audit_import_says_the_seconds_of_a_window_that_has_some(tmp_path: Path) -> None:
    db = build_database(tmp_path / "traffic.duckdb").path
    counts = tmp_path / "short.csv"
    counts.write_text(
        "start,end,line,direction,class,count\n2024-05-06T07:00:00,2024-05-06T07:00:33,main_road,all,all,1\n"
    )
    code, out = _run("audit", "import", counts, "--db", db, "--camera", "c010")
    assert code == 0 and "1 manual count for camera c010, 2024-05-06 07:00 to 2024-05-06 07:00:33" in out, out
