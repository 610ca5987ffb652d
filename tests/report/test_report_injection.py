"""Command-line values reach SQL only as bound parameters: hostile camera ids match nothing and change nothing."""

from __future__ import annotations

from pathlib import Path

import pytest
import sqlalchemy as sa

from app.errors import ConfigError
from app.report import dwell_report, flows_report, movements_report, speeds_report, summary_report, write_html
from app.store import Database

HOSTILE = ["x' OR 1=1 --", "c010' --", "'; DROP TABLE videos; --", 'c010" OR "1"="1', "c010; DELETE FROM zones"]


def _row_counts(db: Database) -> dict[str, int]:
    with db.transaction() as c:
        return {
            t: c.execute(sa.text(f"SELECT count(*) FROM {t}")).scalar_one()
            for t in ("videos", "zones", "line_crossings", "zone_visits", "movements")
        }


@pytest.mark.parametrize("camera", HOSTILE)
def test_hostile_camera_ids_are_unknown_cameras_and_change_nothing(report_db: Database, camera: str) -> None:
    before = _row_counts(report_db)
    for report in (flows_report, summary_report, movements_report, dwell_report, speeds_report):
        with pytest.raises(ConfigError, match="--camera: unknown camera"):
            report(report_db.path, camera=camera)
    assert _row_counts(report_db) == before


def test_hostile_text_in_the_html_report_is_escaped(report_db: Database, tmp_path: Path) -> None:
    hostile = "<script>x' OR 1=1 --</script>"
    text = write_html(report_db.path, tmp_path / "r.html", camera="c010", title=hostile).read_text()
    assert "<h1>&lt;script&gt;x&#x27; OR 1=1 --&lt;/script&gt;</h1>" in text
    assert "<script>" not in text
    with pytest.raises(ConfigError, match="unknown camera"):
        write_html(report_db.path, tmp_path / "r.html", camera=hostile)


@pytest.mark.parametrize("value", ["2024-05-06' OR 1=1 --", "1; DROP TABLE videos"])
def test_hostile_dates_are_refused_before_any_sql(report_db: Database, value: str) -> None:
    with pytest.raises(ConfigError, match="--from"):
        flows_report(report_db.path, start=value)
    with pytest.raises(ConfigError, match="--to"):
        dwell_report(report_db.path, end=value)
