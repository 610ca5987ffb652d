"""Migrations: up, down and up again; the migrated schema matches SPEC section 5 and app.store.schema."""

from __future__ import annotations

import shutil
from pathlib import Path

import duckdb
import pytest
import sqlalchemy as sa
from alembic import command

from app.errors import DatabaseError
from app.store import Database, manifest, migrate, queries, schema

# SPEC section 5 plus the columns the brief adds: what users' SQL may rely on.
SPEC_COLUMNS = {
    "cameras": {"camera_id", "name", "width", "height", "zones_hash", "updated_at"},
    "videos": {
        "video_id",
        "camera_id",
        "path",
        "sha256",
        "size_bytes",
        "recorded_at",
        "start_source",
        "fps",
        "frame_count",
        "width",
        "height",
        "status",
        "error",
        "processed_at",
        "run_id",
        "model_sha256",
        "config_hash",
        "frames_decoded",
        "owner_pid",
        "owner_host",
    },
    "runs": {
        "run_id",
        "started_at",
        "finished_at",
        "argv",
        "config_json",
        "version",
        "status",
        "videos_ok",
        "videos_failed",
        "videos_skipped",
    },
    "tracks": {
        "video_id",
        "track_id",
        "class",
        "first_frame",
        "last_frame",
        "first_ts",
        "last_ts",
        "n_points",
        "mean_conf",
    },
    "track_points": {"video_id", "track_id", "frame", "ts", "x1", "y1", "x2", "y2", "conf", "class"},
    "zones": {"camera_id", "zone_id", "kind", "geometry_wkt", "directions", "roles", "classes"},
    "line_crossings": {"video_id", "track_id", "line_id", "direction", "frame", "ts", "class"},
    "zone_visits": {"video_id", "track_id", "zone_id", "enter_ts", "exit_ts", "dwell_s", "truncated", "class"},
    "movements": {"video_id", "track_id", "from_zone", "to_zone", "start_ts", "end_ts", "class"},
}

# How SQLAlchemy types of app.store.schema appear in DuckDB's information_schema.
DUCKDB_TYPE = {
    sa.BigInteger: "BIGINT",
    sa.Integer: "INTEGER",
    sa.String: "VARCHAR",
    sa.DateTime: "TIMESTAMP",
    sa.Double: "DOUBLE",
    sa.REAL: "FLOAT",
    sa.Boolean: "BOOLEAN",
}


def duckdb_type(column_type: sa.types.TypeEngine) -> str:
    if isinstance(column_type, sa.ARRAY):
        return duckdb_type(column_type.item_type) + "[]"
    return DUCKDB_TYPE[next(t for t in DUCKDB_TYPE if isinstance(column_type, t))]


def _columns(path: Path) -> dict[str, dict[str, str]]:
    connection = duckdb.connect(str(path), read_only=True)
    try:
        rows = connection.execute(
            "SELECT table_name, column_name, data_type FROM information_schema.columns WHERE table_schema = 'main'"
        ).fetchall()
    finally:
        connection.close()
    tables: dict[str, dict[str, str]] = {}
    for table, column, data_type in rows:
        tables.setdefault(table, {})[column] = data_type
    return tables


def _objects(path: Path) -> set[str]:
    connection = duckdb.connect(str(path), read_only=True)
    try:
        names = {r[0] for r in connection.execute("SELECT table_name FROM information_schema.tables").fetchall()}
        names |= {r[0] for r in connection.execute("SELECT sequence_name FROM duckdb_sequences()").fetchall()}
        macros = connection.execute("SELECT function_name FROM duckdb_functions() WHERE NOT internal").fetchall()
        names |= {r[0] for r in macros}
    finally:
        connection.close()
    return names


def test_new_file_gets_every_spec_table_and_column(db: Database) -> None:
    tables = _columns(db.path)
    for table, columns in SPEC_COLUMNS.items():
        assert table in tables, f"missing table {table}"
        assert columns <= set(tables[table]), f"{table} lacks {columns - set(tables[table])}"
    assert "flows_15min" in tables
    assert set(tables["flows_15min"]) == {"camera_id", "line_id", "direction", "class", "interval_start", "vehicles"}
    assert db.current_revision() == migrate.head_revision()


def test_schema_module_mirrors_the_migration(db: Database) -> None:
    tables = _columns(db.path)
    for table in schema.metadata.sorted_tables:
        declared = {c.name: duckdb_type(c.type) for c in table.columns}
        assert declared == tables[table.name], table.name


def test_constraints_guard_status_kind_and_sha256(db: Database) -> None:
    with pytest.raises(sa.exc.IntegrityError), db.transaction() as c:
        c.execute(schema.videos.insert().values(video_id=1, camera_id="c", path="p", sha256="a", status="odd"))
    with pytest.raises(sa.exc.IntegrityError), db.transaction() as c:
        c.execute(schema.zones.insert().values(camera_id="c", zone_id="z", kind="circle", geometry_wkt="POINT(0 0)"))
    with db.transaction() as c:
        c.execute(schema.videos.insert().values(video_id=1, camera_id="c", path="p", sha256="a", status="done"))
    with pytest.raises(sa.exc.IntegrityError), db.transaction() as c:
        c.execute(schema.videos.insert().values(video_id=2, camera_id="c", path="q", sha256="a", status="done"))


def test_up_down_up(tmp_path: Path) -> None:
    db = Database(tmp_path / "t.duckdb")
    assert db.current_revision() is None
    assert db.upgrade() == migrate.head_revision()
    assert db.downgrade("base") is None
    assert _objects(db.path) & (set(SPEC_COLUMNS) | {"flows_15min", "flows", "runs_run_id_seq"}) == set()
    assert db.upgrade() == migrate.head_revision()
    assert set(SPEC_COLUMNS) <= set(_columns(db.path))
    assert db.run(manifest.begin_run, ["x"], "{}", "0") == 1  # the sequence was recreated from 1


def test_ensure_schema_is_idempotent_and_keeps_data(db: Database) -> None:
    run_id = db.run(manifest.begin_run, ["traffic-job", "process"], "{}", "0.1.0")
    assert db.ensure_schema() == migrate.head_revision()
    assert db.run(queries.status_summary)["runs"][0]["run_id"] == run_id


def newer_migrations(tmp_path: Path, monkeypatch) -> Path:
    """A copy of the migrations with an (empty) revision 9999 on top of head, written from script.py.mako."""
    folder = tmp_path / "migrations"
    shutil.copytree(migrate.migrations_dir(), folder, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(migrate, "migrations_dir", lambda: folder)
    command.revision(migrate.alembic_config(), message="add nothing", rev_id="9999")
    return folder


def test_ensure_schema_refuses_an_older_revision_unless_asked(db: Database, tmp_path: Path, monkeypatch) -> None:
    old_head = db.current_revision()
    newer_migrations(tmp_path, monkeypatch)
    (script,) = (tmp_path / "migrations" / "versions").glob("9999_*.py")
    assert f"down_revision: str | Sequence[str] | None = '{old_head}'" in script.read_text()
    with pytest.raises(DatabaseError, match=rf"revision {old_head}, this traffic-job needs 9999.*db upgrade"):
        db.ensure_schema()
    assert db.current_revision() == old_head
    assert db.ensure_schema(auto_upgrade=True) == "9999"
    assert db.current_revision() == "9999"
    assert db.downgrade(old_head) == old_head
    assert db.upgrade() == "9999"


def test_ensure_schema_refuses_a_newer_revision(db: Database) -> None:
    with db.transaction() as c:
        c.execute(sa.text("UPDATE alembic_version SET version_num = 'ffff'"))
    with pytest.raises(DatabaseError, match="newer than this traffic-job"):
        db.ensure_schema()
    with pytest.raises(DatabaseError, match="newer than this traffic-job"):
        db.upgrade()


def test_ensure_schema_refuses_a_foreign_database(tmp_path: Path) -> None:
    path = tmp_path / "other.duckdb"
    connection = duckdb.connect(str(path))
    connection.execute("CREATE TABLE invoices (id INTEGER)")
    connection.close()
    with pytest.raises(DatabaseError, match="invoices"):
        Database(path).ensure_schema()


def test_missing_file_is_reported_not_created(tmp_path: Path) -> None:
    db = Database(tmp_path / "typo.duckdb")
    with pytest.raises(DatabaseError, match="no such database"):
        db.run(queries.status_summary)
    assert not db.path.exists()


def test_migrations_folder_is_found() -> None:
    folder = migrate.migrations_dir()
    assert (folder / "env.py").is_file()
    assert (folder / "versions" / "0001_initial.py").is_file()


def test_a_file_that_is_not_a_database_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "notes.duckdb"
    path.write_bytes(b"this is not a DuckDB file" * 100)
    with pytest.raises(DatabaseError, match="cannot open the database"):
        Database(path).ensure_schema()


def test_offline_mode_prints_the_ddl(capsys) -> None:
    command.upgrade(migrate.alembic_config(), "head", sql=True)
    ddl = capsys.readouterr().out
    assert "CREATE TABLE track_points" in ddl
    assert "CREATE VIEW flows_15min" in ddl
