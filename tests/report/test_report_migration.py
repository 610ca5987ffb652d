"""Revision 0002: the report views and macros appear on upgrade and go on downgrade; flows_15min stays."""

from __future__ import annotations

from pathlib import Path

import duckdb

from app.store import Database, migrate


def _objects(path: Path) -> set[str]:
    connection = duckdb.connect(str(path), read_only=True)
    try:
        names = {r[0] for r in connection.execute("SELECT table_name FROM information_schema.tables").fetchall()}
        names |= {
            r[0]
            for r in connection.execute("SELECT function_name FROM duckdb_functions() WHERE NOT internal").fetchall()
        }
    finally:
        connection.close()
    return names


def test_report_views_up_down_up(tmp_path: Path) -> None:
    db = Database(tmp_path / "t.duckdb")
    assert db.upgrade() == migrate.head_revision()
    assert "0002" in migrate.known_revisions()
    report_objects = {"dwell_stats", "dwell_stats_in", "od_matrix", "od_matrix_in"}
    assert report_objects | {"flows_15min", "flows"} <= _objects(db.path)
    assert db.downgrade("0001") == "0001"
    objects = _objects(db.path)
    assert not report_objects & objects and {"flows_15min", "flows", "zone_visits"} <= objects
    assert db.upgrade() == migrate.head_revision()
    assert report_objects <= _objects(db.path)


def test_view_columns(tmp_path: Path) -> None:
    db = Database(tmp_path / "t.duckdb")
    db.ensure_schema()
    connection = duckdb.connect(str(db.path), read_only=True)
    try:
        dwell = [d[0] for d in connection.execute("SELECT * FROM dwell_stats").description]
        od = [d[0] for d in connection.execute("SELECT * FROM od_matrix").description]
    finally:
        connection.close()
    assert dwell == [
        "camera_id",
        "zone_id",
        "class",
        "visits",
        "truncated_visits",
        "mean_dwell_s",
        "p50_dwell_s",
        "p85_dwell_s",
        "max_dwell_s",
    ]
    assert od == ["camera_id", "from_zone", "to_zone", "class", "vehicles"]
