"""Report periods at the edges of the calendar and far beyond the data: one line and exit 2, never an
OverflowError nor millions of empty rows."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from app.cli import main
from app.store import Database

MAX_DAYS_BEYOND_DATA = 366
"""The bound of app.report.flows.MAX_DAYS_BEYOND_DATA."""
KINDS = ["flows", "summary", "speeds", "dwell", "movements"]


def _report(db: Database, kind: str, out: Path, *period: str):
    return CliRunner().invoke(main, ["report", kind, "--db", str(db.path), "--out", str(out), *period])


def _one_line_exit_2(result, *words: str) -> str:
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert all(w in lines[0] for w in words), lines[0]
    return lines[0]


@pytest.mark.parametrize("kind", KINDS)
def test_a_to_date_at_the_end_of_the_calendar_is_one_line_and_exit_2(report_db: Database, tmp_path: Path, kind) -> None:
    result = _report(report_db, kind, tmp_path / "r.csv", "--to", "9999-12-31")
    _one_line_exit_2(result, "--to", "9999-12-31", "out of range")
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("kind", KINDS)
def test_a_time_past_the_last_reportable_moment_is_one_line_and_exit_2(
    report_db: Database, tmp_path: Path, kind
) -> None:
    _one_line_exit_2(_report(report_db, kind, tmp_path / "r.csv", "--to", "9999-12-31T23:59"), "--to", "out of range")


@pytest.mark.parametrize("kind", ["flows", "summary"])
@pytest.mark.parametrize(
    "period, words",
    [
        (("--to", "9999-12-30"), ("--to 9999-12-30", "days after the last stored video")),
        (("--from", "1970-01-01", "--to", "2100-01-01"), ("--from 1970-01-01", "days before the first stored video")),
    ],
)
def test_a_period_far_beyond_the_data_is_refused_before_any_row_is_made(
    report_db: Database, tmp_path: Path, kind, period, words
) -> None:
    out = tmp_path / "r.csv"
    _one_line_exit_2(_report(report_db, kind, out, *period), *words, f"at most {MAX_DAYS_BEYOND_DATA} days")
    assert not out.exists()


def test_a_long_period_over_a_database_without_videos_is_refused(tmp_path: Path) -> None:
    db = Database(tmp_path / "empty.duckdb")
    db.ensure_schema()
    result = _report(db, "flows", tmp_path / "r.csv", "--from", "2000-01-01", "--to", "2010-01-01")
    _one_line_exit_2(result, "no stored video", f"at most {MAX_DAYS_BEYOND_DATA} days")
